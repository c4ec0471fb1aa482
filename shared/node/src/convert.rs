//! Conversions between message arrays and the math crate's types, at the edge.

use minslip_math::{Attitude, MAX_LEGS, Stance};
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::sensor_sample::SensorSample;

/// The stance a sensor sample describes.
pub fn stance(s: &SensorSample) -> Stance {
    let n = (s.n_legs as usize).min(minslip_messages::MAX_LEGS);
    let mut st = Stance {
        n,
        length_m: [0.0; MAX_LEGS],
        contact: [false; MAX_LEGS],
        normal_force_n: [0.0; MAX_LEGS],
        attitude: Attitude {
            pitch_rad: s.pitch_rad,
            roll_rad: s.roll_rad,
        },
    };
    for i in 0..n {
        st.length_m[i] = s.length_m[i];
        st.contact[i] = s.contact[i] != 0;
        st.normal_force_n[i] = s.normal_force_n[i];
    }
    st
}

/// The stance a foot estimate carries (the sensor sample's it was computed from).
pub fn estimate_stance(e: &FootEstimate) -> Stance {
    let n = (e.n_legs as usize).min(minslip_messages::MAX_LEGS);
    let mut st = Stance {
        n,
        length_m: [0.0; MAX_LEGS],
        contact: [false; MAX_LEGS],
        normal_force_n: [0.0; MAX_LEGS],
        attitude: Attitude {
            pitch_rad: e.pitch_rad,
            roll_rad: e.roll_rad,
        },
    };
    for i in 0..n {
        st.length_m[i] = e.length_m[i];
        st.contact[i] = e.contact[i] != 0;
        st.normal_force_n[i] = e.normal_force_n[i];
    }
    st
}
