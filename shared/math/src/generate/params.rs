//! A generator's parameters by rig key: where each lives in the generator's struct.

use super::{Boulders, CraterRim, Generator, Rough, Slope, Steps};

/// Where a parameter lives.
pub(super) enum Slot<'a> {
    Real(&'a mut f64),
    Count(&'a mut u32),
}

pub(super) fn rough_slot<'a>(r: &'a mut Rough, key: &str) -> Option<Slot<'a>> {
    match key {
        "amplitude_m" => Some(Slot::Real(&mut r.amplitude_m)),
        "feature_m" => Some(Slot::Real(&mut r.feature_m)),
        "octaves" => Some(Slot::Count(&mut r.octaves)),
        _ => None,
    }
}

/// Parameter `key` of `g`, if it has one.
pub(super) fn slot<'a>(g: &'a mut Generator, key: &str) -> Option<Slot<'a>> {
    use Slot::{Count, Real};
    match g {
        Generator::Rough(r) => rough_slot(r, key),
        Generator::Slope(Slope {
            along_deg,
            across_deg,
            rough,
        }) => match key {
            "along_deg" => Some(Real(along_deg)),
            "across_deg" => Some(Real(across_deg)),
            _ => rough_slot(rough, key),
        },
        Generator::Steps(Steps {
            height_m,
            run_m,
            first_m,
            count,
            edge_m,
            rough,
        }) => match key {
            "height_m" => Some(Real(height_m)),
            "run_m" => Some(Real(run_m)),
            "first_m" => Some(Real(first_m)),
            "count" => Some(Count(count)),
            "edge_m" => Some(Real(edge_m)),
            _ => rough_slot(rough, key),
        },
        Generator::Boulders(Boulders {
            spacing_m,
            fill,
            radius_m,
            height_m,
            rough,
        }) => match key {
            "spacing_m" => Some(Real(spacing_m)),
            "fill" => Some(Real(fill)),
            "radius_m" => Some(Real(radius_m)),
            "height_m" => Some(Real(height_m)),
            _ => rough_slot(rough, key),
        },
        Generator::CraterRim(CraterRim {
            climb_deg,
            climb_length_m,
            rim_width_m,
            descent_deg,
            descent_length_m,
            rough,
        }) => match key {
            "climb_deg" => Some(Real(climb_deg)),
            "climb_length_m" => Some(Real(climb_length_m)),
            "rim_width_m" => Some(Real(rim_width_m)),
            "descent_deg" => Some(Real(descent_deg)),
            "descent_length_m" => Some(Real(descent_length_m)),
            _ => rough_slot(rough, key),
        },
    }
}
