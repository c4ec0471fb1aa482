//! The statistics' building blocks: latency histograms of nanoseconds made once at start-up
//! (`new_histogram`), their serde form in a statistics record (`Hist`, HdrHistogram's V2
//! encoding), and the allocation accounting of a loop thread (`Allocs`).

use hdrhistogram::Histogram;
use hdrhistogram::serialization::{Deserializer, Serializer, V2Serializer};
use serde::{Deserialize, Serialize};

/// A latency histogram of nanoseconds: 1 ns to 10 s at 3 significant digits, allocated once
/// at start-up (recording never allocates).
pub fn new_histogram() -> Result<Histogram<u64>, hdrhistogram::CreationError> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3)
}

/// `N` empty latency histograms (start-up only: they allocate).
pub fn new_histograms<const N: usize>() -> Result<[Histogram<u64>; N], hdrhistogram::CreationError>
{
    let mut v = Vec::with_capacity(N);
    for _ in 0..N {
        v.push(new_histogram()?);
    }
    // N elements were pushed: the conversion cannot fail; map it to the crate's error anyway.
    v.try_into()
        .map_err(|_| hdrhistogram::CreationError::HighLessThanTwiceLow)
}

/// A histogram as it travels in a statistics file: HdrHistogram's V2 encoding.
#[derive(Debug, Clone, PartialEq)]
pub struct Hist(pub Histogram<u64>);

impl Serialize for Hist {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut buf = Vec::new();
        V2Serializer::new()
            .serialize(&self.0, &mut buf)
            .map_err(serde::ser::Error::custom)?;
        s.serialize_bytes(&buf)
    }
}

impl<'de> Deserialize<'de> for Hist {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let bytes: Vec<u8> = serde::de::Deserialize::deserialize(d)?;
        Deserializer::new()
            .deserialize(&mut bytes.as_slice())
            .map(Hist)
            .map_err(serde::de::Error::custom)
    }
}

impl From<&Histogram<u64>> for Hist {
    fn from(h: &Histogram<u64>) -> Self {
        Hist(h.clone())
    }
}

/// Heap allocations of the loop thread after start-up (`alloc`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Allocs {
    /// Allocations counted; `None`: the process did not count (no counting allocator).
    pub after_start: Option<u64>,
    /// Loop iterations over which they were counted (ticks, or samples handled).
    pub iterations: u64,
    /// Page faults the loop thread took over those iterations (`None`: not counted).
    pub page_faults: Option<u64>,
    /// CPU time the process (all its threads) used after the warm-up, and the time that
    /// passed meanwhile, ns (`None`: not counted).
    pub cpu_ns: Option<(u64, u64)>,
}

impl Allocs {
    /// This thread's count so far, for a loop that ran `iterations` in all (the count started
    /// again after the first [`crate::alloc::WARMUP`], see [`Allocs::warm`]).
    pub fn now(iterations: u64) -> Self {
        let after_start = crate::alloc::counted();
        Self {
            after_start,
            iterations: iterations.saturating_sub(crate::alloc::WARMUP),
            page_faults: after_start.and(crate::alloc::faults_since_start()),
            cpu_ns: after_start.and(crate::alloc::cpu_since_start_ns()),
        }
    }

    /// Call once per loop iteration with the iterations so far: at the end of the warm-up,
    /// the count starts again from zero.
    pub fn warm(iterations: u64) {
        if iterations == crate::alloc::WARMUP {
            crate::alloc::start_counting();
        }
    }

    /// The share of one core the process used after the warm-up (CPU time over the time that
    /// passed).
    pub fn cpu_share(&self) -> Option<f64> {
        let (cpu, wall) = self.cpu_ns?;
        (wall > 0).then(|| cpu as f64 / wall as f64)
    }

    /// Allocations per iteration, if counted (not when the loop never got past its warm-up:
    /// start-up allocations are not per iteration).
    pub fn per_iteration(&self) -> Option<f64> {
        let n = self.after_start?;
        (self.iterations > 0).then(|| n as f64 / self.iterations as f64)
    }
}
