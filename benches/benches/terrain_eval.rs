//! One height-and-gradient evaluation of each seeded terrain generator (what the emulator's
//! contacts, the terrain mapper's rays and `minslip terrain` pay per point), beside a height
//! map's bilinear lookup.

use criterion::{Criterion, criterion_group, criterion_main};
use minslip_math::generate::{Generated, Generator, GeneratorKind};
use minslip_math::terrain::HeightMap;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    for &kind in GeneratorKind::ALL {
        let g = Generated::new(Generator::defaults(kind), 1).unwrap_or_else(|e| panic!("{e}"));
        let mut k = 0u64;
        c.bench_function(&format!("terrain_eval/{kind}"), |b| {
            b.iter(|| {
                k += 1;
                let (x, y) = ((k % 997) as f64 * 0.013, (k % 1009) as f64 * 0.021);
                black_box((g.height_at(x, y), g.gradient_at(x, y)))
            })
        });
    }
    let m = HeightMap::new((0.0, 0.0), (0.05, 0.05), (200, 200), vec![0.1; 40_000])
        .unwrap_or_else(|e| panic!("{e}"));
    let mut k = 0u64;
    c.bench_function("terrain_eval/height-map", |b| {
        b.iter(|| {
            k += 1;
            let (x, y) = ((k % 997) as f64 * 0.009, (k % 1009) as f64 * 0.009);
            black_box((m.height_at(x, y), m.normal_at(x, y)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
