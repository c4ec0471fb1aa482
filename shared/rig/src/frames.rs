//! The frame walker (`legs[].frame`, `[frame_drive]`, `[gait]`): Dante's two frames of four
//! legs joined by a track, the drive that slides one along the other, and the step cycle's
//! settings. A rig without them stands as before; a rig with them can walk
//! (`minslip traverse`).
//!
//! The drive slides the frame it moves (`frame_drive.moves`) along the body's +y axis, the
//! walking direction (`minslip_math::generate`); the body frame is fixed to the other frame.
//! Drive position 0 is the hips as the leg tables write them; positive moves the moving
//! frame's hips forward.

use crate::check::Ctx;
use crate::raw::RawRig;
use crate::{PlanarMode, RigError};
use minslip_math::Geometry;
use serde::{Deserialize, Serialize};

minslip_names::named! {
    /// One of a frame walker's two frames.
    pub enum FrameName: "frame" {
        /// The inner frame.
        Inner = "inner",
        /// The outer frame.
        Outer = "outer",
    }
}

minslip_names::named! {
    /// The attitude a walking body levels to after each step.
    pub enum BodyAttitude: "body attitude" {
        /// Level (pitch and roll 0).
        Level = "level",
        /// Parallel to the plane fitted through the feet (least squares): the body follows the
        /// slope, keeping its legs mid-stroke where a level body would run out of stroke.
        Terrain = "terrain",
    }
}

impl FrameName {
    /// The other frame.
    pub fn other(self) -> Self {
        match self {
            Self::Inner => Self::Outer,
            Self::Outer => Self::Inner,
        }
    }
}

/// `[frame_drive]` as written.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawFrameDrive {
    pub stroke_m: Vec<f64>,
    pub v_max_mps: f64,
    pub moves: FrameName,
    #[serde(default)]
    pub moving_mass_fraction: f64,
}

/// `[gait]` as written; every key optional.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawGait {
    pub stride_m: Option<f64>,
    pub min_stride_m: Option<f64>,
    pub clearance_m: Option<f64>,
    pub lookahead_m: Option<f64>,
    pub min_margin_m: Option<f64>,
    pub max_relevels: Option<u32>,
    pub first: Option<FrameName>,
    pub body: Option<BodyAttitude>,
    pub max_foothold_slope_deg: Option<f64>,
}

/// The frame drive: an actuator with a stroke and a speed limit, like a leg.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameDrive {
    /// Drive positions reachable, m (`[min, max]`, 0 inside).
    pub stroke_m: [f64; 2],
    /// Speed limit, m/s.
    pub v_max_mps: f64,
    /// The frame the drive moves relative to the body.
    pub moves: FrameName,
    /// Share of the body's mass that moves with that frame (its centre of gravity shifts by
    /// this fraction of the drive position), 0 to 1.
    pub moving_mass_fraction: f64,
}

/// The step cycle's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gait {
    /// Stride, m: how far a frame moves in one step (the drive swings between -stride/2 and
    /// +stride/2; the first step goes from 0 to its end, half a stride).
    pub stride_m: f64,
    /// Shortest stride the planner shortens to before it stops the traverse, m.
    pub min_stride_m: f64,
    /// Height of a lifted foot above the highest terrain ahead of it, m.
    pub clearance_m: f64,
    /// How far ahead of a lifted foot the clearance looks, m.
    pub lookahead_m: f64,
    /// Smallest stability margin a step may leave the standing frame, m.
    pub min_margin_m: f64,
    /// Re-plans of a leveling before the step counts as not reaching the goal tolerance.
    pub max_relevels: u32,
    /// The frame that steps first.
    pub first: FrameName,
    /// The attitude the body levels to after each step.
    pub body: BodyAttitude,
    /// Steepest ground a foot may be set down on, rad.
    pub max_foothold_slope_rad: f64,
}

/// A frame walker: each leg's frame, the drive and the gait.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameWalker {
    /// The frame of each leg.
    pub leg_frame: Vec<FrameName>,
    /// The frame drive.
    pub drive: FrameDrive,
    /// The step cycle.
    pub gait: Gait,
}

impl FrameWalker {
    /// Whether leg `i` rides on the frame the drive moves.
    pub fn moves_with_drive(&self, i: usize) -> bool {
        self.leg_frame.get(i) == Some(&self.drive.moves)
    }

    /// The legs of `frame`.
    pub fn legs_of(&self, frame: FrameName) -> impl Iterator<Item = usize> + '_ {
        self.leg_frame
            .iter()
            .enumerate()
            .filter(move |(_, f)| **f == frame)
            .map(|(i, _)| i)
    }
}

/// Checks the frame walker's keys: every leg has a frame or none does; a rig with frames has
/// a drive, a rig without has neither drive nor gait.
pub(crate) fn frames(
    c: &Ctx<'_>,
    r: &RawRig,
    g: &Geometry,
    planar: Option<PlanarMode>,
) -> Result<Option<FrameWalker>, RigError> {
    let given: Vec<Option<FrameName>> = r.legs.iter().map(|l| l.frame).collect();
    let Some(first_with) = given.iter().position(Option::is_some) else {
        if r.frame_drive.is_some() {
            return Err(c.err(
                "frame_drive",
                "(table)",
                "a frame drive needs legs[].frame on every leg",
            ));
        }
        if r.gait.is_some() {
            return Err(c.err(
                "gait",
                "(table)",
                "a gait needs a frame walker (legs[].frame and [frame_drive])",
            ));
        }
        return Ok(None);
    };
    if let Some(i) = given.iter().position(Option::is_none) {
        return Err(c.err(
            format!("legs[{i}].frame"),
            "(missing)",
            format!(
                "give every leg a frame or none (legs[{first_with}].frame is \"{}\")",
                given[first_with].map_or("", FrameName::as_str)
            ),
        ));
    }
    let leg_frame: Vec<FrameName> = given.into_iter().flatten().collect();
    if let Some(p) = planar {
        return Err(c.err(
            "emulator.planar",
            format!("\"{p}\""),
            "a frame walker stands on its frames in 3-D: planar emulation has no support polygon",
        ));
    }
    for &f in FrameName::ALL {
        let pts: Vec<(f64, f64)> = leg_frame
            .iter()
            .zip(g.legs())
            .filter(|(lf, _)| **lf == f)
            .map(|(_, l)| (l.x_m, l.y_m))
            .collect();
        if minslip_math::support::margin(&pts, (0.0, 0.0)) == f64::NEG_INFINITY && !pts.is_empty() {
            return Err(c.err(
                "legs[].frame",
                format!("\"{f}\""),
                format!(
                    "the {f} frame's {} hip(s) lie on one line or fewer than three: it cannot hold the body alone",
                    pts.len()
                ),
            ));
        }
        if pts.is_empty() {
            return Err(c.err(
                "legs[].frame",
                format!("\"{}\"", f.other()),
                format!(
                    "every leg is on the {} frame: the {f} frame has none",
                    f.other()
                ),
            ));
        }
    }
    let Some(d) = &r.frame_drive else {
        return Err(c.err(
            "frame_drive",
            "(missing)",
            "a frame walker needs [frame_drive] (stroke_m, v_max_mps, moves)",
        ));
    };
    let [lo, hi] = c.coords::<2>("frame_drive.stroke_m", &d.stroke_m)?;
    if !(lo <= 0.0 && 0.0 <= hi && lo < hi) {
        return Err(c.err(
            "frame_drive.stroke_m",
            format!("[{lo}, {hi}]"),
            "needs min < max with 0 (the hips as written) inside",
        ));
    }
    let drive = FrameDrive {
        stroke_m: [lo, hi],
        v_max_mps: c.within(
            "frame_drive.v_max_mps",
            d.v_max_mps,
            f64::MIN_POSITIVE,
            100.0,
        )?,
        moves: d.moves,
        moving_mass_fraction: c.within(
            "frame_drive.moving_mass_fraction",
            d.moving_mass_fraction,
            0.0,
            1.0,
        )?,
    };
    let rg = r.gait.clone().unwrap_or_default();
    let stride = rg.stride_m.unwrap_or(0.5_f64.min(hi - lo));
    let stride = c.positive("gait.stride_m", stride)?;
    // The drive swings between -stride/2 and +stride/2.
    if -stride / 2.0 < lo - 1e-12 || stride / 2.0 > hi + 1e-12 {
        return Err(c.err(
            "gait.stride_m",
            stride,
            format!(
                "beyond the drive's stroke: the drive swings over [-{h}, {h}], frame_drive.stroke_m is [{lo}, {hi}]",
                h = stride / 2.0
            ),
        ));
    }
    let min_stride = c.positive("gait.min_stride_m", rg.min_stride_m.unwrap_or(stride / 4.0))?;
    if min_stride > stride {
        return Err(c.err(
            "gait.min_stride_m",
            min_stride,
            format!("must not exceed gait.stride_m ({stride})"),
        ));
    }
    let stroke = g
        .legs()
        .iter()
        .map(|l| l.l_max_m - l.l_min_m)
        .fold(f64::INFINITY, f64::min);
    let clearance = c.positive("gait.clearance_m", rg.clearance_m.unwrap_or(0.05))?;
    if clearance >= stroke {
        return Err(c.err(
            "gait.clearance_m",
            clearance,
            format!("must be below the shortest leg stroke ({stroke} m)"),
        ));
    }
    let max_relevels = rg.max_relevels.unwrap_or(4);
    if max_relevels > 100 {
        return Err(c.err("gait.max_relevels", max_relevels, "must be 0 to 100"));
    }
    let gait = Gait {
        stride_m: stride,
        min_stride_m: min_stride,
        clearance_m: clearance,
        lookahead_m: c.distance("gait.lookahead_m", rg.lookahead_m.unwrap_or(0.15))?,
        min_margin_m: c.distance("gait.min_margin_m", rg.min_margin_m.unwrap_or(0.1))?,
        max_relevels,
        first: rg.first.unwrap_or(drive.moves),
        body: rg.body.unwrap_or(BodyAttitude::Level),
        max_foothold_slope_rad: c
            .within(
                "gait.max_foothold_slope_deg",
                rg.max_foothold_slope_deg.unwrap_or(30.0),
                0.0,
                80.0,
            )?
            .to_radians(),
    };
    Ok(Some(FrameWalker {
        leg_frame,
        drive,
        gait,
    }))
}
