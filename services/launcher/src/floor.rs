//! The platform floor: timer wake-up latency measured in the same window as the loop, by
//! `cyclictest` (Debian's rt-tests) when installed, else by a built-in probe that does the same
//! thing: one thread per CPU, an absolute 1 ms timerfd, the same scheduling as the loop.

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::timer::TickTimer;
use minslip_transport::{rt, service::new_histogram};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// A running probe.
#[derive(Debug)]
pub enum Probe {
    /// `cyclictest` child process.
    Cyclictest(Child),
    /// Built-in probe threads.
    Builtin(Vec<JoinHandle<Result<Histogram<u64>>>>, Arc<AtomicBool>),
}

/// What the probe measured.
#[derive(Debug, Clone)]
pub struct Floor {
    /// "cyclictest" or "builtin".
    pub source: &'static str,
    /// Wake-up latencies, ns (all threads).
    pub histogram: Histogram<u64>,
}

impl Floor {
    /// Wake-ups later than `deadline_us`.
    pub fn over(&self, deadline_us: f64) -> u64 {
        let lim = (deadline_us * 1e3) as u64;
        self.histogram
            .iter_recorded()
            .filter(|v| v.value_iterated_to() > lim)
            .map(|v| v.count_at_value())
            .sum()
    }
}

/// Whether `cyclictest` is on the PATH.
pub fn have_cyclictest() -> bool {
    Command::new("cyclictest")
        .arg("--help")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok()
}

/// Starts a probe on `cpus` for `duration_s`, at SCHED_FIFO `priority` (None: SCHED_OTHER).
pub fn start(
    duration_s: f64,
    cpus: &[usize],
    priority: Option<i32>,
    prefer_cyclictest: bool,
) -> Result<Probe> {
    if prefer_cyclictest && have_cyclictest() {
        let list: Vec<String> = cpus.iter().map(|c| c.to_string()).collect();
        let child = Command::new("cyclictest")
            .args(["-m", "-q", "-i", "1000", "-h", "20000"])
            .args(["-p", &priority.unwrap_or(0).to_string()])
            .args(["-t", &cpus.len().to_string(), "-a", &list.join(",")])
            .args(["-D", &format!("{}", duration_s.ceil() as u64)])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .context("starting cyclictest")?;
        return Ok(Probe::Cyclictest(child));
    }
    let stop = Arc::new(AtomicBool::new(false));
    let mut threads = Vec::new();
    for &cpu in cpus {
        let stop = stop.clone();
        let end = monotonic_ns() + (duration_s * 1e9) as u64;
        threads.push(std::thread::spawn(move || -> Result<Histogram<u64>> {
            let _ = rt::set_affinity(&[cpu]);
            if let Some(p) = priority {
                let _ = rt::set_fifo(p);
            }
            let mut h = new_histogram().map_err(|e| anyhow::anyhow!("{e}"))?;
            let period = 1_000_000;
            let t = TickTimer::new(monotonic_ns() + period, period)?;
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) && monotonic_ns() < end {
                let exp = t.wait()?;
                let now = monotonic_ns();
                k += exp;
                let _ = h.record(now.saturating_sub(t.due_ns(k - 1)).max(1));
            }
            Ok(h)
        }));
    }
    Ok(Probe::Builtin(threads, stop))
}

/// Parses `cyclictest -q -h N` output: histogram rows `us count count ...`, overflows, maxima.
pub fn parse_cyclictest(text: &str) -> Result<Histogram<u64>> {
    let mut h = new_histogram().map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut overflows = 0u64;
    let mut max_us = 0u64;
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
            overflows = rest
                .split_whitespace()
                .filter_map(|v| v.parse::<u64>().ok())
                .sum();
        } else if let Some(rest) = line.strip_prefix("# Max Latencies:") {
            max_us = rest
                .split_whitespace()
                .filter_map(|v| v.parse::<u64>().ok())
                .max()
                .unwrap_or(0);
        } else if !line.starts_with('#') {
            let mut it = line.split_whitespace();
            let Some(Ok(us)) = it.next().map(str::parse::<u64>) else {
                continue;
            };
            let n: u64 = it.filter_map(|v| v.parse::<u64>().ok()).sum();
            if n > 0 {
                h.record_n((us * 1000).max(1), n)?;
            }
        }
    }
    if overflows > 0 {
        // Beyond the histogram: known only to be above its range; the maximum bounds them.
        h.record_n((max_us * 1000).max(20_000_000), overflows)?;
    }
    Ok(h)
}

/// Waits for the probe and returns its measurements.
pub fn finish(p: Probe) -> Result<Floor> {
    match p {
        Probe::Cyclictest(child) => {
            let out = child.wait_with_output().context("waiting for cyclictest")?;
            Ok(Floor {
                source: "cyclictest",
                histogram: parse_cyclictest(&String::from_utf8_lossy(&out.stdout))?,
            })
        }
        Probe::Builtin(threads, stop) => {
            stop.store(true, Ordering::Relaxed);
            let mut all = new_histogram().map_err(|e| anyhow::anyhow!("{e}"))?;
            for t in threads {
                let h = t
                    .join()
                    .map_err(|_| anyhow::anyhow!("floor probe thread panicked"))??;
                all.add(&h)?;
            }
            Ok(Floor {
                source: "builtin",
                histogram: all,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cyclictest_histograms() {
        let text = "# /dev/cpu_dma_latency set to 0us\n000000 000000 000000\n000010 000005 000003\n000400 000001 000000\n# Total: 000000006 000000003\n# Max Latencies: 00400 03000\n# Histogram Overflows: 00000 00001\n";
        let h = parse_cyclictest(text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(h.len(), 10);
        let f = Floor {
            source: "cyclictest",
            histogram: h,
        };
        assert_eq!(f.over(1000.0), 1);
        assert_eq!(f.over(100.0), 2);
    }
}
