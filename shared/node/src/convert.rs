//! Conversions between message arrays and the math crate's types, at the edge.

use minslip_math::{Attitude, MAX_LEGS, Stance};
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::sensor_sample::SensorSample;

/// A stance from a sample's per-leg arrays (the first `n_legs`, capped at `MAX_LEGS`) and
/// attitude: the one conversion both sample kinds go through.
fn stance_of(
    n_legs: u32,
    att: Attitude,
    length_m: &[f64],
    contact: &[u8],
    normal_force_n: &[f64],
) -> Stance {
    let n = (n_legs as usize).min(minslip_messages::MAX_LEGS);
    let mut st = Stance {
        n,
        length_m: [0.0; MAX_LEGS],
        contact: [false; MAX_LEGS],
        normal_force_n: [0.0; MAX_LEGS],
        attitude: att,
    };
    for i in 0..n {
        st.length_m[i] = length_m[i];
        st.contact[i] = contact[i] != 0;
        st.normal_force_n[i] = normal_force_n[i];
    }
    st
}

/// The stance a sensor sample describes.
pub fn stance(s: &SensorSample) -> Stance {
    let att = Attitude {
        pitch_rad: s.pitch_rad,
        roll_rad: s.roll_rad,
    };
    stance_of(s.n_legs, att, &s.length_m, &s.contact, &s.normal_force_n)
}

/// The stance a foot estimate carries (the sensor sample's it was computed from).
pub fn estimate_stance(e: &FootEstimate) -> Stance {
    let att = Attitude {
        pitch_rad: e.pitch_rad,
        roll_rad: e.roll_rad,
    };
    stance_of(e.n_legs, att, &e.length_m, &e.contact, &e.normal_force_n)
}
