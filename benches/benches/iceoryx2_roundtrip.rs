//! An in-process iceoryx2 loan/write/send + receive round trip of a loop sample, with and
//! without the event notification.

use criterion::{Criterion, criterion_group, criterion_main};
use iceoryx2::prelude::ipc;
use minslip_messages::setpoints::Setpoints;
use minslip_transport::iox::Iox;
use minslip_transport::{Publish, Subscribe, Transport};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let prefix = format!("minslipbench_{}_", std::process::id());
    let t = Iox::<ipc::Service>::new("bench", &prefix).unwrap_or_else(|e| panic!("{e}"));
    let mut publ = t.publisher::<Setpoints>().unwrap_or_else(|e| panic!("{e}"));
    let mut sub = t
        .subscriber::<Setpoints>()
        .unwrap_or_else(|e| panic!("{e}"));
    let mut seq = 0u64;
    c.bench_function("iceoryx2/loan_send_notify_receive", |b| {
        b.iter(|| {
            seq += 1;
            let _ = publ.publish_with(|s| {
                s.seq = seq;
                s.length_m[0] = seq as f64;
            });
            let _ = sub.drain_notifications();
            black_box(sub.recv_with(|s| s.seq).ok().flatten())
        })
    });
    drop((publ, sub, t));
    minslip_transport::cleanup::remove_shm_files(&prefix);
}

criterion_group!(benches, bench);
criterion_main!(benches);
