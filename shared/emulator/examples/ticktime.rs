//! Times emulator ticks over a leveling maneuver (development aid).
use minslip_emulator::Emulator;
use minslip_rig::Rig;
use std::time::Instant;
fn main() {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let mut e = Emulator::new(&rig).unwrap_or_else(|e| panic!("{e}"));
    let mut target = *e.lengths();
    for (i, t) in target.iter_mut().enumerate().take(8) { *t += if i % 3 == 0 { 0.1 } else { -0.08 }; }
    let mut worst = (0u128, 0u32);
    let mut hist = vec![0u32; 50];
    for k in 0..8000 {
        e.set_setpoints(&target);
        let t0 = Instant::now();
        let info = e.tick().unwrap_or_else(|err| panic!("{k}: {err}"));
        let dt = t0.elapsed().as_nanos();
        hist[(info.iterations as usize).min(49)] += 1;
        if dt > worst.0 { worst = (dt, info.iterations); }
    }
    eprintln!("worst {} ns at {} iterations; iteration histogram {:?}", worst.0, worst.1, &hist[..20]);
}
