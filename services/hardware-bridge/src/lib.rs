//! Hardware bridge: the service that takes the actuator emulator's place in the loop when
//! the rig's `[hardware] backend = "hardware"`. It speaks the UDP frame protocol of
//! [`minslip_hwproto`] to the walker's motor/sensor controllers.
//!
//! - Sensor frames in: decoded (magic, version, length, checksum, leg count, finite values),
//!   their frame counters classified (lost, duplicate, reordered, jump: each counted; a
//!   duplicate or reordered frame is dropped), then published on the loop as raw frames under
//!   the bridge's own tick count, so no number from the wire can disorder the loop. The
//!   frame's arrival is the onboard loop's origin (`stamps.tick_ns`).
//! - Setpoints out: the trajectory's setpoints for the latest frame, within the deadline
//!   after its arrival, go out as a setpoint frame for the controllers' tick; late or stale
//!   setpoints are counted and never sent, so the controllers hold (their safe-hold rule is
//!   the emulator's: the last setpoints once, then the current lengths).
//! - Link: no sensor frame for `link_timeout_ms` and the link is down (counted); the bridge
//!   sends nothing but hellos, every `hello_interval_ms`, until frames come again.
//! - Measured ([`LoopAccounting`]): the controllers' own end to end (echoed in their frames),
//!   the round trip on the wire, the onboard chain (frame in -> setpoints back) and the hops.

use minslip_hwproto::{self as hw, Frame, HelloFrame, SetpointFrame, flags};
use minslip_messages::ServiceId;
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::seq::{SeqClass, SeqTracker};
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::state;
use minslip_node::counters::Counted;
use minslip_node::stats::{ActuatorStats, Allocs, FootEnd, LoopCounters};
use minslip_node::{
    ActuatorLogic, ActuatorSide, Detail, LoopAccounting, ServiceCtx, ServiceError, ServiceResult,
    ServiceStats,
};
use minslip_rig::Rig;
use minslip_transport::{Clock, Subscribe, Transport, udp};
use std::net::UdpSocket;
use std::time::Duration;

minslip_node::counters! {
    /// What only the hardware bridge counts.
    pub struct BridgeCounters {
        /// Sensor frames received and published.
        frames,
        /// Setpoint frames sent.
        setpoint_frames,
        /// Hellos sent.
        hellos,
        /// Times the link went down (no frame for the link timeout).
        link_losses,
        /// Datagrams refused (bad magic, version, kind, length, checksum, or a NaN).
        refused,
        /// Well-formed frames refused: wrong leg count, or not a sensor frame.
        unexpected,
        /// Of those, sensor frames of another leg count than the rig's (controllers of another
        /// walker).
        wrong_legs,
        /// Sends that failed.
        send_errors,
    }
}

/// What the hardware bridge's heartbeats and statistics count: the loop's counters, then its
/// own.
pub type BridgeBeat = (LoopCounters, BridgeCounters);

/// Residence times kept for matching the controllers' echoes (ticks).
const RING: usize = 64;

/// Longest single wait between looks at the stop flag, the link and the heartbeat.
pub const MAX_WAIT: Duration = Duration::from_millis(5);

/// The latest sensor frame: the loop's tick for it, the controllers' tick, its arrival, and
/// whether it was answered in time.
#[derive(Debug, Clone, Copy)]
struct Latest {
    loop_tick: u64,
    tick: u64,
    at_ns: u64,
    answered: bool,
}

/// The bridge's logic, without sockets or transport.
#[derive(Debug)]
pub struct Bridge {
    n: usize,
    period_ns: u64,
    deadline_ns: u64,
    link_timeout_ns: u64,
    hello_ns: u64,
    session: u64,
    latest: Option<Latest>,
    first_tick: u64,
    frame_seq: SeqTracker,
    last_echo: u64,
    residence: [(u64, u64); RING],
    tx_seq: u32,
    hello_seq: u32,
    next_hello: u64,
    link_up: bool,
    /// Last frame's attitude, rad.
    pub attitude_rad: (f64, f64),
    /// Last frame's leg lengths, m.
    pub length_m: [f64; hw::MAX_LEGS],
    /// Last frame's drive position, m, if the controllers have a drive.
    pub drive_m: Option<f64>,
    /// The walk's phase and step the last setpoints sent named.
    walk_at: (u8, u32),
    /// The loop's accounting.
    pub acc: LoopAccounting,
    /// The bridge's own counters.
    pub counters: BridgeCounters,
}

impl Bridge {
    /// A bridge for `rig`, `session` distinguishing this start from the last.
    pub fn new(rig: &Rig, session: u64) -> Result<Self, ServiceError> {
        let h = &rig.deploy.hardware;
        Ok(Self {
            n: rig.legs(),
            period_ns: rig.deploy.control_loop.period_ns(),
            deadline_ns: rig.deploy.control_loop.deadline_ns(),
            link_timeout_ns: (h.link_timeout_ms * 1e6) as u64,
            hello_ns: (h.hello_interval_ms * 1e6) as u64,
            session,
            latest: None,
            first_tick: 0,
            frame_seq: SeqTracker::default(),
            last_echo: hw::NONE,
            residence: [(hw::NONE, 0); RING],
            tx_seq: 0,
            hello_seq: 0,
            next_hello: 0,
            link_up: false,
            attitude_rad: (f64::NAN, f64::NAN),
            length_m: [f64::NAN; hw::MAX_LEGS],
            drive_m: None,
            walk_at: (0, 0),
            acc: LoopAccounting::new(session, true, false)?,
            counters: BridgeCounters::default(),
        })
    }

    /// Numbers the loop's ticks from `k` (a restarted bridge continues where the group's last
    /// raw frame left off).
    pub fn start_at(&mut self, k: u64) {
        self.first_tick = k;
    }

    /// Whether sensor frames are coming.
    pub fn link_up(&self) -> bool {
        self.link_up
    }

    /// Whether the latest frame still waits for its setpoints (and until when).
    pub fn awaiting(&self) -> Option<u64> {
        self.latest
            .filter(|l| !l.answered)
            .map(|l| l.at_ns + self.deadline_ns)
    }

    /// A datagram `b` arrived at `now_ns`; when it is a sensor frame to publish, fills `out`'s
    /// payload and returns the loop's tick for it (sampled at `now_ns`: the frame's envelope is
    /// the runtime's, `ActuatorSide::publish`).
    pub fn on_datagram(&mut self, b: &[u8], now_ns: u64, out: &mut RawFrame) -> Option<u64> {
        let f = match hw::decode(b) {
            Ok(Frame::Sensor(f)) => f,
            Ok(_) => {
                self.counters.unexpected += 1;
                return None;
            }
            Err(_) => {
                self.counters.refused += 1;
                return None;
            }
        };
        if f.n_legs as usize != self.n {
            self.counters.unexpected += 1;
            self.counters.wrong_legs += 1;
            return None;
        }
        let c = &mut self.acc.counters;
        match self.frame_seq.observe_wrapping(f.seq) {
            SeqClass::Gap(n) => c.lost_samples += n,
            SeqClass::Jump => c.sequence_jumps += 1,
            SeqClass::Duplicate => {
                c.duplicates += 1;
                return None;
            }
            SeqClass::Reordered => {
                c.reordered += 1;
                return None;
            }
            SeqClass::First | SeqClass::Next => {}
        }
        let next_tick = self.latest.map_or(self.first_tick, |l| l.loop_tick + 1);
        self.acc.begin_tick(next_tick);
        let c = &mut self.acc.counters;
        let loop_tick = match self.latest {
            Some(l) => {
                c.ticks += 1;
                if l.answered {
                    c.on_time += 1;
                } else {
                    c.deadline_misses += 1;
                    c.miss_events += 1;
                }
                let interval = now_ns.saturating_sub(l.at_ns);
                self.acc.record_jitter(interval.abs_diff(self.period_ns));
                l.loop_tick + 1
            }
            None => self.first_tick,
        };
        let c = &mut self.acc.counters;
        self.counters.frames += 1;
        c.held_ticks += u64::from(f.flags & flags::HELD != 0);
        c.safe_hold_ticks += u64::from(f.flags & flags::SAFE_HOLD != 0);
        self.latest = Some(Latest {
            loop_tick,
            tick: f.tick,
            at_ns: now_ns,
            answered: false,
        });
        self.acc.last_tick = loop_tick;
        self.link_up = true;
        self.on_echo(&f);
        *out = RawFrame {
            n_legs: self.n as u32,
            held: u8::from(f.flags & flags::HELD != 0),
            pitch_rad: f.pitch_rad,
            roll_rad: f.roll_rad,
            has_drive: u8::from(f.flags & flags::DRIVE != 0),
            drive_m: f.drive_m,
            ..RawFrame::default()
        };
        for i in 0..self.n {
            out.length_m[i] = f.length_m[i];
            out.normal_force_n[i] = f.normal_force_n[i];
            out.contact[i] = u8::from(f.contact_mask & (1 << i) != 0);
        }
        self.attitude_rad = (f.pitch_rad, f.roll_rad);
        self.length_m = f.length_m;
        self.drive_m = (f.flags & flags::DRIVE != 0).then_some(f.drive_m);
        Some(loop_tick)
    }

    /// The controllers' echo of a tick answered: their end to end, and the wire's share.
    fn on_echo(&mut self, f: &hw::SensorFrame) {
        if f.answered_tick == hw::NONE || f.answered_tick == self.last_echo {
            return;
        }
        self.last_echo = f.answered_tick;
        self.acc.record_e2e(f.answer_e2e_ns);
        let (tick, res) = self.residence[(f.answered_tick % RING as u64) as usize];
        if tick == f.answered_tick
            && let Some(wire) = f
                .answer_e2e_ns
                .checked_sub(f.answer_tx_ns)
                .and_then(|v| v.checked_sub(res))
        {
            self.acc.record_udp(wire);
        }
    }

    /// Setpoints `sp` arrived at `now_ns`; returns the frame to send, if they are for the
    /// latest sensor frame and within its deadline.
    pub fn on_setpoints(&mut self, sp: &Setpoints, now_ns: u64) -> Option<SetpointFrame> {
        let stamps = &sp.env.stamps;
        if stamps.tick_ns > 0 && now_ns >= stamps.tick_ns {
            self.acc.record_chain(now_ns - stamps.tick_ns);
        }
        self.acc.record_hops(stamps, now_ns);
        let n = self.n.min(hw::MAX_LEGS);
        let finite = sp.length_m[..n].iter().all(|v| v.is_finite())
            && (sp.has_drive == 0 || sp.drive_m.is_finite());
        let deadline = self.deadline_ns;
        let Some(l) = self
            .latest
            .as_mut()
            .filter(|l| sp.env.seq == l.loop_tick && !l.answered && now_ns <= l.at_ns + deadline)
        else {
            self.acc.counters.late_setpoints += 1;
            return None;
        };
        l.answered = true;
        let move_ = sp.valid != 0 && sp.n_legs as usize == self.n && finite;
        if sp.valid != 0 && !move_ {
            self.acc.counters.refused_setpoints += 1;
        }
        if !move_ {
            self.acc.counters.hold_commanded += 1;
        }
        let mut f = SetpointFrame {
            seq: self.tx_seq,
            flags: if move_ { flags::MOVE } else { 0 },
            n_legs: self.n as u8,
            tick: l.tick,
            residence_ns: now_ns - l.at_ns,
            ..SetpointFrame::default()
        };
        self.walk_at = (sp.walk, sp.step);
        if move_ {
            f.length_m[..n].copy_from_slice(&sp.length_m[..n]);
            if sp.has_drive != 0 {
                // The frame drive moves with the legs (a frame walker's walk).
                f.flags |= flags::DRIVE;
                f.drive_m = sp.drive_m;
            }
        }
        self.tx_seq = self.tx_seq.wrapping_add(1);
        self.residence[(l.tick % RING as u64) as usize] = (l.tick, f.residence_ns);
        Some(f)
    }

    /// Link supervision at `now_ns`: returns a hello to send while the link is down.
    pub fn on_idle(&mut self, now_ns: u64) -> Option<HelloFrame> {
        if self.link_up
            && let Some(l) = self.latest
            && now_ns.saturating_sub(l.at_ns) > self.link_timeout_ns
        {
            self.link_up = false;
            self.counters.link_losses += 1;
            self.next_hello = now_ns;
        }
        if self.link_up || now_ns < self.next_hello {
            return None;
        }
        self.next_hello = now_ns + self.hello_ns;
        self.counters.hellos += 1;
        let h = HelloFrame {
            seq: self.hello_seq,
            n_legs: self.n as u8,
            session: self.session,
        };
        self.hello_seq = self.hello_seq.wrapping_add(1);
        Some(h)
    }

    /// Closes the status window at `now_ns` into `out`.
    pub fn loop_status(&mut self, now_ns: u64, out: &mut LoopStatus) {
        let lengths = self.length_m;
        self.acc.loop_status(
            now_ns,
            ServiceId::HardwareBridge,
            self.attitude_rad,
            &lengths[..self.n],
            out,
        );
        (out.walk, out.step) = self.walk_at;
        out.has_drive = u8::from(self.drive_m.is_some());
        out.drive_m = self.drive_m.unwrap_or(0.0);
    }

    /// Statistics for the launcher.
    pub fn stats(&self, ctx: &ServiceCtx, allocs: Allocs) -> ServiceStats {
        let a = ActuatorStats {
            histograms: self.acc.histograms(),
            last_tick: self.acc.last_tick,
            final_pitch_rad: self.attitude_rad.0,
            final_roll_rad: self.attitude_rad.1,
            final_body_position_m: None,
            internal_force_n_max: None,
            feet: self.length_m[..self.n]
                .iter()
                .map(|l| FootEnd {
                    length_m: *l,
                    slip_m: None,
                    slip_path_m: None,
                })
                .collect(),
            duration_s: 0.0,
            windows: self.acc.windows(),
            walk: Vec::new(),
            tip_over: None,
        };
        let beat: BridgeBeat = (self.acc.counters, self.counters);
        ServiceStats::new(
            ctx,
            allocs,
            Counted::of(&beat),
            Detail::Actuator(Box::new(a)),
        )
    }
}

impl ActuatorLogic for Bridge {
    type Counters = BridgeBeat;

    fn accounting(&mut self) -> &mut LoopAccounting {
        &mut self.acc
    }

    fn counters(&self) -> BridgeBeat {
        (self.acc.counters, self.counters)
    }

    fn loop_status(&mut self, now_ns: u64, out: &mut LoopStatus) {
        Bridge::loop_status(self, now_ns, out);
    }

    fn stats(&self, ctx: &ServiceCtx, allocs: Allocs) -> ServiceStats {
        Bridge::stats(self, ctx, allocs)
    }
}

/// Runs the bridge until stopped.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let os = |what| move |cause| ServiceError::Os { what, cause };
    let controller =
        rig.deploy.hardware.controller.ok_or_else(|| {
            ServiceError::Config("the rig names no [hardware] controller address")
        })?;
    let sock = UdpSocket::bind(rig.deploy.hardware.bind).map_err(os("udp bind"))?;
    sock.set_nonblocking(true).map_err(os("udp nonblocking"))?;
    let mut b = Bridge::new(rig, clock.now_ns())?;
    // The topic keeps its last sample for late joiners: a restarted bridge continues the
    // loop's tick count from it.
    let mut history = t.side_subscriber::<RawFrame>()?;
    while let Some(k) = history.recv_with(|f| f.env.seq)? {
        b.start_at(k.saturating_add(1));
    }
    drop(history);
    let mut side = ActuatorSide::open(t, ctx, &mut b)?;
    if let Some(l) = &b.acc.hlog {
        l.set_origin(clock.now_ns());
    }
    ctx.enter_loop();
    side.ready(clock)?;
    let mut rx = [0u8; 2048];
    let mut tx = [0u8; hw::MAX_FRAME];
    let mut frame = RawFrame::default();
    while !ctx.stopping() {
        if let Some(deadline) = b.awaiting() {
            // The latest frame waits for its setpoints: sleep in the listener until they
            // come or the deadline passes.
            let now = clock.now_ns();
            if now < deadline {
                side.setpoints
                    .wait(Duration::from_nanos(deadline - now).min(MAX_WAIT))?;
            }
            while let Some(f) = side
                .setpoints
                .recv_with(|s| b.on_setpoints(s, clock.now_ns()))?
            {
                let Some(f) = f else { continue };
                let len = f.encode(&mut tx);
                match sock.send_to(&tx[..len], controller) {
                    Ok(_) => b.counters.setpoint_frames += 1,
                    Err(_) => b.counters.send_errors += 1,
                }
            }
            if b.awaiting().is_some_and(|d| clock.now_ns() < d) {
                continue;
            }
        } else {
            udp::wait_readable(&sock, MAX_WAIT).map_err(os("udp wait"))?;
            // Setpoints that come after their deadline are counted late and dropped.
            while side
                .setpoints
                .recv_with(|s| b.on_setpoints(s, clock.now_ns()))?
                .is_some()
            {}
        }
        udp::drain(
            &sock,
            &mut rx,
            |d, _| {
                let at = clock.now_ns();
                if let Some(k) = b.on_datagram(d, at, &mut frame) {
                    side.publish(clock, k, at, &frame, &mut b)?;
                }
                Ok(())
            },
            os("udp recv"),
        )?;
        let now = clock.now_ns();
        if let Some(h) = b.on_idle(now) {
            let len = h.encode(&mut tx);
            if sock.send_to(&tx[..len], controller).is_err() {
                b.counters.send_errors += 1;
            }
        }
        let st = if b.link_up() {
            state::RUNNING
        } else {
            state::READY
        };
        side.housekeep(clock, now, st, &mut b)?;
    }
    Ok(side.finish(clock.now_ns(), ctx, &mut b))
}

#[cfg(test)]
mod tests;
