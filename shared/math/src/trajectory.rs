//! Synchronized leg trajectories (end of report section 4.4.2, leveling-math.md §9): every
//! leg starts and stops together; the leg with the largest change moves at the speed limit.

use crate::{LegBuf, MAX_LEGS};

/// Speed profile shared by all legs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Profile {
    /// Constant speed from start to end (the report's): `T = max |dl| / v_max`.
    ConstantSpeed,
    /// Trapezoidal speed with acceleration limit `accel_mps2` on the largest leg; the other
    /// legs follow the same normalized profile, so all stay synchronized.
    Trapezoid {
        /// Acceleration limit, m/s^2.
        accel_mps2: f64,
    },
}

/// Why a trajectory could not be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Speed or acceleration limit not a finite positive number.
    #[error("{what} must be a finite positive number, got {value}")]
    BadLimit {
        /// "speed" or "acceleration".
        what: &'static str,
        /// Offending value.
        value: f64,
    },
    /// A length is not finite.
    #[error("leg {leg}: length {value} m is not finite")]
    BadLength {
        /// Leg index.
        leg: usize,
        /// Offending value.
        value: f64,
    },
}

/// A synchronized move of `n` legs from `start` to `end`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    n: usize,
    start: LegBuf,
    end: LegBuf,
    duration_s: f64,
    profile: Profile,
    /// For the trapezoid: time spent accelerating, seconds.
    ramp_s: f64,
}

impl Trajectory {
    /// Plans the move of the first `n` legs at speed limit `v_max_mps`.
    pub fn new(
        n: usize,
        start: &LegBuf,
        end: &LegBuf,
        v_max_mps: f64,
        profile: Profile,
    ) -> Result<Self, TrajectoryError> {
        let n = n.min(MAX_LEGS);
        if !(v_max_mps.is_finite() && v_max_mps > 0.0) {
            return Err(TrajectoryError::BadLimit {
                what: "speed",
                value: v_max_mps,
            });
        }
        let mut d_max: f64 = 0.0;
        for i in 0..n {
            for v in [start[i], end[i]] {
                if !v.is_finite() {
                    return Err(TrajectoryError::BadLength { leg: i, value: v });
                }
            }
            d_max = d_max.max((end[i] - start[i]).abs());
        }
        let (duration_s, ramp_s) = match profile {
            Profile::ConstantSpeed => (d_max / v_max_mps, 0.0),
            Profile::Trapezoid { accel_mps2 } => {
                if !(accel_mps2.is_finite() && accel_mps2 > 0.0) {
                    return Err(TrajectoryError::BadLimit {
                        what: "acceleration",
                        value: accel_mps2,
                    });
                }
                if d_max >= v_max_mps * v_max_mps / accel_mps2 {
                    let ramp = v_max_mps / accel_mps2;
                    (d_max / v_max_mps + ramp, ramp)
                } else {
                    let ramp = (d_max / accel_mps2).sqrt();
                    (2.0 * ramp, ramp)
                }
            }
        };
        Ok(Self {
            n,
            start: *start,
            end: *end,
            duration_s,
            profile,
            ramp_s,
        })
    }

    /// Total duration, seconds.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Number of legs.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True for a trajectory of no legs.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// End lengths.
    pub fn end(&self) -> &LegBuf {
        &self.end
    }

    /// Normalized progress in [0, 1] at time `t_s` after the start.
    pub fn progress(&self, t_s: f64) -> f64 {
        let total = self.duration_s;
        if total <= 0.0 || t_s >= total {
            return 1.0;
        }
        if t_s <= 0.0 {
            return 0.0;
        }
        match self.profile {
            Profile::ConstantSpeed => t_s / total,
            Profile::Trapezoid { .. } => {
                let r = self.ramp_s;
                let cruise = total - 2.0 * r;
                // Distance units: the peak normalized speed is 1 / (r + cruise).
                let peak = 1.0 / (r + cruise);
                if t_s < r {
                    0.5 * peak * t_s * t_s / r
                } else if t_s <= r + cruise {
                    0.5 * peak * r + peak * (t_s - r)
                } else {
                    let td = total - t_s;
                    1.0 - 0.5 * peak * td * td / r
                }
            }
        }
    }

    /// Writes every leg's setpoint at time `t_s` into `out[..n]`.
    pub fn setpoints_at(&self, t_s: f64, out: &mut LegBuf) {
        let s = self.progress(t_s);
        for (i, o) in out.iter_mut().enumerate().take(self.n) {
            *o = self.start[i] + (self.end[i] - self.start[i]) * s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn buf(v: &[f64]) -> LegBuf {
        let mut b = [0.0; MAX_LEGS];
        b[..v.len()].copy_from_slice(v);
        b
    }

    #[test]
    fn constant_speed_is_synchronized() {
        let t = Trajectory::new(
            3,
            &buf(&[0.5, 0.5, 0.5]),
            &buf(&[0.6, 0.3, 0.5]),
            0.05,
            Profile::ConstantSpeed,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert!((t.duration_s() - 4.0).abs() < 1e-12);
        let mut out = [0.0; MAX_LEGS];
        t.setpoints_at(1.0, &mut out);
        assert!((out[0] - 0.525).abs() < 1e-12 && (out[1] - 0.45).abs() < 1e-12 && out[2] == 0.5);
        // Leg 1 (largest change) moves at exactly v_max.
        let mut a = [0.0; MAX_LEGS];
        t.setpoints_at(2.0, &mut a);
        assert!(((out[1] - a[1]) / 1.0 - 0.05).abs() < 1e-12);
        t.setpoints_at(10.0, &mut out);
        assert_eq!(&out[..3], &[0.6, 0.3, 0.5]);
    }

    #[test]
    fn trapezoid_respects_limits_and_stays_synchronized() {
        let (v, a) = (0.05, 0.1);
        for d in [0.2, 0.01] {
            let t = Trajectory::new(
                2,
                &buf(&[0.5, 0.5]),
                &buf(&[0.5 + d, 0.5 - d / 2.0]),
                v,
                Profile::Trapezoid { accel_mps2: a },
            )
            .unwrap_or_else(|e| panic!("{e}"));
            let dt = 1e-3;
            let (mut prev, mut prev_v) = (0.5, 0.0);
            let mut k = 0.0;
            while k * dt <= t.duration_s() + dt {
                let mut out = [0.0; MAX_LEGS];
                t.setpoints_at(k * dt, &mut out);
                let vel = (out[0] - prev) / dt;
                assert!(vel <= v * (1.0 + 1e-6) + 1e-9, "speed {vel}");
                assert!(
                    ((vel - prev_v) / dt).abs() <= a * 1.01 + 1e-6 || k < 2.0,
                    "accel"
                );
                // Synchronized: leg 1 is always at -1/2 of leg 0's progress.
                assert!(((out[1] - 0.5) + (out[0] - 0.5) / 2.0).abs() < 1e-12);
                prev = out[0];
                prev_v = vel;
                k += 1.0;
            }
            assert!((prev - (0.5 + d)).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_limits_are_errors() {
        let b = buf(&[0.5]);
        assert!(matches!(
            Trajectory::new(1, &b, &b, 0.0, Profile::ConstantSpeed),
            Err(TrajectoryError::BadLimit { what: "speed", .. })
        ));
        assert!(matches!(
            Trajectory::new(
                1,
                &b,
                &b,
                1.0,
                Profile::Trapezoid {
                    accel_mps2: f64::NAN
                }
            ),
            Err(TrajectoryError::BadLimit {
                what: "acceleration",
                ..
            })
        ));
    }
}
