//! The checks before a step (footholds against the strokes, the terrain and its
//! inclination; the slide's clearance; the standing frame's margin; the body raise that makes
//! room) and the lifted feet's path profile they leave for the step.

use crate::{FrameName, Ground, MAX_LEGS, Observation, Planner, StopReason, support};
use nalgebra::{Matrix3, Vector3};

/// Spacing of the terrain samples along a lifted foot's path, m (coarser when the path is
/// longer than [`PROFILE_LEN`] of them).
const PATH_STEP_M: f64 = 0.02;

/// Samples of a lifted foot's path profile.
pub const PROFILE_LEN: usize = 160;

/// Share of the legs' speed limit the profile plans a lifted foot to rise at while the drive
/// slides it (the rest is margin for the actuators' lag).
pub const RISE_SHARE: f64 = 0.8;

/// A lifted foot's path from where it lifts, sampled every `PATH_STEP_M` or more: the height
/// it must keep at each sample (`need`, clearance included), `to_k` the sample where it comes
/// down (the rest look ahead past it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Profile {
    pub(crate) to_k: usize,
    pub(crate) len: usize,
    pub(crate) need: [f64; PROFILE_LEN],
}

impl Default for Profile {
    fn default() -> Self {
        Self {
            to_k: 0,
            len: 0,
            need: [0.0; PROFILE_LEN],
        }
    }
}

/// Body raises tried for one stride (each from the last one's shortfall).
const RAISE_TRIES: u32 = 4;

impl Planner {
    /// [`Planner::check`], and where a leg's stroke is what fails it, again with the body
    /// raised (or lowered) by the common leg change that would make room, as far as every
    /// leg's stroke allows: `(margin, raise)`. The step then starts with that change (a pure
    /// vertical move of the body, slipping no foot).
    pub(crate) fn check_raised(
        &mut self,
        obs: &Observation,
        ground: &dyn Ground,
        f: FrameName,
        from: f64,
        to: f64,
    ) -> Result<(f64, f64), StopReason> {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..self.n {
            lo = lo.max(self.l_min[i] - obs.lengths_m[i]);
            hi = hi.min(self.l_max[i] - obs.lengths_m[i]);
        }
        let mut raise = 0.0;
        let mut err = None;
        for _ in 0..RAISE_TRIES {
            let mut o = *obs;
            for l in &mut o.lengths_m[..self.n] {
                *l += raise;
            }
            o.position_m += obs.rotation * Vector3::new(0.0, 0.0, raise);
            match self.check(&o, ground, f, from, to) {
                Ok(m) => return Ok((m, raise)),
                Err(
                    e @ StopReason::Stroke {
                        need_m,
                        min_m,
                        max_m,
                        ..
                    },
                ) => {
                    // A longer leg is needed where it is short, a shorter one where it is
                    // long; a millimetre beyond, so the next check passes.
                    let next = if need_m < min_m {
                        raise + (min_m - need_m) + 1e-3
                    } else {
                        raise - (need_m - max_m) - 1e-3
                    };
                    if !(lo..=hi).contains(&next) {
                        return Err(e);
                    }
                    raise = next;
                    err = Some(e);
                }
                Err(e) => return Err(e),
            }
        }
        Err(err.unwrap_or(StopReason::NoPlane))
    }

    /// The profile of a lifted foot's path from `a` to `b` (world x, y) and `lookahead_m`
    /// past it: at each sample the height the foot must keep, so that rising at
    /// [`RISE_SHARE`] of its leg's speed while the drive slides it at full speed it clears
    /// every later sample by `clearance_m` (worked backwards from the end).
    fn profile(
        &self,
        ground: &dyn Ground,
        i: usize,
        a: (f64, f64),
        b: (f64, f64),
        fwd: (f64, f64),
    ) -> Result<Profile, StopReason> {
        let gait = &self.frames.gait;
        let span = (b.0 - a.0).hypot(b.1 - a.1);
        let dir = if span > 1e-9 {
            ((b.0 - a.0) / span, (b.1 - a.1) / span)
        } else {
            fwd
        };
        let total = span + gait.lookahead_m;
        let ds = PATH_STEP_M.max(total / (PROFILE_LEN - 1) as f64);
        let len = ((total / ds).floor() as usize + 1).min(PROFILE_LEN);
        let mut pr = Profile {
            to_k: ((span / ds).round() as usize).min(len - 1),
            len,
            need: [0.0; PROFILE_LEN],
        };
        for k in 0..len {
            let d = k as f64 * ds;
            let (x, y) = (a.0 + dir.0 * d, a.1 + dir.1 * d);
            pr.need[k] = ground.height_at(i, x, y).ok_or(StopReason::OffTerrain {
                leg: i,
                x_m: x,
                y_m: y,
            })?;
        }
        let rate = RISE_SHARE * self.v_max[i] / self.frames.drive.v_max_mps;
        let ground_m = pr.need;
        let mut next = f64::NEG_INFINITY;
        for k in (0..len).rev() {
            // A sample's neighbour too: the ground between two samples can be higher.
            let h = ground_m[k].max(ground_m[(k + 1).min(len - 1)]);
            let need = (h + gait.clearance_m).max(next - ds * rate);
            pr.need[k] = need;
            next = need;
        }
        Ok(pr)
    }

    /// The walking direction in the world's ground plane (the body's +y), unit.
    fn forward(r: &Matrix3<f64>) -> (f64, f64) {
        let y = r * Vector3::y();
        let len = y.x.hypot(y.y).max(1e-12);
        (y.x / len, y.y / len)
    }

    /// The step of frame `f` from drive `from` to `to`: footholds against the stroke and the
    /// terrain, the slide's clearance, the standing frame's margin. Returns the margin.
    fn check(
        &mut self,
        obs: &Observation,
        ground: &dyn Ground,
        f: FrameName,
        from: f64,
        to: f64,
    ) -> Result<f64, StopReason> {
        let (p, r) = (obs.position_m, obs.rotation);
        // The frame the drive moves slides over the ground; the body's own frame moves the
        // body (the other frame's feet stay planted).
        let body_shift = if f == self.frames.drive.moves {
            0.0
        } else {
            from - to
        };
        let p_new = p + r * Vector3::new(0.0, body_shift, 0.0);
        let fwd = Self::forward(&r);
        let max_slope = self.frames.gait.max_foothold_slope_rad;
        for i in 0..self.n {
            if self.frame_of(i) != f {
                continue;
            }
            let l = obs.lengths_m[i];
            let now = self.foot(&p, &r, i, from, l);
            let next = self.foot(&p_new, &r, i, to, l);
            let off = StopReason::OffTerrain {
                leg: i,
                x_m: next.x,
                y_m: next.y,
            };
            let h_next = ground.height_at(i, next.x, next.y).ok_or(off)?;
            let slope = ground.slope_at(i, next.x, next.y).ok_or(off)?;
            if slope > max_slope {
                return Err(StopReason::Foothold {
                    leg: i,
                    x_m: next.x,
                    y_m: next.y,
                    slope_deg: slope.to_degrees(),
                    max_deg: max_slope.to_degrees(),
                });
            }
            let need = self.length_for(&p_new, &r, i, to, h_next);
            if !(self.l_min[i]..=self.l_max[i]).contains(&need) {
                return Err(StopReason::Stroke {
                    leg: i,
                    need_m: need,
                    min_m: self.l_min[i],
                    max_m: self.l_max[i],
                    what: "reach its next foothold",
                });
            }
            let pr = self.profile(ground, i, (now.x, now.y), (next.x, next.y), fwd)?;
            let top = pr.need[..pr.len]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            let lift = self
                .length_for(&p, &r, i, from, top)
                .min(self.length_for(&p_new, &r, i, to, top));
            if lift < self.l_min[i] {
                return Err(StopReason::Stroke {
                    leg: i,
                    need_m: lift,
                    min_m: self.l_min[i],
                    max_m: self.l_max[i],
                    what: "clear the terrain on its way",
                });
            }
            self.profile[i] = pr;
        }
        let (p, r) = (&p, &r);
        // The standing frame's feet (each seated before the lift) against the centre of
        // gravity at both ends of the slide (it moves on a line, the polygon is convex: the
        // ends bound the margin).
        let mut pts = [(0.0, 0.0); MAX_LEGS];
        let mut k = 0;
        for j in (0..self.n).filter(|&j| self.frame_of(j) != f) {
            let q = self.foot(p, r, j, from, obs.lengths_m[j]);
            pts[k] = (q.x, q.y);
            k += 1;
        }
        let mf = self.frames.drive.moving_mass_fraction;
        let cog = |pp: &Vector3<f64>, d: f64| pp + r * (self.cog0 + Vector3::new(0.0, mf * d, 0.0));
        let (c0, c1) = (cog(p, from), cog(&p_new, to));
        let margin =
            support::margin(&pts[..k], (c0.x, c0.y)).min(support::margin(&pts[..k], (c1.x, c1.y)));
        if margin < self.frames.gait.min_margin_m {
            return Err(StopReason::Stability {
                frame: f,
                margin_m: margin,
                min_m: self.frames.gait.min_margin_m,
            });
        }
        Ok(margin)
    }
}
