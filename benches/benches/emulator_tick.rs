//! One emulator tick (actuators, static pose solve, anchors) for the 8-leg default rig, both
//! standing still and during a maneuver.

use criterion::{Criterion, criterion_group, criterion_main};
use minslip_emulator::Emulator;
use minslip_rig::Rig;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let mut e = Emulator::new(&rig).unwrap_or_else(|e| panic!("{e}"));
    let hold = *e.lengths();
    c.bench_function("emulator_tick/8_legs_standing", |b| {
        b.iter(|| {
            let _ = e.set_setpoints(&hold);
            black_box(e.tick().map(|i| i.iterations).unwrap_or(0))
        })
    });
    let mut e = Emulator::new(&rig).unwrap_or_else(|e| panic!("{e}"));
    let start = *e.lengths();
    let mut k = 0u64;
    c.bench_function("emulator_tick/8_legs_moving", |b| {
        b.iter(|| {
            // A slow back-and-forth on alternate legs: contacts load, unload and slip.
            k += 1;
            let s = ((k % 4000) as f64 / 4000.0 * std::f64::consts::TAU).sin() * 0.05;
            let mut sp = start;
            for (i, v) in sp.iter_mut().enumerate().take(8) {
                *v += if i % 2 == 0 { s } else { -s };
            }
            let _ = e.set_setpoints(&sp);
            black_box(e.tick().map(|i| i.iterations).unwrap_or(0))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
