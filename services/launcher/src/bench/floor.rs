//! The platform floor: timer wake-up latency measured in the same window as the loop, by
//! `cyclictest` (Debian's rt-tests) when installed, else by a built-in probe that does the same
//! thing: one thread per CPU, an absolute timerfd at the loop's period, the same scheduling as
//! the loop. Besides the wake-up latencies it counts the periods the probe slept through, the
//! like-for-like figure for the loop's deadline misses (a stall of N periods is N misses of the
//! loop and one late wake-up of the probe).
//!
//! A probe runs in the windows of a [`Schedule`]: the probe-on windows of a run ([`minslip_node::windows`]) beside the loop, asleep (no process
//! at all, for cyclictest) in the windows between, so the probe-off windows see the loop alone.

use crate::output::Percentiles;
use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use minslip_node::new_histogram;
use minslip_transport::clock::monotonic_ns;
use minslip_transport::rt;
use minslip_transport::timer::TickTimer;
use serde::Serialize;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::thread::JoinHandle;

/// Where a probe runs: its windows, each its first due time (monotonic ns) and its periods.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schedule {
    /// The loop's period, ns.
    pub period_ns: u64,
    /// The windows: first due time, periods.
    pub windows: Vec<(u64, u64)>,
}

impl Schedule {
    /// One window of `duration_s` from the period after now (a standalone measurement).
    #[cfg(test)]
    fn whole(duration_s: f64, period_ns: u64) -> Self {
        let period_ns = period_ns.max(1_000);
        Self {
            period_ns,
            windows: vec![(
                monotonic_ns() + period_ns,
                (duration_s * 1e9) as u64 / period_ns,
            )],
        }
    }

    /// The probe-on windows of `w` for a loop whose tick 0 is due at `origin_ns`.
    pub fn windowed(
        w: &minslip_node::windows::ProbeWindows,
        origin_ns: u64,
        period_ns: u64,
    ) -> Self {
        let period_ns = period_ns.max(1_000);
        Self {
            period_ns,
            windows: w
                .on_windows()
                .map(|(first, n)| (origin_ns + first * period_ns, n))
                .collect(),
        }
    }

    /// The same windows, each shifted `ns` later.
    pub fn shifted(&self, ns: u64) -> Self {
        Self {
            period_ns: self.period_ns,
            windows: self.windows.iter().map(|&(t, n)| (t + ns, n)).collect(),
        }
    }

    /// Periods in all the windows.
    pub fn periods(&self) -> u64 {
        self.windows.iter().map(|w| w.1).sum()
    }
}

/// A running probe.
#[derive(Debug)]
pub struct Probe {
    kind: ProbeKind,
    threads: usize,
    period_ns: u64,
    stop: Arc<AtomicBool>,
}

#[derive(Debug)]
enum ProbeKind {
    /// One `cyclictest` process per window, run by a thread: the windows' histograms merged
    /// and the periods they slept through; the running child's pid, to end it early.
    Cyclictest(JoinHandle<Result<ThreadFloor>>, Arc<AtomicI32>),
    /// Built-in probe threads: each gives its histogram and the periods it slept through.
    Builtin(Vec<JoinHandle<Result<ThreadFloor>>>),
}

/// One built-in probe thread's wake-up latencies and the periods it slept through.
type ThreadFloor = (Histogram<u64>, u64);

/// What the probe measured.
#[derive(Debug, Clone)]
pub struct Floor {
    /// "cyclictest" or "builtin".
    pub source: &'static str,
    /// Wake-up latencies, ns (all threads).
    pub histogram: Histogram<u64>,
    /// Probe threads (one per CPU).
    pub threads: usize,
    /// The probe's period, ns.
    pub period_ns: u64,
    /// Periods without a wake-up, summed over the threads: the built-in probe counts them from
    /// its timer's expirations (exact); for cyclictest, which skips the periods it overslept,
    /// they are the periods its run should have had less the cycles it reports (to within
    /// the few periods its threads take to start).
    pub missed_periods: u64,
    /// The wake-up floor of a hop, ns (when measured).
    pub hop: Option<Histogram<u64>>,
}

impl Floor {
    /// Wake-ups later than `deadline_us`, all threads.
    pub fn over(&self, deadline_us: f64) -> u64 {
        let lim = (deadline_us * 1e3) as u64;
        self.histogram
            .iter_recorded()
            .filter(|v| v.value_iterated_to() > lim)
            .map(|v| v.count_at_value())
            .sum()
    }

    /// [`Floor::over`] per probe thread: what one periodic thread, like the loop's tick, saw.
    pub fn over_per_thread(&self, deadline_us: f64) -> f64 {
        self.over(deadline_us) as f64 / self.threads.max(1) as f64
    }

    /// [`Floor::missed_periods`] per probe thread.
    pub fn missed_periods_per_thread(&self) -> f64 {
        self.missed_periods as f64 / self.threads.max(1) as f64
    }
}

/// The floor's figures beside a loop's (JSON `floor` of a bench configuration, and of a run
/// with `--floor`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FloorReport {
    /// "cyclictest" or "builtin".
    pub source: &'static str,
    /// Wake-up latency percentiles, us.
    pub wakeup_us: Percentiles,
    /// Wake-ups later than the loop's deadline (all threads).
    pub over_deadline: u64,
    /// Probe threads (one per CPU).
    pub threads: usize,
    /// The probe's period (the loop's), us.
    pub period_us: f64,
    /// `over_deadline` per thread: one periodic thread's late wake-ups, the figure to set
    /// beside the loop's `deadline_miss_events`.
    pub over_deadline_per_thread: f64,
    /// Periods the probe's threads slept through (all threads).
    pub missed_periods: u64,
    /// `missed_periods` per thread, the figure to set beside the loop's `deadline_misses`
    /// (and its `overrun_misses`).
    pub missed_periods_per_thread: f64,
    /// One wake-up between two processes on the loop's core at the tick's scheduling (an
    /// eventfd ping-pong in the same window, `bench::wake`): the floor of a hop, us.
    pub hop_us: Option<Percentiles>,
}

impl FloorReport {
    /// The report of `f` against a loop deadline of `deadline_us`.
    pub fn of(f: &Floor, deadline_us: f64) -> Self {
        Self {
            source: f.source,
            wakeup_us: Percentiles::of(&f.histogram),
            over_deadline: f.over(deadline_us),
            threads: f.threads,
            period_us: f.period_ns as f64 / 1e3,
            over_deadline_per_thread: f.over_per_thread(deadline_us),
            missed_periods: f.missed_periods,
            missed_periods_per_thread: f.missed_periods_per_thread(),
            hop_us: f.hop.as_ref().map(Percentiles::of),
        }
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

/// Starts a probe on `cpus` in the windows of `schedule` at SCHED_FIFO `priority` (None:
/// SCHED_OTHER): asleep between them.
pub fn start(
    schedule: &Schedule,
    cpus: &[usize],
    priority: Option<i32>,
    prefer_cyclictest: bool,
) -> Result<Probe> {
    let period_ns = schedule.period_ns.max(1_000);
    let stop = Arc::new(AtomicBool::new(false));
    if prefer_cyclictest && have_cyclictest() {
        let list: Vec<String> = cpus.iter().map(|c| c.to_string()).collect();
        let base = CyclictestRun {
            period_us: period_ns / 1_000,
            priority: priority.unwrap_or(0),
            threads: cpus.len(),
            cpus: list.join(","),
        };
        let pid = Arc::new(AtomicI32::new(0));
        let (windows, s, p) = (schedule.windows.clone(), stop.clone(), pid.clone());
        let thread = std::thread::spawn(move || -> Result<ThreadFloor> {
            let mut all = new_histogram()?;
            let mut missed = 0u64;
            for (first_ns, periods) in windows {
                let now = monotonic_ns();
                if first_ns > now {
                    std::thread::sleep(std::time::Duration::from_nanos(first_ns - now));
                }
                if s.load(Ordering::Relaxed) {
                    break;
                }
                let (h, m) = base.window(periods, period_ns, &p, &s)?;
                all.add(&h)?;
                missed += m;
            }
            Ok((all, missed))
        });
        return Ok(Probe {
            kind: ProbeKind::Cyclictest(thread, pid),
            threads: cpus.len(),
            period_ns,
            stop,
        });
    }
    let mut threads = Vec::new();
    for &cpu in cpus {
        let stop = stop.clone();
        let windows = schedule.windows.clone();
        threads.push(std::thread::spawn(move || -> Result<ThreadFloor> {
            let _ = rt::set_affinity(&[cpu]);
            if let Some(p) = priority {
                let _ = rt::set_fifo(p);
            }
            let mut h = new_histogram()?;
            let mut missed = 0u64;
            for (first_ns, expected) in windows {
                // Started late (a loaded machine): the window's periods from the next one.
                let t = TickTimer::new(first_ns.max(monotonic_ns() + 1), period_ns)?;
                let mut k = 0u64;
                // As many periods as the window has, however late the thread woke.
                while !stop.load(Ordering::Relaxed) && k < expected {
                    let exp = t.wait()?;
                    let now = monotonic_ns();
                    // Periods slept through inside the window (a stall across its end counts
                    // only up to the end): wake-ups + missed periods = the window's periods.
                    missed += exp.saturating_sub(1).min(expected - k - 1);
                    k += exp;
                    let _ = h.record(now.saturating_sub(t.due_ns(k - 1)).max(1));
                }
            }
            Ok((h, missed))
        }));
    }
    Ok(Probe {
        kind: ProbeKind::Builtin(threads),
        threads: cpus.len(),
        period_ns,
        stop,
    })
}

/// What every window's `cyclictest` is asked.
#[derive(Debug, Clone)]
struct CyclictestRun {
    period_us: u64,
    priority: i32,
    threads: usize,
    cpus: String,
}

impl CyclictestRun {
    /// One window of `periods`: `-D` whole seconds when the window is (the periods it slept
    /// through are then the window's less the cycles it reports), else `-l periods` (a cut
    /// last window: its slept-through periods are not known and not counted). Its pid is in
    /// `pid` while it runs.
    fn window(
        &self,
        periods: u64,
        period_ns: u64,
        pid: &AtomicI32,
        stop: &AtomicBool,
    ) -> Result<ThreadFloor> {
        let span_ns = periods * period_ns;
        let whole = span_ns.is_multiple_of(1_000_000_000);
        let mut cmd = Command::new("cyclictest");
        // At SCHED_FIFO on the loop's CPUs: it must not outlive a killed launcher.
        crate::group::spawn::stop_with_launcher(&mut cmd);
        cmd.args(["-m", "-q", "-h", "20000"])
            .args(["-i", &self.period_us.to_string()])
            .args(["-p", &self.priority.to_string()])
            .args(["-t", &self.threads.to_string(), "-a", &self.cpus]);
        if whole {
            cmd.args(["-D", &(span_ns / 1_000_000_000).to_string()]);
        } else {
            cmd.args(["-l", &periods.to_string()]);
        }
        let child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .context("starting cyclictest")?;
        pid.store(child.id() as i32, Ordering::SeqCst);
        // An abort between the spawn and the store finds no pid: it is seen here.
        if stop.load(Ordering::SeqCst) {
            end(pid);
        }
        let out = child.wait_with_output();
        pid.store(0, Ordering::SeqCst);
        let out = out.context("waiting for cyclictest")?;
        let c = parse_cyclictest(&String::from_utf8_lossy(&out.stdout))?;
        let missed = if whole {
            c.totals.iter().map(|t| periods.saturating_sub(*t)).sum()
        } else {
            0
        };
        Ok((c.histogram, missed))
    }
}

/// Ends the cyclictest whose pid is in `pid`, if one runs.
fn end(pid: &AtomicI32) {
    let p = pid.load(Ordering::SeqCst);
    if p > 0 {
        // SAFETY: a signal to our own child, still unreaped (the waiting thread clears the pid
        // once it has reaped it).
        unsafe {
            libc::kill(p, libc::SIGKILL);
        }
    }
}

/// What `cyclictest -q -h N` printed.
#[derive(Debug)]
pub struct Cyclictest {
    /// Wake-up latencies, ns (all threads; overflows at the largest maximum).
    pub histogram: Histogram<u64>,
    /// Cycles per thread (`# Total:`).
    pub totals: Vec<u64>,
}

/// Parses `cyclictest -q -h N` output: histogram rows `us count count ...`, cycle totals,
/// overflows, maxima.
pub fn parse_cyclictest(text: &str) -> Result<Cyclictest> {
    let mut h = new_histogram()?;
    let mut overflows = 0u64;
    let mut max_us = 0u64;
    let mut totals = Vec::new();
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# Total:") {
            totals = rest
                .split_whitespace()
                .filter_map(|v| v.parse::<u64>().ok())
                .collect();
        } else if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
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
    Ok(Cyclictest {
        histogram: h,
        totals,
    })
}

impl Probe {
    /// Stops the probe early (the loop it was measuring failed).
    pub fn abort(self) {
        self.stop.store(true, Ordering::SeqCst);
        match self.kind {
            ProbeKind::Cyclictest(thread, pid) => {
                end(&pid);
                let _ = thread.join();
            }
            ProbeKind::Builtin(threads) => {
                for t in threads {
                    let _ = t.join();
                }
            }
        }
    }
}

/// Waits for the probe to finish its windows and returns its measurements.
pub fn finish(p: Probe) -> Result<Floor> {
    let (source, threads) = match p.kind {
        ProbeKind::Cyclictest(t, _) => ("cyclictest", vec![t]),
        // The threads end when their timers have counted the windows' periods.
        ProbeKind::Builtin(t) => ("builtin", t),
    };
    let mut all = new_histogram()?;
    let mut missed = 0;
    let mut res = Ok(());
    for t in threads {
        match t.join() {
            Ok(Ok((h, m))) => {
                all.add(&h)?;
                missed += m;
            }
            Ok(Err(e)) => res = Err(e),
            Err(_) => res = Err(anyhow::anyhow!("floor probe thread panicked")),
        }
    }
    res?;
    Ok(Floor {
        source,
        histogram: all,
        threads: p.threads,
        period_ns: p.period_ns,
        missed_periods: missed,
        hop: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cyclictest_histograms() {
        let text = "# /dev/cpu_dma_latency set to 0us\n000000 000000 000000\n000010 000005 000003\n000400 000001 000000\n# Total: 000000006 000000003\n# Max Latencies: 00400 03000\n# Histogram Overflows: 00000 00001\n";
        let c = parse_cyclictest(text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.histogram.len(), 10);
        assert_eq!(c.totals, vec![6, 3]);
        let f = Floor {
            source: "cyclictest",
            histogram: c.histogram,
            threads: 2,
            period_ns: 1_000_000,
            missed_periods: 3,
            hop: None,
        };
        assert_eq!(f.over(1000.0), 1);
        assert_eq!(f.over(100.0), 2);
        assert_eq!(f.over_per_thread(100.0), 1.0);
        assert_eq!(f.missed_periods_per_thread(), 1.5);
    }

    #[test]
    fn a_windowed_schedule_is_the_probe_on_windows_in_time() {
        // 3.5 s at 1 kHz from tick 0 at 10 s: on in seconds 1-2 and 3-3.5.
        let w = minslip_node::windows::ProbeWindows::for_run(1_000_000, 3.5);
        let s = Schedule::windowed(&w, 10_000_000_000, 1_000_000);
        // A run under 5 s: 0.7 s windows, on in the first and third after the warm-up.
        assert_eq!(w.window_ticks, 700);
        assert_eq!(
            s.windows,
            vec![(10_700_000_000, 700), (12_100_000_000, 700)]
        );
        assert_eq!(s.periods(), 1400);
        let late = s.shifted(500_000);
        assert_eq!(late.windows[1], (12_100_500_000, 700));
        let w = minslip_node::windows::ProbeWindows::for_run(1_000_000, 6.5);
        let s = Schedule::windowed(&w, 0, 1_000_000);
        assert_eq!(
            s.windows,
            vec![
                (1_000_000_000, 1000),
                (3_000_000_000, 1000),
                (5_000_000_000, 1000)
            ]
        );
    }

    #[test]
    fn the_builtin_probe_counts_the_periods_it_sleeps_through() {
        // One thread, 300 periods of 1 ms: it runs until its timer has counted them all, and
        // every period is either a wake-up (in the histogram) or one it slept through.
        let s = Schedule::whole(0.3, 1_000_000);
        let p = start(&s, &[0], None, false).unwrap_or_else(|e| panic!("{e}"));
        let f = finish(p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            (f.source, f.threads, f.period_ns),
            ("builtin", 1, 1_000_000)
        );
        assert!(!f.histogram.is_empty());
        let periods = f.histogram.len() + f.missed_periods;
        assert_eq!(periods, 300, "periods accounted of 300");
    }
}
