//! `minslip zenoh-bridge` (onboard: the group's topics to zenoh, attitude commands back) and
//! `minslip ground` (a ground-station peer: finds the walker by its liveliness token, queries
//! its state, watches it and commands it, reading the reply to every command). The bridge
//! attaches to a running group as `minslip top` does; the loop itself stays on iceoryx2.

use crate::cli::{GroundArgs, ZenohArgs, ZenohBridgeArgs};
use crate::on_transport;
use anyhow::{Context, Result, anyhow, bail};
use minslip_node::stop_flag;
use minslip_transport::{Connect, Monotonic};
use minslip_zenoh_bridge::{self as zb, CommandMsg, CommandReply, LoopMsg, ZenohConfig};
use serde::Serialize;
use std::io::Write;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;

pub(crate) fn stop_after(d: Option<f64>) -> Result<Arc<AtomicBool>> {
    let stop = stop_flag();
    if let Some(d) = d {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration-s {d}: must be a positive number of seconds");
        }
        let s = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(d));
            s.store(true, Ordering::SeqCst);
        });
    }
    Ok(stop)
}

pub(crate) fn say(what: &str, line: std::fmt::Arguments) {
    let _ = writeln!(std::io::stderr(), "minslip {what}: {line}");
}

pub(crate) fn cpu_list(flag: &str) -> Result<Vec<usize>> {
    flag.split(',')
        .filter(|c| !c.trim().is_empty())
        .map(|c| c.trim().parse::<usize>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| anyhow!("--cpus '{flag}': expected CPU numbers like 0 or 0,2"))
}

/// Waits for the group until it is there; fails when `stop` (Ctrl-C, SIGTERM,
/// `--duration-s`) comes first, naming the group and how long it waited. Says once that it is
/// waiting.
pub(crate) fn wait_for_group(what: &str, group: Option<&str>, stop: &AtomicBool) -> Result<String> {
    let t0 = Instant::now();
    let mut said = false;
    let name = || group.map_or("a minslip group".to_string(), |g| format!("group {g}"));
    loop {
        if let Some(g) = crate::onboard::top::find_group(group)? {
            return Ok(g);
        }
        if stop.load(Ordering::SeqCst) {
            bail!(
                "{} did not appear in {:.1} s (stopped before it started)",
                name(),
                t0.elapsed().as_secs_f64()
            );
        }
        if !said && t0.elapsed() > Duration::from_millis(500) {
            say(
                what,
                format_args!("waiting for {} to start (Ctrl-C to give up)", name()),
            );
            said = true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The session's peers from `--listen`, `--connect`, `--multicast` and `--zenoh-config`, each
/// endpoint checked, the file taken by zenoh; a session that listens beyond this machine
/// without TLS or authentication is said (`what` says it).
fn zenoh_peers(what: &str, a: &ZenohArgs) -> Result<ZenohConfig> {
    let c = ZenohConfig {
        listen: a.listen.clone(),
        connect: a.connect.clone(),
        multicast: a.multicast,
        file: a.zenoh_config.clone(),
    };
    c.check().map_err(|e| anyhow!("--{} {e}", e.kind))?;
    let cfg = zb::security::session_config(&c).map_err(|e| anyhow!("--zenoh-config {e}"))?;
    if let Some(w) = zb::security::exposure(&cfg) {
        say(what, format_args!("warning: {w}"));
    }
    Ok(c)
}

/// `minslip zenoh-bridge`.
pub fn bridge_main(a: &ZenohBridgeArgs) -> Result<u8> {
    zb::check_walker(&a.walker).map_err(|e| anyhow!("--walker: {e}"))?;
    let peers = zenoh_peers("zenoh-bridge", &a.zenoh)?;
    let cpus = cpu_list(&a.cpus)?;
    let stop = stop_after(a.duration_s)?;
    // Before zenoh starts its threads: they inherit the affinity, SCHED_OTHER.
    if !cpus.is_empty() {
        for w in minslip_node::apply_placement(&cpus, None, None).warnings {
            say("zenoh-bridge", format_args!("warning: {w}"));
        }
    }
    let group = wait_for_group("zenoh-bridge", a.target.group.as_deref(), &stop)?;
    let session = zb::open(&peers).context("opening the zenoh session")?;
    let refused = |line: &str| say("zenoh-bridge", format_args!("{line}"));
    say(
        "zenoh-bridge",
        format_args!("group {group} as walker '{}' on zenoh", a.walker),
    );
    let kind = a.target.transport();
    let st = on_transport!(kind, bridge_on(&group, &session, &a.walker, &stop, refused))?;
    let _ = session.close().wait();
    let mut out = std::io::stdout().lock();
    crate::output::write_json(&mut out, &st)?;
    Ok(0)
}

fn bridge_on<T: Connect>(
    group: &str,
    session: &zenoh::Session,
    walker: &str,
    stop: &AtomicBool,
    refused: impl FnMut(&str),
) -> Result<zb::BridgeStats> {
    let t = T::connect("minslip-zenoh-bridge", group)
        .with_context(|| format!("attaching to group {group}"))?;
    Ok(zb::run(&t, &Monotonic, session, walker, stop, refused)?)
}

/// What `minslip ground` saw (`--json`; keys documented in README.md).
#[derive(Debug, Clone, Serialize, Default)]
pub struct GroundReport {
    /// Walker name.
    pub walker: String,
    /// How the walker was found: "liveliness" (its token) or "name" (`--walker`).
    pub found_by: String,
    /// Every walker whose liveliness token was seen.
    pub walkers: Vec<String>,
    /// Replies to the first state query (`get` of the walker's keys): latest heartbeats,
    /// loop status and foot estimate.
    pub state_replies: u64,
    /// The services the state query named (from the heartbeats' `name`).
    pub services: Vec<String>,
    /// Heartbeats received.
    pub status: u64,
    /// Loop statuses received.
    pub loop_status: u64,
    /// Foot estimates received.
    pub foot_estimate: u64,
    /// Commands sent (puts of `--pitch-deg/--roll-deg`, queries of `--send`).
    pub commands_sent: u64,
    /// The reply to every command sent, in order received.
    pub replies: Vec<CommandReply>,
    /// `--send` commands that got no reply within 5 s.
    pub unanswered: u64,
    /// Whether the walker's loop status showed this station's own command in force (by its
    /// id, from the bridge's reply to it), at some time of the watch.
    pub acknowledged: bool,
    /// The ids the bridge gave this station's commands (the replies that echo its
    /// `request_id`).
    pub command_ids: Vec<u64>,
    /// Whether this station's command was still the one in force at the last loop status.
    pub in_force_at_end: bool,
    /// The last loop status.
    pub last: Option<LoopMsg>,
}

fn zerr(what: &'static str) -> impl Fn(zenoh::Error) -> anyhow::Error {
    move |e| anyhow!("zenoh {what}: {e}")
}

/// Walkers whose liveliness tokens answer within `wait`.
fn discover(session: &zenoh::Session, wait: Duration) -> Result<Vec<String>> {
    let replies = session
        .liveliness()
        .get(format!("{}/*", zb::ROOT))
        .timeout(wait)
        .wait()
        .map_err(zerr("liveliness get"))?;
    let mut walkers = Vec::new();
    while let Ok(r) = replies.recv() {
        if let Ok(s) = r.result()
            && let Some(w) = zb::walker_of_token(s.key_expr().as_str())
            && !walkers.iter().any(|x| x == w)
        {
            walkers.push(w.to_string());
        }
    }
    walkers.sort();
    Ok(walkers)
}

/// Sends `payload` as a query on the walker's command key; the bridge's reply.
fn query_command(
    session: &zenoh::Session,
    walker: &str,
    payload: &str,
) -> Result<Option<CommandReply>> {
    let replies = session
        .get(zb::key(walker, "command/attitude"))
        .payload(payload.as_bytes().to_vec())
        .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
        .timeout(Duration::from_secs(5))
        .wait()
        .map_err(zerr("get"))?;
    while let Ok(r) = replies.recv() {
        if let Ok(s) = r.result() {
            return Ok(Some(
                serde_json::from_slice(&s.payload().to_bytes()).context("command reply")?,
            ));
        }
    }
    Ok(None)
}

/// Queries the walker's latest state: (replies, service names).
fn query_state(session: &zenoh::Session, walker: &str) -> Result<(u64, Vec<String>)> {
    let replies = session
        .get(zb::key(walker, "**"))
        .timeout(Duration::from_secs(5))
        .wait()
        .map_err(zerr("get"))?;
    let (mut n, mut names) = (0, Vec::new());
    while let Ok(r) = replies.recv() {
        let Ok(s) = r.result() else { continue };
        n += 1;
        if s.key_expr().as_str().contains("/status/")
            && let Ok(m) = serde_json::from_slice::<zb::StatusMsg>(&s.payload().to_bytes())
        {
            names.push(m.name);
        }
    }
    names.sort();
    Ok((n, names))
}

/// `minslip ground`.
pub fn ground_main(a: &GroundArgs) -> Result<u8> {
    let command = match (a.pitch_deg, a.roll_deg) {
        (Some(p), Some(r)) => Some(
            CommandMsg::parse(format!("{{\"pitch_deg\": {p}, \"roll_deg\": {r}}}").as_bytes())
                .map_err(|e| anyhow!("--pitch-deg/--roll-deg: {e}"))?,
        ),
        (None, None) => None,
        _ => bail!("--pitch-deg and --roll-deg go together"),
    };
    if !(a.watch_s.is_finite() && a.watch_s > 0.0) {
        bail!(
            "--watch-s {}: must be a positive number of seconds",
            a.watch_s
        );
    }
    if let Some(w) = &a.walker {
        zb::check_walker(w).map_err(|e| anyhow!("--walker: {e}"))?;
    }
    let peers = zenoh_peers("ground", &a.zenoh)?;
    let session = zb::open(&peers).context("opening the zenoh session")?;
    let end = Instant::now() + Duration::from_secs_f64(a.watch_s);
    let mut r = GroundReport::default();
    // Find the walker: by its liveliness token, until one answers or the watch ends.
    loop {
        r.walkers = discover(&session, Duration::from_millis(500))?;
        if !r.walkers.is_empty() || Instant::now() >= end {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    r.walker = match (&a.walker, r.walkers.as_slice()) {
        (Some(w), _) => {
            r.found_by = if r.walkers.contains(w) {
                "liveliness"
            } else {
                "name"
            }
            .into();
            w.clone()
        }
        (None, [one]) => {
            r.found_by = "liveliness".into();
            one.clone()
        }
        (None, []) => bail!(
            "no walker answered on zenoh within {} s (no `{}/*` liveliness token)",
            a.watch_s,
            zb::ROOT
        ),
        (None, many) => bail!(
            "{} walkers answered ({}): choose one with --walker",
            many.len(),
            many.join(", ")
        ),
    };
    if a.discover {
        return finish(&session, a, &r, None);
    }
    (r.state_replies, r.services) = query_state(&session, &r.walker)?;
    for raw in &a.send {
        r.commands_sent += 1;
        match query_command(&session, &r.walker, raw)? {
            Some(reply) => r.replies.push(reply),
            None => r.unanswered += 1,
        }
    }
    watch(&session, command.as_ref(), end, &mut r)?;
    finish(&session, a, &r, command.as_ref())
}

/// A request id no other station picks (its replies are matched by it).
fn own_request_id() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    // Within JSON's exact integers, for any client that reads the replies as doubles.
    h.finish() >> 11
}

/// Watches the walker until `end`, putting `command` (again each second while the walker
/// does not show it in force, unless another station's command superseded it after it was).
fn watch(
    session: &zenoh::Session,
    command: Option<&CommandMsg>,
    end: Instant,
    r: &mut GroundReport,
) -> Result<()> {
    let request_id = own_request_id();
    let command = command.map(|c| CommandMsg {
        request_id: Some(request_id),
        ..*c
    });
    let sub = session
        .declare_subscriber(zb::key(&r.walker, "**"))
        .wait()
        .map_err(zerr("subscriber"))?;
    let cmd_key = zb::key(&r.walker, "command/attitude");
    let mut next_send = Instant::now();
    while Instant::now() < end {
        let Some(s) = sub
            .recv_timeout(Duration::from_millis(50))
            .map_err(|e| anyhow!("zenoh: {e}"))?
        else {
            continue;
        };
        let k = s.key_expr().as_str().to_string();
        let body = s.payload().to_bytes();
        if k.ends_with("/loop") {
            r.loop_status += 1;
            let m: LoopMsg = serde_json::from_slice(&body).context("loop status payload")?;
            // Ours in force now, by id: another station's command is not an acknowledgement.
            r.in_force_at_end = r.command_ids.contains(&m.ground_command_id);
            r.acknowledged |= r.in_force_at_end;
            // Sent again when something else holds: a later scenario command, or nothing yet;
            // a station's newer command that superseded ours after ours held is left alone.
            let other_station = m.ground_command_id != 0 && !r.in_force_at_end;
            let resend = !(r.in_force_at_end || r.acknowledged && other_station);
            r.last = Some(m);
            if let Some(c) = &command
                && resend
                && Instant::now() >= next_send
            {
                session
                    .put(&cmd_key, serde_json::to_vec(c)?)
                    .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                    .wait()
                    .map_err(zerr("put"))?;
                r.commands_sent += 1;
                next_send = Instant::now() + Duration::from_secs(1);
            }
        } else if k.ends_with("/command/reply") {
            let reply: CommandReply =
                serde_json::from_slice(&body).context("command reply payload")?;
            if reply.accepted && reply.request_id == Some(request_id) {
                r.command_ids.push(reply.command_id);
            }
            r.replies.push(reply);
        } else if k.contains("/status/") {
            r.status += 1;
        } else if k.ends_with("/foot_estimate") {
            r.foot_estimate += 1;
        }
    }
    Ok(())
}

fn finish(
    session: &zenoh::Session,
    a: &GroundArgs,
    r: &GroundReport,
    command: Option<&CommandMsg>,
) -> Result<u8> {
    let _ = session.close().wait();
    crate::output::emit(a.json, r, |out, r| {
        writeln!(
            out,
            "minslip ground: walker '{}' (found by {}; walkers seen: {}): {} heartbeats, {} loop statuses, {} foot estimates; {} command(s) sent, {} replied{}",
            r.walker,
            r.found_by,
            r.walkers.join(", "),
            r.status,
            r.loop_status,
            r.foot_estimate,
            r.commands_sent,
            r.replies.len(),
            if r.acknowledged { ", in force" } else { "" }
        )?;
        for q in &r.replies {
            match (&q.reason, q.accepted) {
                (_, true) => writeln!(out, "  accepted as command {}", q.command_id)?,
                (Some(why), false) => writeln!(out, "  refused: {why}")?,
                (None, false) => writeln!(out, "  refused")?,
            }
        }
        if let Some(l) = &r.last {
            writeln!(
                out,
                "  pitch {:.3} deg, roll {:.3} deg; ticks {}, deadline misses {}; e2e p50 {:.1} us, p99 {:.1} us",
                l.pitch_deg, l.roll_deg, l.ticks, l.deadline_misses, l.e2e_p50_us, l.e2e_p99_us
            )?;
        }
        Ok(())
    })?;
    // Finished but not done: a command that never came in force, a command nobody answered.
    let done = (command.is_none() || r.acknowledged) && r.unanswered == 0;
    Ok(if done { 0 } else { crate::EXIT_GOAL })
}
