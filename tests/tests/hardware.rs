//! The loop closed through the hardware bridge and `minslip emulate-hardware` over UDP on
//! loopback and across a veth link between two network namespaces: the same
//! leveling result as the emulator run, the UDP hop in the latency report, and the safe-hold
//! rules when the bridge dies.

use anyhow::{Context, Result, ensure};
use minslip_tests::{json, level_scenario, minslip, num, run_report, scratch, spawn_group};
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// The least share of the ticks on time whose answer the controllers echo back (see
/// `the_loop_closes_through_the_hardware_bridge_over_udp`): well below one on a noisy host.
const ECHOED: f64 = 0.5;

const DANTE: &str = include_str!("../../rigs/dante.toml");

/// The emulated controllers, listening on a free loopback port.
struct Controllers {
    child: Child,
    addr: String,
}

/// `minslip` itself, or run inside network namespace `ns` (`ip netns exec NS minslip`).
fn minslip_in(ns: Option<&str>) -> Result<Command> {
    Ok(match ns {
        None => Command::new(minslip()?),
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(minslip()?);
            c
        }
    })
}

impl Controllers {
    fn start(dir: &Path) -> Result<Self> {
        Self::start_in(dir, None, "127.0.0.1:0")
    }

    /// The controllers in network namespace `ns`, listening on `listen`.
    fn start_in(dir: &Path, ns: Option<&str>, listen: &str) -> Result<Self> {
        Self::start_rig(dir, ns, listen, "dante")
    }

    /// Controllers of walker `rig` (it may not be the rig the bridge expects).
    fn start_rig(dir: &Path, ns: Option<&str>, listen: &str, rig: &str) -> Result<Self> {
        let mut child = spawn_group(
            minslip_in(ns)?
                .args(["emulate-hardware", "--rig", rig, "--listen", listen])
                .arg("--report")
                .arg(dir.join("controllers.json")),
            Stdio::piped(),
        )?;
        let mut line = String::new();
        BufReader::new(child.stderr.take().context("stderr")?).read_line(&mut line)?;
        let addr = line
            .trim()
            .strip_prefix("minslip emulate-hardware: listening on ")
            .with_context(|| format!("emulate-hardware said {line:?}"))?
            .to_string();
        Ok(Self { child, addr })
    }

    /// SIGTERM, then its report.
    fn stop(mut self, dir: &Path) -> Result<Value> {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let st = self.child.wait()?;
        ensure!(st.success(), "emulate-hardware exited with {st}");
        json(&dir.join("controllers.json"))
    }
}

impl Drop for Controllers {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn scenario(dir: &Path, extra: &str) -> Result<std::path::PathBuf> {
    let rest = format!("[[commands]]\nat_s = 3.0\npitch_deg = 2.0\nroll_deg = -1.0\n{extra}");
    level_scenario(dir, "hw", &rest)
}

fn run(dir: &Path, rig: &str, scn: &Path, secs: f64, name: &str) -> Result<Value> {
    run_in(dir, None, rig, scn, secs, name)
}

/// [`run`] inside network namespace `ns`.
fn run_in(
    dir: &Path,
    ns: Option<&str>,
    rig: &str,
    scn: &Path,
    secs: f64,
    name: &str,
) -> Result<Value> {
    run_report(
        minslip_in(ns)?
            .args(["run", "--rig", rig, "--duration-s", &secs.to_string()])
            .arg("--scenario")
            .arg(scn)
            .arg("--report-dir")
            .arg(dir.join(name)),
        &dir.join(name),
    )
    .with_context(|| name.to_string())
}

fn hardware_rig(dir: &Path, controller: &str) -> Result<String> {
    let p = dir.join("hw.toml");
    std::fs::write(
        &p,
        format!("{DANTE}\n[hardware]\nbackend = \"hardware\"\ncontroller = \"{controller}\"\n"),
    )?;
    Ok(p.display().to_string())
}

#[test]
fn the_loop_closes_through_the_hardware_bridge_over_udp() -> Result<()> {
    let dir = scratch("hw-loop")?;
    let scn = scenario(&dir, "")?;
    let ctl = Controllers::start(&dir)?;
    let rig = hardware_rig(&dir, &ctl.addr)?;
    let hw = run(&dir, &rig, &scn, 6.0, "hw")?;
    let c = ctl.stop(&dir)?;
    let emu = run(&dir, "dante", &scn, 6.0, "emu")?;

    // The same leveling result: the walker behind UDP ends where the emulator run ends.
    let (p, r) = (num(&c, "/final_pitch_deg")?, num(&c, "/final_roll_deg")?);
    let (pe, re) = (
        num(&emu, "/final_pitch_deg")?,
        num(&emu, "/final_roll_deg")?,
    );
    ensure!(
        (p - 2.0).hypot(r + 1.0) < 0.25,
        "hardware run ended at pitch {p}, roll {r}"
    );
    ensure!(
        (p - pe).abs() < 0.05 && (r - re).abs() < 0.05,
        "hardware ({p}, {r}) vs emulator ({pe}, {re})"
    );
    // The bridge's IMU reading of the end agrees with the controllers' own state.
    let (pb, rb) = (num(&hw, "/final_pitch_deg")?, num(&hw, "/final_roll_deg")?);
    ensure!(
        (pb - p).abs() < 0.05 && (rb - r).abs() < 0.05,
        "bridge read ({pb}, {rb})"
    );
    for i in 0..8 {
        let l = num(&c, &format!("/feet/{i}/length_m"))?;
        ensure!((0.3..2.0).contains(&l), "leg {i} ended at {l} m");
    }
    // The UDP hop is in the report, beside the five iceoryx2 hops and the controllers' e2e.
    let udp = num(&hw, "/hops/udp/count")?;
    let e2e = num(&hw, "/e2e_us/count")?;
    let ticks = num(&hw, "/ticks")?;
    ensure!(ticks > 3000.0, "{ticks} frames");
    // Every echo gives its wire time; not every tick gets an echo: a sensor frame carries only
    // the last tick answered, so two ticks answered between two frames (setpoints sent late
    // and in a burst, which this host's scheduling noise makes common) echo once.
    let on_time = num(&hw, "/on_time")?;
    ensure!(
        udp > 0.9 * e2e && e2e > ECHOED * on_time,
        "udp {udp}, e2e {e2e}, on time {on_time}"
    );
    ensure!(num(&hw, "/on_time")? + num(&hw, "/deadline_misses")? == ticks);
    ensure!(num(&hw, "/counters/hardware-bridge/refused")? == 0.0);
    ensure!(num(&hw, "/counters/hardware-bridge/lost_samples")? == 0.0);
    // The controllers kept the emulator's rules: every tick accounted, no motion on stale data.
    ensure!(
        num(&c, "/counters/on_time")? + num(&c, "/counters/deadline_misses")?
            == num(&c, "/counters/ticks")?
    );
    ensure!(num(&c, "/counters/moved_on_stale")? == 0.0);
    ensure!(num(&c, "/counters/refused_bad_checksum")? == 0.0);
    Ok(())
}

#[test]
fn when_the_bridge_dies_the_controllers_hold_and_the_loop_resumes() -> Result<()> {
    let dir = scratch("hw-kill")?;
    let scn = scenario(
        &dir,
        "[[faults]]\nat_s = 3.5\nkind = \"kill\"\nservice = \"hardware-bridge\"\n",
    )?;
    let ctl = Controllers::start(&dir)?;
    let rig = hardware_rig(&dir, &ctl.addr)?;
    let hw = run(&dir, &rig, &scn, 7.0, "hw")?;
    let c = ctl.stop(&dir)?;
    let events = hw["supervision"]["events"].as_array().context("events")?;
    let restarted = events
        .iter()
        .filter(|e| e["service"] == "hardware-bridge" && e["event"] == "restarted")
        .count();
    ensure!(restarted == 1, "{}", hw["supervision"]);
    // With the bridge gone mid-maneuver the controllers held: safe hold, and no leg moved on
    // stale data.
    ensure!(num(&c, "/counters/safe_hold_ticks")? > 0.0, "{c}");
    ensure!(num(&c, "/counters/moved_on_stale")? == 0.0);
    // The restarted bridge said hello again and the maneuver finished.
    ensure!(num(&c, "/counters/hellos")? >= 2.0);
    let (p, r) = (num(&c, "/final_pitch_deg")?, num(&c, "/final_roll_deg")?);
    ensure!(
        (p - 2.0).hypot(r + 1.0) < 0.25,
        "ended at pitch {p}, roll {r}"
    );
    Ok(())
}

/// A 1.5 s run on the hardware rig `rig` whose link never comes up: it exits 5 and its
/// report's goal says `no-link`.
fn run_without_link(dir: &Path, rig: &str) -> Result<Value> {
    let scn = scenario(dir, "")?;
    let hw = minslip_tests::run_report_exit(
        minslip_in(None)?
            .args(["run", "--rig", rig, "--duration-s", "1.5", "--scenario"])
            .arg(&scn)
            .arg("--report-dir")
            .arg(dir.join("hw")),
        &dir.join("hw"),
        5,
    )?;
    ensure!(hw["goal"]["status"] == "no-link", "{}", hw["goal"]);
    Ok(hw)
}

#[test]
fn with_no_controllers_the_bridge_keeps_saying_hello() -> Result<()> {
    let dir = scratch("hw-silent")?;
    // A port nobody listens on.
    let free = std::net::UdpSocket::bind("127.0.0.1:0")?.local_addr()?;
    let rig = hardware_rig(&dir, &free.to_string())?;
    // It never hears the walker: the job was not done, and the exit code says so (5).
    let hw = run_without_link(&dir, &rig)?;
    ensure!(num(&hw, "/ticks")? == 0.0);
    ensure!(num(&hw, "/counters/hardware-bridge/frames")? == 0.0);
    // One hello per 100 ms while the link is down.
    let hellos = num(&hw, "/counters/hardware-bridge/hellos")?;
    ensure!(hellos >= 10.0, "{hellos} hellos");
    ensure!(num(&hw, "/counters/hardware-bridge/setpoint_frames")? == 0.0);
    Ok(())
}

/// Controllers of another walker (2 legs, the rig has 8): every frame is refused by reason,
/// the loop never runs, and the run says the link never came up (exit 5).
#[test]
fn controllers_of_another_walker_are_refused_and_the_run_fails() -> Result<()> {
    let dir = scratch("hw-wrong-legs")?;
    let c = Controllers::start_rig(&dir, None, "127.0.0.1:0", "planar2")?;
    let rig = hardware_rig(&dir, &c.addr)?;
    let hw = run_without_link(&dir, &rig)?;
    ensure!(num(&hw, "/ticks")? == 0.0, "ticks {}", hw["ticks"]);
    let counters = &hw["counters"]["hardware-bridge"];
    let wrong = num(&hw, "/counters/hardware-bridge/wrong_legs")?;
    ensure!(
        wrong > 100.0 && num(&hw, "/counters/hardware-bridge/unexpected")? == wrong,
        "{counters}"
    );
    // Nothing ran after start-up, so no allocations per tick can be told.
    ensure!(
        hw["allocs_per_tick"]["hardware-bridge"].is_null(),
        "{}",
        hw["allocs_per_tick"]
    );
    drop(c);
    Ok(())
}

/// Two network namespaces joined by a veth pair: the walker's controllers in one, the onboard
/// computer in the other, as on a real walker's Ethernet. Removed on drop.
struct NetnsPair {
    walker: String,
    onboard: String,
    walker_ip: String,
}

fn ip(args: &[&str]) -> Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .with_context(|| format!("ip {}", args.join(" ")))?;
    ensure!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(())
}

impl NetnsPair {
    fn new() -> Result<Self> {
        let id = std::process::id();
        let (walker, onboard) = (format!("mswalk{id}"), format!("msboard{id}"));
        let net = format!("10.201.{}", id % 250);
        let pair = Self {
            walker: walker.clone(),
            onboard: onboard.clone(),
            walker_ip: format!("{net}.1"),
        };
        let (vw, vb) = (
            format!("msw{}", id % 100_000),
            format!("msb{}", id % 100_000),
        );
        ip(&["netns", "add", &walker])?;
        ip(&["netns", "add", &onboard])?;
        ip(&["link", "add", &vw, "type", "veth", "peer", "name", &vb])?;
        ip(&["link", "set", &vw, "netns", &walker])?;
        ip(&["link", "set", &vb, "netns", &onboard])?;
        for (ns, dev, addr) in [(&walker, &vw, 1), (&onboard, &vb, 2)] {
            ip(&[
                "-n",
                ns,
                "addr",
                "add",
                &format!("{net}.{addr}/24"),
                "dev",
                dev,
            ])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(pair)
    }
}

impl Drop for NetnsPair {
    fn drop(&mut self) {
        // Deleting a namespace removes its end of the veth pair, and with it the other end.
        let _ = ip(&["netns", "del", &self.walker]);
        let _ = ip(&["netns", "del", &self.onboard]);
    }
}

/// The controllers and the onboard group on two hosts of a network (network namespaces and a
/// veth link, as the walker's Ethernet): the bridge reaches the controllers by their address,
/// nothing is lost or refused on the wire, the UDP hop is measured, the maneuver completes.
#[test]
fn the_loop_closes_across_a_network_between_two_hosts() -> Result<()> {
    let dir = scratch("hw-netns")?;
    let net = NetnsPair::new()?;
    let ctl = Controllers::start_in(&dir, Some(&net.walker), &format!("{}:0", net.walker_ip))?;
    ensure!(ctl.addr.starts_with(&net.walker_ip), "{}", ctl.addr);
    let rig = hardware_rig(&dir, &ctl.addr)?;
    let scn = scenario(&dir, "")?;
    let hw = run_in(&dir, Some(&net.onboard), &rig, &scn, 5.0, "hw")?;
    let c = ctl.stop(&dir)?;
    let ticks = num(&hw, "/ticks")?;
    ensure!(ticks > 2500.0, "{ticks} frames crossed the link");
    ensure!(num(&hw, "/on_time")? + num(&hw, "/deadline_misses")? == ticks);
    let (udp, on_time) = (num(&hw, "/hops/udp/count")?, num(&hw, "/on_time")?);
    ensure!(udp > ECHOED * on_time, "udp {udp}, on time {on_time}");
    ensure!(num(&hw, "/counters/hardware-bridge/refused")? == 0.0);
    ensure!(num(&hw, "/counters/hardware-bridge/lost_samples")? == 0.0);
    ensure!(num(&c, "/counters/moved_on_stale")? == 0.0);
    let (p, r) = (num(&c, "/final_pitch_deg")?, num(&c, "/final_roll_deg")?);
    ensure!(
        (p - 2.0).hypot(r + 1.0) < 0.25,
        "ended at pitch {p}, roll {r}"
    );
    Ok(())
}

/// A frame walker walks through the bridge: the drive's setpoints go out in version-2
/// setpoint frames and its encoder comes back in the sensor frames, so the odometry, fed
/// from the wire, puts the body where the in-process walk does.
#[test]
fn a_frame_walker_walks_through_the_hardware_bridge() -> Result<()> {
    let dir = scratch("hw-walk")?;
    let ctl = Controllers::start_rig(&dir, None, "127.0.0.1:0", "dante-walk")?;
    let rig = dir.join("hw-walk.toml");
    std::fs::write(
        &rig,
        format!(
            "{}\n[hardware]\nbackend = \"hardware\"\ncontroller = \"{}\"\n",
            include_str!("../../rigs/dante-walk.toml"),
            ctl.addr
        ),
    )?;
    let scn = dir.join("walk2.scenario.toml");
    std::fs::write(
        &scn,
        "name = \"walk2\"\n[[commands]]\nat_s = 0.5\npitch_deg = 0.0\nroll_deg = 0.0\nsteps = 2\n",
    )?;
    let r = run(&dir, &rig.display().to_string(), &scn, 11.0, "run")?;
    let w = &r["walk"];
    ensure!(
        num(w, "/steps_done")? == 2.0 && w["stopped"].is_null(),
        "{w}"
    );
    // The second step (the outer frame's full stride) moves the body half a metre.
    ensure!((num(w, "/distance_m")? - 0.5).abs() < 5e-3, "{w}");
    // No truth from hardware: the emulator behind the wire is the walker, not the report's.
    ensure!(
        w["true_distance_m"].is_null() && w["slip_total_m"].is_null(),
        "{w}"
    );
    for s in w["steps"].as_array().context("steps")? {
        ensure!(
            s["within_goal"] == true && s["slip_m"] == serde_json::json!([]),
            "{s}"
        );
    }
    ctl.stop(&dir)?;
    Ok(())
}
