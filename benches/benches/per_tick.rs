//! The whole per-tick leveling computation (slopes + non-slip foot + solve + trajectory step)
//! for 2, 6, 8 and 32 legs, every method.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use minslip_benches::{LEG_COUNTS, per_tick, walker};
use minslip_math::{MAX_LEGS, Method};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("per_tick");
    for method in [Method::Msza, Method::MszaExact, Method::Iaza, Method::Sza] {
        for n in LEG_COUNTS {
            let (g, st, terrain) = walker(n);
            let mut out = [0.0; MAX_LEGS];
            group.bench_with_input(BenchmarkId::new(method.as_str(), n), &n, |b, _| {
                b.iter(|| {
                    black_box(per_tick(
                        black_box(&g),
                        black_box(&st),
                        &terrain,
                        method,
                        &mut out,
                    ))
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
