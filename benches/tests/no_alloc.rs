//! No heap allocation per call on the per-tick paths: the leveling computation and the
//! emulator tick, counted by a global counting allocator.

use minslip_benches::{LEG_COUNTS, per_tick, walker};
use minslip_emulator::Emulator;
use minslip_math::{MAX_LEGS, Method};
use minslip_rig::Rig;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);

// SAFETY: forwards to the system allocator, only counting.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations(f: impl FnOnce()) -> u64 {
    let before = ALLOCS.load(Ordering::SeqCst);
    f();
    ALLOCS.load(Ordering::SeqCst) - before
}

// One test function: the counter is global, parallel tests would disturb each other.
#[test]
fn per_tick_paths_do_not_allocate() {
    for n in LEG_COUNTS {
        let (g, st, terrain) = walker(n);
        for &method in Method::ALL {
            let mut out = [0.0; MAX_LEGS];
            let mut v = 0.0;
            let a = allocations(|| {
                for _ in 0..100 {
                    v += per_tick(&g, &st, &terrain, method, &mut out);
                }
            });
            assert!(v.is_finite(), "{n} legs, {}: no plan", method.as_str());
            assert_eq!(
                a,
                0,
                "{n} legs, {}: {a} allocations in 100 ticks",
                method.as_str()
            );
        }
    }
    let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
    let mut e = Emulator::new(&rig).unwrap_or_else(|e| panic!("{e}"));
    let mut sp = *e.lengths();
    sp[0] += 0.02;
    sp[5] -= 0.02;
    let a = allocations(|| {
        for _ in 0..1000 {
            let _ = e.set_setpoints(&sp);
            let _ = e.tick();
            let _ = e.frame();
        }
    });
    assert_eq!(a, 0, "emulator: {a} allocations in 1000 ticks");
}
