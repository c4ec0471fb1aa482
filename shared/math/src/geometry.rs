//! Walker geometry (hips and strokes), attitude, the rotation convention and the stance
//! (what one sensor sample says about the legs).

use crate::{LegBuf, MAX_LEGS};
use nalgebra::{Matrix3, Vector3};

/// One leg: hip position in the body frame and the vertical actuator's stroke.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Leg {
    /// Leg name, unique within a walker.
    pub name: String,
    /// Hip x in the body frame (forward), metres.
    pub x_m: f64,
    /// Hip y in the body frame (left), metres.
    pub y_m: f64,
    /// Shortest vertical length, metres.
    pub l_min_m: f64,
    /// Longest vertical length, metres.
    pub l_max_m: f64,
}

impl Leg {
    /// A leg with its hip at `(x_m, y_m)` and its stroke `l_min_m..=l_max_m`.
    pub fn new(
        name: impl Into<String>,
        (x_m, y_m): (f64, f64),
        (l_min_m, l_max_m): (f64, f64),
    ) -> Self {
        Self {
            name: name.into(),
            x_m,
            y_m,
            l_min_m,
            l_max_m,
        }
    }
}

/// Why a geometry was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// No legs, or more than [`MAX_LEGS`].
    #[error("a walker needs 1 to {max} legs, got {got}")]
    LegCount {
        /// Legs given.
        got: usize,
        /// Largest allowed.
        max: usize,
    },
    /// A value is NaN or infinite.
    #[error("leg {leg}: {field} is not finite ({value})")]
    NotFinite {
        /// Leg index.
        leg: usize,
        /// Field name.
        field: &'static str,
        /// Offending value.
        value: f64,
    },
    /// Stroke bounds are not `0 < l_min < l_max`.
    #[error(
        "leg {leg}: stroke must satisfy 0 < l_min < l_max, got l_min {l_min_m} m, l_max {l_max_m} m"
    )]
    Stroke {
        /// Leg index.
        leg: usize,
        /// Shortest length.
        l_min_m: f64,
        /// Longest length.
        l_max_m: f64,
    },
}

/// A validated walker: 1 to [`MAX_LEGS`] legs with finite hips and proper strokes.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "Vec<Leg>", into = "Vec<Leg>")]
pub struct Geometry {
    legs: Vec<Leg>,
}

/// A geometry read back (a rig snapshot) is checked as when it was made.
impl TryFrom<Vec<Leg>> for Geometry {
    type Error = GeometryError;
    fn try_from(legs: Vec<Leg>) -> Result<Self, GeometryError> {
        Self::new(legs)
    }
}

impl From<Geometry> for Vec<Leg> {
    fn from(g: Geometry) -> Self {
        g.legs
    }
}

impl Geometry {
    /// Checks and wraps the legs.
    pub fn new(legs: Vec<Leg>) -> Result<Self, GeometryError> {
        if legs.is_empty() || legs.len() > MAX_LEGS {
            return Err(GeometryError::LegCount {
                got: legs.len(),
                max: MAX_LEGS,
            });
        }
        for (i, leg) in legs.iter().enumerate() {
            for (field, value) in [
                ("x_m", leg.x_m),
                ("y_m", leg.y_m),
                ("l_min_m", leg.l_min_m),
                ("l_max_m", leg.l_max_m),
            ] {
                if !value.is_finite() {
                    return Err(GeometryError::NotFinite {
                        leg: i,
                        field,
                        value,
                    });
                }
            }
            if !(leg.l_min_m > 0.0 && leg.l_min_m < leg.l_max_m) {
                return Err(GeometryError::Stroke {
                    leg: i,
                    l_min_m: leg.l_min_m,
                    l_max_m: leg.l_max_m,
                });
            }
        }
        Ok(Self { legs })
    }

    /// Number of legs.
    pub fn len(&self) -> usize {
        self.legs.len()
    }

    /// Always false: a geometry has at least one leg.
    pub fn is_empty(&self) -> bool {
        self.legs.is_empty()
    }

    /// The legs, in index order.
    pub fn legs(&self) -> &[Leg] {
        &self.legs
    }

    /// Moves leg `i`'s hip to `(x_m, y_m)` in the body frame (a frame walker's drive moves
    /// the hips of the frame it slides); refused, the hip unchanged, when not finite.
    pub fn set_hip(&mut self, i: usize, (x_m, y_m): (f64, f64)) -> Result<(), GeometryError> {
        for (field, value) in [("x_m", x_m), ("y_m", y_m)] {
            if !value.is_finite() {
                return Err(GeometryError::NotFinite {
                    leg: i,
                    field,
                    value,
                });
            }
        }
        if let Some(l) = self.legs.get_mut(i) {
            (l.x_m, l.y_m) = (x_m, y_m);
        }
        Ok(())
    }

    /// Hip of leg `i` as a body-frame vector.
    pub fn hip(&self, i: usize) -> Vector3<f64> {
        let l = &self.legs[i];
        Vector3::new(l.x_m, l.y_m, 0.0)
    }

    /// Default nominal length, Eq 49: mid-stroke, averaged over the legs.
    pub fn mid_stroke_m(&self) -> f64 {
        self.legs
            .iter()
            .map(|l| 0.5 * (l.l_min_m + l.l_max_m))
            .sum::<f64>()
            / self.legs.len() as f64
    }

    /// Name of leg `i`, or `"?"` when out of range.
    pub fn name(&self, i: usize) -> &str {
        self.legs.get(i).map_or("?", |l| l.name.as_str())
    }
}

/// Body attitude: pitch `theta` about body x and roll `gamma` about body y, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Attitude {
    /// Pitch, rotation about body x, radians (the report's theta).
    pub pitch_rad: f64,
    /// Roll, rotation about body y, radians (the report's gamma).
    pub roll_rad: f64,
}

impl Attitude {
    /// From degrees.
    pub fn from_deg(pitch_deg: f64, roll_deg: f64) -> Self {
        Self {
            pitch_rad: pitch_deg.to_radians(),
            roll_rad: roll_deg.to_radians(),
        }
    }

    /// `self + s * (other - self)`.
    pub fn lerp(self, other: Self, s: f64) -> Self {
        Self {
            pitch_rad: self.pitch_rad + s * (other.pitch_rad - self.pitch_rad),
            roll_rad: self.roll_rad + s * (other.roll_rad - self.roll_rad),
        }
    }

    /// Both angles finite and inside the report's range (-90 deg, 90 deg].
    pub fn is_valid(self) -> bool {
        let ok = |a: f64| {
            a.is_finite() && a > -std::f64::consts::FRAC_PI_2 && a <= std::f64::consts::FRAC_PI_2
        };
        ok(self.pitch_rad) && ok(self.roll_rad)
    }

    /// Extracts pitch and roll from a body-to-world rotation of any yaw
    /// (`R = Rz(psi) Rx(theta) Ry(gamma)`): the third row does not depend on yaw.
    pub fn from_matrix(r: &Matrix3<f64>) -> Self {
        let pitch = r[(2, 1)].clamp(-1.0, 1.0).asin();
        let roll = (-r[(2, 0)]).atan2(r[(2, 2)]);
        Self {
            pitch_rad: pitch,
            roll_rad: roll,
        }
    }
}

/// The rotation convention, stated once: `R = Rx(pitch) * Ry(roll)` (leveling-math.md §1).
pub fn rotation(a: Attitude) -> Matrix3<f64> {
    let (st, ct) = a.pitch_rad.sin_cos();
    let (sg, cg) = a.roll_rad.sin_cos();
    // Rx(t) * Ry(g), multiplied out.
    Matrix3::new(cg, 0.0, sg, st * sg, ct, -st * cg, -ct * sg, st, ct * cg)
}

/// A maneuver: a walker, the stance it starts from and the absolute attitude it is to reach
/// (the inputs of every leveling method).
#[derive(Debug, Clone, Copy)]
pub struct Maneuver<'a> {
    /// The walker.
    pub geometry: &'a Geometry,
    /// Where it starts.
    pub stance: &'a Stance,
    /// The absolute attitude to reach.
    pub target: Attitude,
}

impl Maneuver<'_> {
    /// (sin, cos) of the start's pitch `theta_1`, the target's pitch `theta_2`, the start's
    /// roll `gamma_1` and the target's roll `gamma_2`, in that order: what Eq 6-7, 17 and
    /// 39 are written in.
    pub fn sin_cos(&self) -> [(f64, f64); 4] {
        let (start, target) = (self.stance.attitude, self.target);
        [
            start.pitch_rad.sin_cos(),
            target.pitch_rad.sin_cos(),
            start.roll_rad.sin_cos(),
            target.roll_rad.sin_cos(),
        ]
    }
}

/// What one sensor sample says about the legs: lengths, contacts, normal forces, attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stance {
    /// Number of legs in use (the first `n` entries of each buffer).
    pub n: usize,
    /// Vertical leg lengths, metres.
    pub length_m: LegBuf,
    /// Ground contact per foot.
    pub contact: [bool; MAX_LEGS],
    /// Normal foot force per foot, newtons.
    pub normal_force_n: LegBuf,
    /// Body attitude.
    pub attitude: Attitude,
}

impl Stance {
    /// A stance with the given lengths, every foot in contact carrying equal force.
    pub fn uniform(lengths_m: &[f64], attitude: Attitude) -> Self {
        let n = lengths_m.len().min(MAX_LEGS);
        let mut s = Self {
            n,
            length_m: [0.0; MAX_LEGS],
            contact: [false; MAX_LEGS],
            normal_force_n: [0.0; MAX_LEGS],
            attitude,
        };
        s.length_m[..n].copy_from_slice(&lengths_m[..n]);
        s.contact[..n].fill(true);
        s.normal_force_n[..n].fill(1.0);
        s
    }

    /// Number of feet in ground contact.
    pub fn contacts(&self) -> usize {
        self.contact[..self.n].iter().filter(|c| **c).count()
    }
}

/// Body-frame vector from the hip origin to foot `i`: `h_i - l_i e_z`.
pub(crate) fn foot_body(g: &Geometry, i: usize, l: f64) -> Vector3<f64> {
    let h = g.hip(i);
    Vector3::new(h.x, h.y, -l)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_rx_times_ry() {
        let a = Attitude::from_deg(12.0, -7.0);
        let rx = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), a.pitch_rad);
        let ry = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), a.roll_rad);
        let want = (rx * ry).into_inner();
        assert!((rotation(a) - want).abs().max() < 1e-15);
    }

    #[test]
    fn attitude_round_trips_through_matrix_with_yaw() {
        let a = Attitude::from_deg(20.0, -35.0);
        let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 0.7).into_inner();
        let b = Attitude::from_matrix(&(rz * rotation(a)));
        assert!((a.pitch_rad - b.pitch_rad).abs() < 1e-12);
        assert!((a.roll_rad - b.roll_rad).abs() < 1e-12);
    }

    #[test]
    fn positive_pitch_raises_the_left_side() {
        let r = rotation(Attitude::from_deg(10.0, 0.0));
        assert!((r * Vector3::new(0.0, 1.0, 0.0)).z > 0.0);
        let r = rotation(Attitude::from_deg(0.0, 10.0));
        assert!(
            (r * Vector3::new(1.0, 0.0, 0.0)).z < 0.0,
            "positive roll lowers the front"
        );
    }

    #[test]
    fn geometry_rejects_bad_legs() {
        let leg = |l_min_m, l_max_m| Leg {
            name: "a".into(),
            x_m: 0.0,
            y_m: 0.0,
            l_min_m,
            l_max_m,
        };
        assert!(matches!(
            Geometry::new(vec![]),
            Err(GeometryError::LegCount { got: 0, .. })
        ));
        assert!(matches!(
            Geometry::new(vec![leg(0.5, 0.5)]),
            Err(GeometryError::Stroke { leg: 0, .. })
        ));
        assert!(matches!(
            Geometry::new(vec![leg(0.2, 0.9), leg(f64::NAN, 1.0)]),
            Err(GeometryError::NotFinite {
                leg: 1,
                field: "l_min_m",
                ..
            })
        ));
        assert!(Geometry::new(vec![leg(0.2, 0.9)]).is_ok());
    }
}
