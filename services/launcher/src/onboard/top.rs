//! `minslip top`: a live terminal view of a running group, read from the status topics
//! (heartbeats and the actuator side's loop status) through side subscribers that never wake
//! on, or wait for, the loop: services alive and their rates, per-hop and end-to-end latency
//! percentiles over the last window, deadline misses, attitude and leg lengths.

use crate::cli::TopArgs;
use crate::on_transport;
use anyhow::{Context, Result, bail};
use minslip_messages::Hop;
use minslip_messages::loop_status::{LoopStatus, Quantiles};
use minslip_messages::status::{Status, state};
use minslip_transport::clock::monotonic_ns;
use minslip_transport::{Connect, Subscribe, cleanup};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::time::Duration;

/// Latency percentiles over the window, us.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct WindowUs {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 99th.
    pub p99: f64,
    /// 99.9th.
    pub p999: f64,
    /// Largest.
    pub max: f64,
}

impl From<Quantiles> for WindowUs {
    fn from(q: Quantiles) -> Self {
        let us = |ns: u64| ns as f64 / 1e3;
        Self {
            count: q.count,
            p50: us(q.p50_ns),
            p99: us(q.p99_ns),
            p999: us(q.p999_ns),
            max: us(q.max_ns),
        }
    }
}

/// One service as `top` sees it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ServiceView {
    /// The service's code on the wire.
    pub index: u32,
    /// Name.
    pub name: String,
    /// "ready", "running", "stopped", "failed", or "silent" (no heartbeat for 100 ms).
    pub state: String,
    /// Process id.
    pub pid: u32,
    /// Samples processed per second over the last interval.
    pub rate_hz: f64,
    /// Age of its last heartbeat, ms.
    pub heartbeat_age_ms: f64,
    /// The share of one core its process used since the previous view (user and system,
    /// every thread, from `/proc/<pid>/stat`); `null` until there are two readings, or when
    /// the process is not visible from here.
    pub cpu_share: Option<f64>,
}

/// The loop as `top` sees it.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct LoopView {
    /// Ticks so far.
    pub ticks: u64,
    /// On time so far.
    pub on_time: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Held ticks so far.
    pub held_ticks: u64,
    /// Lost samples so far.
    pub lost_samples: u64,
    /// The window the percentiles cover, s.
    pub window_s: f64,
    /// End to end over the window.
    pub e2e_us: WindowUs,
    /// Per hop over the window.
    pub hops: BTreeMap<String, WindowUs>,
    /// Body pitch, deg.
    pub pitch_deg: f64,
    /// Body roll, deg.
    pub roll_deg: f64,
    /// Leg lengths, m.
    pub length_m: Vec<f64>,
    /// The frame drive's position, m (null: no drive).
    pub drive_m: Option<f64>,
    /// The walk's phase (`none` standing, `lift`, `slide`, `lower`, `altitude`, `level`,
    /// `done`, `stopped`).
    pub walk: String,
    /// The step it is in (the steps done once over).
    pub step: u32,
}

/// A snapshot (`minslip top --once --json`; keys documented in README.md).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Snapshot {
    /// The group's iceoryx2 prefix.
    pub group: String,
    /// Services seen.
    pub services: Vec<ServiceView>,
    /// The loop (absent until the actuator side published its first status).
    pub loop_status: Option<LoopView>,
}

/// The group `--group` names (its iceoryx2 prefix or launcher pid), or the only one running;
/// an error when it cannot be found.
pub fn resolve_group(group: Option<&str>) -> Result<String> {
    find_group(group)?.with_context(|| match group {
        Some(g) if g.chars().all(|c| c.is_ascii_digit()) => {
            format!("--group {g}: no running minslip group of launcher pid {g}")
        }
        Some(g) => format!("--group {g}: no minslip group of that prefix is running"),
        None => {
            "no minslip group is running (start one with `minslip run`, or name it with --group)"
                .to_string()
        }
    })
}

/// Like [`resolve_group`], but `None` while the group is not (yet) there: a pid that is
/// running but has no group yet, or no group at all. Errors are what waiting cannot mend: a
/// pid that is not a running process, several groups and no `--group`.
pub fn find_group(group: Option<&str>) -> Result<Option<String>> {
    let live = cleanup::live_runs(crate::run::PREFIX_TAG);
    match group {
        Some(g) if g.chars().all(|c| c.is_ascii_digit()) => {
            let pid: i32 = g
                .parse()
                .with_context(|| format!("--group {g}: not a process id"))?;
            // SAFETY: signal 0 only checks that the process exists.
            let alive = unsafe { libc::kill(pid, 0) } == 0
                || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
            if !alive {
                bail!("--group {g}: no process {g} is running");
            }
            let tag = format!("{}_{g}_", crate::run::PREFIX_TAG);
            Ok(live.into_iter().find(|p| p.starts_with(&tag)))
        }
        // A prefix is a group only when its files are there: attaching to a name would make
        // an empty group of that name (and leave its files behind).
        Some(g) => Ok(cleanup::group_exists(g).then(|| g.to_string())),
        None => match live.as_slice() {
            [one] => Ok(Some(one.clone())),
            [] => Ok(None),
            many => bail!(
                "{} minslip groups are running ({}): choose one with --group",
                many.len(),
                many.join(", ")
            ),
        },
    }
}

/// What `top` keeps between refreshes.
#[derive(Debug, Default)]
pub struct Monitor {
    latest: BTreeMap<u32, Status>,
    before: BTreeMap<u32, Status>,
    loop_status: Option<LoopStatus>,
    /// Per process id, its CPU time (clock ticks) and when it was read (monotonic ns).
    cpu: BTreeMap<u32, (u64, u64)>,
}

/// The CPU time process `pid` used so far, user and system, in clock ticks (`/proc/<pid>/stat`
/// fields 14 and 15); `None` when it cannot be read.
fn cpu_ticks(pid: u32) -> Option<u64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) may hold spaces and parentheses: count from its end.
    let rest = &text[text.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace().skip(11);
    let utime: u64 = fields.next()?.parse().ok()?;
    let stime: u64 = fields.next()?.parse().ok()?;
    Some(utime + stime)
}

/// Clock ticks per second (`sysconf(_SC_CLK_TCK)`).
fn clock_ticks_per_s() -> f64 {
    // SAFETY: plain sysconf query.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 { t as f64 } else { 100.0 }
}

impl Monitor {
    /// Takes in a heartbeat.
    pub fn on_status(&mut self, s: Status) {
        if let std::collections::btree_map::Entry::Vacant(e) = self.cpu.entry(s.pid)
            && let Some(t) = cpu_ticks(s.pid)
        {
            e.insert((t, monotonic_ns()));
        }
        self.before.entry(s.service.0).or_insert(s);
        self.latest.insert(s.service.0, s);
    }

    /// Takes in a loop status.
    pub fn on_loop_status(&mut self, s: LoopStatus) {
        self.loop_status = Some(s);
    }

    /// Whether the actuator side has published.
    pub fn has_loop(&self) -> bool {
        self.loop_status.is_some()
    }

    /// The view at `now_ns`; starts the next rate interval.
    pub fn snapshot(&mut self, group: &str, now_ns: u64) -> Snapshot {
        let per_s = clock_ticks_per_s();
        let cpu = &mut self.cpu;
        let services = self
            .latest
            .values()
            .map(|s| {
                let cpu_share = cpu_ticks(s.pid).and_then(|t| {
                    let at = monotonic_ns();
                    let (t0, at0) = cpu.insert(s.pid, (t, at))?;
                    let dt = at.saturating_sub(at0) as f64 / 1e9;
                    (dt > 0.0).then(|| t.saturating_sub(t0) as f64 / per_s / dt)
                });
                let b = self.before.get(&s.service.0).copied().unwrap_or(*s);
                let dt = s.now_ns.saturating_sub(b.now_ns) as f64 / 1e9;
                let age_ms = now_ns.saturating_sub(s.now_ns) as f64 / 1e6;
                let name = s.service.id().map_or("unknown", |id| id.name());
                ServiceView {
                    index: s.service.0,
                    name: name.to_string(),
                    state: if age_ms > 100.0 {
                        "silent".into()
                    } else {
                        state::name(s.state).into()
                    },
                    pid: s.pid,
                    rate_hz: if dt > 0.0 {
                        s.processed.saturating_sub(b.processed) as f64 / dt
                    } else {
                        0.0
                    },
                    heartbeat_age_ms: age_ms,
                    cpu_share,
                }
            })
            .collect();
        self.before = self.latest.clone();
        let loop_status = self.loop_status.map(|l| {
            let n = (l.n_legs as usize).min(l.length_m.len());
            LoopView {
                ticks: l.ticks,
                on_time: l.on_time,
                deadline_misses: l.deadline_misses,
                held_ticks: l.held_ticks,
                lost_samples: l.lost_samples,
                window_s: l.window_ns as f64 / 1e9,
                e2e_us: l.e2e_ns.into(),
                hops: Hop::ALL
                    .iter()
                    .zip(l.hop_ns)
                    .filter(|(_, q)| q.count > 0)
                    .map(|(h, q)| (h.name().to_string(), q.into()))
                    .collect(),
                pitch_deg: l.pitch_rad.to_degrees(),
                roll_deg: l.roll_rad.to_degrees(),
                length_m: l.length_m[..n].to_vec(),
                drive_m: (l.has_drive != 0).then_some(l.drive_m),
                walk: minslip_messages::codes::walk::name(l.walk).to_string(),
                step: l.step,
            }
        });
        Snapshot {
            group: group.to_string(),
            services,
            loop_status,
        }
    }
}

/// Writes the human view of `s`.
pub fn render(w: &mut impl Write, s: &Snapshot) -> std::io::Result<()> {
    writeln!(w, "minslip top: group {}", s.group)?;
    writeln!(
        w,
        "  service            state         pid     rate/s   beat age    cpu"
    )?;
    for v in &s.services {
        writeln!(
            w,
            "  {:<18} {:<8} {:>8} {:>10.1} {:>7.0} ms {:>6}",
            v.name,
            v.state,
            v.pid,
            v.rate_hz,
            v.heartbeat_age_ms,
            v.cpu_share
                .map_or_else(|| "-".to_string(), |c| format!("{:.1}%", 100.0 * c))
        )?;
    }
    let Some(l) = &s.loop_status else {
        return writeln!(w, "  (no loop status yet)");
    };
    writeln!(
        w,
        "loop: ticks {}, on time {}, deadline misses {}, held {}, lost {}",
        l.ticks, l.on_time, l.deadline_misses, l.held_ticks, l.lost_samples
    )?;
    writeln!(
        w,
        "latency over the last {:.1} s (us)  {:>8} {:>9} {:>9} {:>9} {:>9}",
        l.window_s, "count", "p50", "p99", "p99.9", "max"
    )?;
    let row = |w: &mut dyn Write, name: &str, q: &WindowUs| {
        writeln!(
            w,
            "  {name:<30} {:>8} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            q.count, q.p50, q.p99, q.p999, q.max
        )
    };
    row(w, "end-to-end", &l.e2e_us)?;
    for h in Hop::ALL {
        if let Some(q) = l.hops.get(h.name()) {
            row(w, h.name(), q)?;
        }
    }
    writeln!(
        w,
        "attitude: pitch {:.3} deg, roll {:.3} deg",
        l.pitch_deg, l.roll_deg
    )?;
    let legs: Vec<String> = l.length_m.iter().map(|x| format!("{x:.4}")).collect();
    writeln!(w, "legs (m): {}", legs.join(" "))?;
    if let Some(d) = l.drive_m {
        writeln!(w, "walk: {} (step {}), drive {d:.4} m", l.walk, l.step)?;
    }
    Ok(())
}

/// `minslip top`.
pub fn main(a: &TopArgs) -> Result<u8> {
    if !(a.interval_ms.is_finite() && a.interval_ms >= 50.0) {
        bail!("--interval-ms {}: must be at least 50", a.interval_ms);
    }
    let group = resolve_group(a.target.group.as_deref())?;
    let kind = a.target.transport();
    on_transport!(kind, watch(a, &group))
}

fn watch<T: Connect>(a: &TopArgs, group: &str) -> Result<u8> {
    let t =
        &T::connect("minslip-top", group).with_context(|| format!("attaching to group {group}"))?;
    let mut status = t.side_subscriber::<Status>()?;
    let mut loops = t.side_subscriber::<LoopStatus>()?;
    let stop = minslip_node::stop_flag();
    let mut m = Monitor::default();
    let tty = !a.once && {
        // SAFETY: isatty on our own stdout.
        unsafe { libc::isatty(1) == 1 }
    };
    let t0 = monotonic_ns();
    let interval = Duration::from_secs_f64(a.interval_ms / 1e3);
    let mut rounds = 0u32;
    let mut out = std::io::stdout().lock();
    loop {
        std::thread::sleep(interval);
        while let Some(s) = status.try_recv()? {
            m.on_status(s);
        }
        while let Some(l) = loops.try_recv()? {
            m.on_loop_status(l);
        }
        rounds += 1;
        let now = monotonic_ns();
        let elapsed = now.saturating_sub(t0) as f64 / 1e9;
        let over = a.duration_s.is_some_and(|d| elapsed >= d);
        if a.once {
            // Two intervals for the rates, and the loop's first status.
            if (rounds >= 2 && m.has_loop()) || over || elapsed > 10.0 {
                let s = m.snapshot(group, now);
                if !m.has_loop() {
                    bail!(
                        "group {group}: no loop status within {elapsed:.1} s (is the loop running?)"
                    );
                }
                if a.json {
                    crate::output::write_json(&mut out, &s)?;
                } else {
                    render(&mut out, &s)?;
                }
                return Ok(0);
            }
            continue;
        }
        let s = m.snapshot(group, now);
        if tty {
            write!(out, "\x1b[H\x1b[2J")?;
        }
        if a.json {
            serde_json::to_writer(&mut out, &s)?;
            writeln!(out)?;
        } else {
            render(&mut out, &s)?;
            writeln!(out)?;
        }
        out.flush()?;
        if over || stop.load(std::sync::atomic::Ordering::SeqCst) {
            return Ok(0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_names_and_windows() {
        let mut m = Monitor::default();
        let beat = |svc: minslip_messages::ServiceId, processed, now_ns| Status {
            service: svc.code(),
            state: state::RUNNING,
            pid: 10 + svc as u32,
            processed,
            now_ns,
            ..Status::default()
        };
        use minslip_messages::ServiceId::{HardwareBridge, MszaSolver};
        m.on_status(beat(HardwareBridge, 0, 1_000_000_000));
        m.on_status(beat(MszaSolver, 0, 1_000_000_000));
        m.on_status(beat(HardwareBridge, 500, 1_500_000_000));
        m.on_status(beat(MszaSolver, 250, 1_500_000_000));
        let mut l = LoopStatus {
            n_legs: 2,
            service: HardwareBridge.code(),
            ticks: 500,
            window_ns: 500_000_000,
            pitch_rad: 0.01,
            ..LoopStatus::default()
        };
        l.e2e_ns = Quantiles {
            count: 500,
            p50_ns: 80_000,
            p99_ns: 150_000,
            p999_ns: 400_000,
            max_ns: 900_000,
        };
        l.hop_ns[Hop::Udp.index()].count = 3;
        l.length_m[1] = 0.75;
        m.on_loop_status(l);
        let s = m.snapshot("g", 1_520_000_000);
        let names: Vec<&str> = s.services.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["hardware-bridge", "msza-solver"]);
        assert_eq!(
            (s.services[0].rate_hz, s.services[1].rate_hz),
            (1000.0, 500.0)
        );
        assert_eq!(s.services[0].heartbeat_age_ms, 20.0);
        assert_eq!(s.services[0].state, "running");
        let lv = s.loop_status.unwrap_or_default();
        assert_eq!((lv.e2e_us.p50, lv.e2e_us.max), (80.0, 900.0));
        assert_eq!(lv.hops.keys().collect::<Vec<_>>(), ["udp"]);
        assert_eq!(lv.length_m, [0.0, 0.75]);
        // 200 ms later without beats: silent.
        let s = m.snapshot("g", 1_700_000_000);
        assert_eq!(s.services[1].state, "silent");
    }

    #[test]
    fn a_visible_process_has_its_cpu_share_and_a_gone_one_none() {
        let mut m = Monitor::default();
        let beat = |svc: minslip_messages::ServiceId, pid| Status {
            service: svc.code(),
            state: state::RUNNING,
            pid,
            now_ns: 1,
            ..Status::default()
        };
        use minslip_messages::ServiceId::{MszaSolver, Trajectory};
        m.on_status(beat(MszaSolver, std::process::id()));
        m.on_status(beat(Trajectory, u32::MAX));
        // Some CPU for this process to have used between the two readings.
        let mut x = 0u64;
        for i in 0..100_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        let s = m.snapshot("g", 2);
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
        let share = s.services[0].cpu_share;
        assert!(
            share.is_some_and(|c| (0.0..=cpus).contains(&c)),
            "{share:?}"
        );
        assert_eq!(s.services[1].cpu_share, None);
    }
}
