//! The bridge's loop: forward the group's state, take the ground's commands, answer queries.

use crate::command::{CommandError, CommandMsg, CommandReply, RateLimit, RefusalLog};
use crate::{
    BridgeError, FOOT_EVERY_NS, FootMsg, GROUND_COMMAND_BASE, LoopMsg, STATUS_EVERY_NS, StatusMsg,
    key, token_key, z,
};
use minslip_messages::ServiceId;
use minslip_messages::attitude_command::{AttitudeCommand, source};
use minslip_messages::foot_estimate::FootEstimate;
use minslip_messages::leg_targets::LegTargets;
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::status::Status;
use minslip_transport::{Clock, Publish, Subscribe, Transport};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::key_expr::KeyExpr;

/// Pending commands (puts, and queries) read per turn at most, every one replied to: about
/// 50,000 a second, far above [`crate::command::RATE_HZ`], so a flood is refused by the rate,
/// with a reply, rather than left unread.
const COMMANDS_PER_TURN: usize = 1024;

/// What the bridge did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct BridgeStats {
    /// Heartbeats published to zenoh.
    pub status_out: u64,
    /// Loop statuses published.
    pub loop_out: u64,
    /// Foot estimates published.
    pub foot_out: u64,
    /// Attitude commands taken in and sent to the group.
    pub commands_in: u64,
    /// Commands refused (not JSON, not an object, unknown keys, out of range, too large,
    /// over the rate).
    pub commands_refused: u64,
    /// Of those, refused for the rate ([`crate::command::RATE_HZ`]).
    pub commands_over_rate: u64,
    /// Replies to commands (on `command/reply` or to the command's query).
    pub replies_out: u64,
    /// State queries answered (`get` on the walker's keys).
    pub queries_answered: u64,
    /// Connections between the bridge's ports and the group's that could not be made
    /// (`Transport::failed_connections`): what they carried was not bridged.
    pub failed_connections: u64,
}

/// The latest state, as its JSON, for late joiners' queries.
#[derive(Default)]
struct Latest {
    status: BTreeMap<ServiceId, (KeyExpr<'static>, u64, Vec<u8>)>,
    loop_msg: Option<Vec<u8>>,
    foot: Option<Vec<u8>>,
}

fn json_put(
    session: &zenoh::Session,
    k: &KeyExpr<'static>,
    payload: Vec<u8>,
) -> Result<(), BridgeError> {
    session
        .put(k, payload)
        .encoding(Encoding::APPLICATION_JSON)
        .wait()
        .map_err(z)
}

fn key_expr(k: String) -> Result<KeyExpr<'static>, BridgeError> {
    KeyExpr::try_from(k).map_err(z)
}

/// The bridge between one group and one zenoh session.
struct Bridge<'a, C> {
    clock: &'a C,
    session: &'a zenoh::Session,
    walker: &'a str,
    loop_key: KeyExpr<'static>,
    foot_key: KeyExpr<'static>,
    reply_key: KeyExpr<'static>,
    command_key: KeyExpr<'static>,
    latest: Latest,
    /// The command in force at the solver (its leg targets' `command_id`).
    in_force: u64,
    last_foot_ns: u64,
    rate: RateLimit,
    refusals: RefusalLog,
    stats: BridgeStats,
}

impl<C: Clock> Bridge<'_, C> {
    fn on_status(&mut self, s: &Status, now: u64) -> Result<(), BridgeError> {
        let Some(id) = s.service.id() else {
            return Ok(());
        };
        if let Some((_, sent, _)) = self.latest.status.get(&id)
            && now.saturating_sub(*sent) < STATUS_EVERY_NS
        {
            return Ok(());
        }
        let m = StatusMsg {
            service: s.service.0,
            name: id.name().to_string(),
            state: s.state,
            state_name: minslip_messages::status::state::name(s.state).to_string(),
            pid: s.pid,
            processed: s.processed,
            last_seq: s.last_seq,
        };
        let json = serde_json::to_vec(&m)?;
        let k = key_expr(key(self.walker, &format!("status/{}", s.service.0)))?;
        json_put(self.session, &k, json.clone())?;
        self.latest.status.insert(id, (k, now, json));
        self.stats.status_out += 1;
        Ok(())
    }

    fn on_loop(&mut self, l: &LoopStatus) -> Result<(), BridgeError> {
        let n = (l.n_legs as usize).min(l.length_m.len());
        let m = LoopMsg {
            actuator: l.service.id().map_or("unknown", |s| s.name()).to_string(),
            ticks: l.ticks,
            deadline_misses: l.deadline_misses,
            held_ticks: l.held_ticks,
            lost_samples: l.lost_samples,
            e2e_p50_us: l.e2e_ns.p50_ns as f64 / 1e3,
            e2e_p99_us: l.e2e_ns.p99_ns as f64 / 1e3,
            e2e_max_us: l.e2e_ns.max_ns as f64 / 1e3,
            pitch_deg: l.pitch_rad.to_degrees(),
            roll_deg: l.roll_rad.to_degrees(),
            length_m: l.length_m[..n].to_vec(),
            drive_m: (l.has_drive != 0).then_some(l.drive_m),
            walk: minslip_messages::codes::walk::name(l.walk).to_string(),
            step: l.step,
            ground_command_id: if self.in_force >= GROUND_COMMAND_BASE {
                self.in_force
            } else {
                0
            },
        };
        let json = serde_json::to_vec(&m)?;
        json_put(self.session, &self.loop_key, json.clone())?;
        self.latest.loop_msg = Some(json);
        self.stats.loop_out += 1;
        Ok(())
    }

    fn on_foot(&mut self, f: &FootEstimate, now: u64) -> Result<(), BridgeError> {
        if now.saturating_sub(self.last_foot_ns) < FOOT_EVERY_NS {
            return Ok(());
        }
        self.last_foot_ns = now;
        let n = (f.n_legs as usize).min(f.pitch_slope_rad.len());
        let deg = |v: &[f64]| v[..n].iter().map(|x| x.to_degrees()).collect();
        let m = FootMsg {
            seq: f.env.seq,
            valid: f.valid != 0,
            non_slip_foot: f.non_slip_foot,
            pitch_slope_deg: deg(&f.pitch_slope_rad),
            roll_slope_deg: deg(&f.roll_slope_rad),
        };
        let json = serde_json::to_vec(&m)?;
        json_put(self.session, &self.foot_key, json.clone())?;
        self.latest.foot = Some(json);
        self.stats.foot_out += 1;
        Ok(())
    }

    /// Checks one command's payload (and the rate), sends it to the group if good; its reply.
    /// A refusal is counted and, at most once a second, summed up to `on_refused`.
    fn on_command(
        &mut self,
        payload: &[u8],
        commands: &mut impl Publish<AttitudeCommand>,
        on_refused: &mut impl FnMut(&str),
    ) -> Result<CommandReply, BridgeError> {
        let now = self.clock.now_ns();
        let parsed = if self.rate.take(now) {
            CommandMsg::parse(payload)
        } else {
            self.stats.commands_over_rate += 1;
            Err(CommandError::Rate)
        };
        match parsed {
            Ok(c) => {
                let command_id = GROUND_COMMAND_BASE + self.stats.commands_in;
                commands.publish(&AttitudeCommand {
                    command_id,
                    issued_ns: now,
                    pitch_rad: c.pitch_deg.to_radians(),
                    roll_rad: c.roll_deg.to_radians(),
                    source: source::GROUND,
                    steps: 0,
                })?;
                self.stats.commands_in += 1;
                Ok(CommandReply::accepted(&c, command_id))
            }
            Err(e) => {
                self.stats.commands_refused += 1;
                if let Some(line) = self.refusals.refused(&e, now) {
                    on_refused(&line);
                }
                let mut r = CommandReply::refused(&e);
                // The reply names the request it answers when the payload said which.
                r.request_id = CommandMsg::request_id_of(payload);
                Ok(r)
            }
        }
    }

    /// Answers a state query with every latest sample whose key it asks for.
    fn answer(&mut self, q: &zenoh::query::Query) -> Result<(), BridgeError> {
        let wanted = |k: &KeyExpr<'static>| q.key_expr().intersects(k);
        let mut replies: Vec<(&KeyExpr<'static>, &Vec<u8>)> = Vec::new();
        for (k, _, json) in self.latest.status.values() {
            replies.push((k, json));
        }
        if let Some(j) = &self.latest.loop_msg {
            replies.push((&self.loop_key, j));
        }
        if let Some(j) = &self.latest.foot {
            replies.push((&self.foot_key, j));
        }
        let mut any = false;
        for (k, json) in replies.into_iter().filter(|(k, _)| wanted(k)) {
            q.reply(k.clone(), json.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .wait()
                .map_err(z)?;
            any = true;
        }
        self.stats.queries_answered += u64::from(any);
        Ok(())
    }
}

/// Runs the bridge between group `t` and zenoh `session` until `stop`. `on_refused` hears of
/// refused commands at most once a second, a line that counts them by reason (the caller
/// logs it); the ground hears of each by its reply.
pub fn run<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    session: &zenoh::Session,
    walker: &str,
    stop: &AtomicBool,
    mut on_refused: impl FnMut(&str),
) -> Result<BridgeStats, BridgeError> {
    let mut status = t.side_subscriber::<Status>()?;
    let mut loops = t.side_subscriber::<LoopStatus>()?;
    let mut feet = t.side_subscriber::<FootEstimate>()?;
    let mut targets = t.side_subscriber::<LegTargets>()?;
    let mut commands = t.publisher::<AttitudeCommand>()?;
    let mut b = Bridge {
        clock,
        session,
        walker,
        loop_key: key_expr(key(walker, "loop"))?,
        foot_key: key_expr(key(walker, "foot_estimate"))?,
        reply_key: key_expr(key(walker, "command/reply"))?,
        command_key: key_expr(key(walker, "command/attitude"))?,
        latest: Latest::default(),
        in_force: 0,
        last_foot_ns: 0,
        rate: RateLimit::default(),
        refusals: RefusalLog::default(),
        stats: BridgeStats::default(),
    };
    // Declared once the loop is heard (its first loop status): every service of the group is
    // up by then and beating, so a ground that finds the walker by its token finds a running
    // loop, and its first `get` returns every service's status, not the first few heard.
    let mut token = None;
    let cmd_sub = session
        .declare_subscriber(&b.command_key)
        .wait()
        .map_err(z)?;
    let cmd_queries = session
        .declare_queryable(&b.command_key)
        .wait()
        .map_err(z)?;
    let state_queries = session
        .declare_queryable(key(walker, "**"))
        .wait()
        .map_err(z)?;
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
        let now = clock.now_ns();
        while let Some(c) = targets.recv_with(|l| l.command_id)? {
            b.in_force = c;
        }
        while let Some(s) = status.try_recv()? {
            b.on_status(&s, now)?;
        }
        while let Some(l) = loops.try_recv()? {
            b.on_loop(&l)?;
        }
        if token.is_none() && b.latest.loop_msg.is_some() {
            let t = session.liveliness().declare_token(token_key(walker));
            token = Some(t.wait().map_err(z)?);
        }
        // Only the newest estimate matters: drain, keep the last.
        let mut newest = None;
        while let Some(f) = feet.try_recv()? {
            newest = Some(f);
        }
        if let Some(f) = newest {
            b.on_foot(&f, now)?;
        }
        for _ in 0..COMMANDS_PER_TURN {
            let Some(sample) = cmd_sub.try_recv().map_err(z)? else {
                break;
            };
            let reply =
                b.on_command(&sample.payload().to_bytes(), &mut commands, &mut on_refused)?;
            json_put(session, &b.reply_key, serde_json::to_vec(&reply)?)?;
            b.stats.replies_out += 1;
        }
        for _ in 0..COMMANDS_PER_TURN {
            let Some(q) = cmd_queries.try_recv().map_err(z)? else {
                break;
            };
            // A query without a command is someone looking at the walker's keys: the state
            // queryable answers it. A command comes on the command key itself, never by a
            // wider key that happens to reach it (access control grants the key, not its
            // wildcards).
            let Some(p) = q.payload().map(|p| p.to_bytes().into_owned()) else {
                continue;
            };
            if q.key_expr().as_str() != b.command_key.as_str() {
                continue;
            }
            let reply = b.on_command(&p, &mut commands, &mut on_refused)?;
            q.reply(b.command_key.clone(), serde_json::to_vec(&reply)?)
                .encoding(Encoding::APPLICATION_JSON)
                .wait()
                .map_err(z)?;
            b.stats.replies_out += 1;
        }
        while let Some(q) = state_queries.try_recv().map_err(z)? {
            b.answer(&q)?;
        }
        if let Some(line) = b.refusals.due(clock.now_ns()) {
            on_refused(&line);
        }
    }
    if let Some(line) = b.refusals.due(u64::MAX) {
        on_refused(&line);
    }
    b.stats.failed_connections = t.failed_connections();
    Ok(b.stats)
}
