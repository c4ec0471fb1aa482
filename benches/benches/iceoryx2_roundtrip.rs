//! An in-process iceoryx2 loan/write/send/notify + receive round trip of a loop sample, for
//! iceoryx2's default `ipc::Service` and minslip's own `LoopIpc` (futex events, pooled
//! sample state).

use criterion::{Criterion, criterion_group, criterion_main};
use iceoryx2::prelude::ipc;
use minslip_messages::setpoints::Setpoints;
use minslip_transport::iox::{Iox, LoopIpc, LoopService};
use minslip_transport::{Publish, Subscribe, Transport};
use std::hint::black_box;

fn round_trip<S: LoopService>(c: &mut Criterion, name: &str) {
    let prefix = format!("minslipbench{name}_{}_", std::process::id());
    let t = Iox::<S>::new("bench", &prefix).unwrap_or_else(|e| panic!("{e}"));
    let mut publ = t.publisher::<Setpoints>().unwrap_or_else(|e| panic!("{e}"));
    let mut sub = t
        .subscriber::<Setpoints>()
        .unwrap_or_else(|e| panic!("{e}"));
    let mut seq = 0u64;
    c.bench_function(&format!("iceoryx2/{name}/loan_send_notify_receive"), |b| {
        b.iter(|| {
            seq += 1;
            let _ = publ.publish_with(|s| {
                s.env.seq = seq;
                s.length_m[0] = seq as f64;
            });
            let _ = sub.drain_notifications();
            black_box(sub.recv_with(|s| s.env.seq).ok().flatten())
        })
    });
    drop((publ, sub, t));
    minslip_transport::cleanup::remove_shm_files(&prefix);
}

fn bench(c: &mut Criterion) {
    round_trip::<ipc::Service>(c, "ipc");
    round_trip::<LoopIpc>(c, "loop");
}

criterion_group!(benches, bench);
criterion_main!(benches);
