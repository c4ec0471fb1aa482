//! The load of a "hog" configuration: one spinning SCHED_OTHER thread per CPU.

use minslip_transport::rt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// CPU hogs: one spinning SCHED_OTHER thread per CPU while alive.
pub(crate) struct Hog {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Hog {
    pub(crate) fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..rt::cpus_online())
            .map(|cpu| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let _ = rt::set_affinity(&[cpu]);
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
            })
            .collect();
        Self { stop, threads }
    }

    pub(crate) fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads {
            let _ = t.join();
        }
    }
}
