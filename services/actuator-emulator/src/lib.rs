//! Actuator emulator: owns the loop's tick. Tick k is due at START + k periods; at each tick
//! it applies the setpoints that arrived in time for the previous tick to the walker physics
//! (or holds), advances the physics and publishes the raw hardware frame. Between ticks it
//! sleeps in its setpoints listener until the next tick's due time: one futex wait, woken by
//! the trajectory's notification or by the due time, never an epoll over sockets.
//!
//! It closes the loop, so it is where the loop is measured ([`LoopAccounting`]): each hop,
//! the end to end (tick due -> setpoints here), the chain and the tick's wake-up lateness,
//! deadline misses, held ticks and lost samples.
//! Safe hold: a deadline miss keeps the last setpoints; from the second miss in a row, or when
//! the setpoints say hold, the actuators hold their current lengths. Setpoints that are not
//! finite, or for another leg count, are refused (counted) and never reach the physics.

pub mod controller;
mod walk;

use minslip_emulator::Emulator;
use minslip_math::MAX_LEGS;
use minslip_messages::control::{Control, command};
use minslip_messages::fault::{Fault, kind as fault};
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::seq::{SeqClass, SeqTracker};
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::state;
use minslip_messages::{ServiceId, envelope_flags};
use minslip_node::counters::Counted;
use minslip_node::stats::{ActuatorStats, Allocs, FootEnd, LoopCounters};
use minslip_node::{
    ActuatorLogic, ActuatorSide, Detail, LoopAccounting, ServiceCtx, ServiceError, ServiceResult,
    ServiceStats, faults::Injector,
};
use minslip_rig::Rig;
use minslip_transport::{Clock, Subscribe, Transport};
use std::time::Duration;

minslip_node::counters! {
    /// What only the emulator counts.
    pub struct EmulatorCounters {
        /// Sequence gaps in the setpoints received (not counting `outage_gaps`).
        setpoint_gaps,
        /// Ticks without setpoints because a stage on the way was restarting (the gap before a
        /// sample marked restarted): never produced, not lost.
        outage_gaps,
        /// Frames swallowed by the dropped-frame fault.
        dropped_frames,
        /// Physics ticks that failed (the pose is kept).
        physics_failures,
        /// Ticks in safe hold in which a leg still moved (must stay 0: no motion on stale data).
        moved_on_stale,
        /// Ticks an actuator was stalled by an injected fault.
        stalled_ticks,
        /// Faults refused: aimed at a leg the walker does not have, or of an unknown kind.
        refused_faults,
        /// Tip-overs: the walker holds for the rest of the run (the statistics say why).
        tip_overs,
        /// Frame drive setpoints refused (not finite, or a walker without a drive).
        refused_drive_setpoints,
        /// Nanoseconds the hybrid tick wait spun on the clock (`loop.tick_spin_us`): its CPU
        /// cost.
        tick_spin_ns,
        /// Ticks it spun before.
        spun_ticks,
    }
}

/// What the actuator emulator's heartbeats and statistics count: the loop's counters, then
/// its own.
pub type EmulatorBeat = (LoopCounters, EmulatorCounters);

/// One wake-up of the tick timer: tick `k`, due at `due_ns`, woken at `now_ns`,
/// `expirations` periods since the last wake (more than 1: overrun).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// Tick number.
    pub k: u64,
    /// When it was due, CLOCK_MONOTONIC ns.
    pub due_ns: u64,
    /// When the timer woke, ns.
    pub now_ns: u64,
    /// Periods since the last wake.
    pub expirations: u64,
}

impl Wake {
    /// Tick `k` due at `due_ns`, woken at `now_ns` after `expirations` periods.
    pub fn new(k: u64, due_ns: u64, now_ns: u64, expirations: u64) -> Self {
        Self {
            k,
            due_ns,
            now_ns,
            expirations,
        }
    }
}

/// Consecutive deadline misses after which the actuators hold their current lengths.
pub const SAFE_HOLD_AFTER: u32 = 2;

/// Longest single wait between looks at the stop flag, faults and the heartbeat.
pub const MAX_WAIT: Duration = Duration::from_millis(5);

/// The emulator side of the loop, without transport: what to do with setpoints and ticks.
#[derive(Debug)]
pub struct Actuators {
    emu: Emulator,
    n: usize,
    deadline_ns: u64,
    /// (tick, due, woke) of the last tick run.
    last_published: Option<(u64, u64, u64)>,
    /// The first tick this emulator ran.
    first_tick: Option<u64>,
    pending: Option<Setpoints>,
    setpoint_seq: SeqTracker,
    misses_in_row: u32,
    /// The loop's accounting (counters, histograms, status window).
    pub acc: LoopAccounting,
    /// The emulator's own counters.
    pub emu_counters: EmulatorCounters,
    /// Peak internal force, N.
    pub internal_force_max_n: f64,
    /// The applied setpoints' walk phase and step.
    walk_at: (u8, u32),
    /// The walk's steps as they happened.
    walk: walk::WalkTruth,
    /// The tip-over that ended the walk, if one did: from it on, every actuator holds.
    tipped: Option<minslip_emulator::EmulatorError>,
}

impl Actuators {
    /// Builds the physics for `rig`.
    pub fn new(rig: &Rig) -> Result<Self, ServiceError> {
        let emu = Emulator::new(rig).map_err(|e| ServiceError::Setup {
            what: "emulator",
            cause: Box::new(e),
        })?;
        Ok(Self {
            n: rig.legs(),
            walk: walk::WalkTruth::new(&emu, rig.legs()),
            walk_at: (0, 0),
            tipped: None,
            emu,
            deadline_ns: rig.deploy.control_loop.deadline_ns(),
            last_published: None,
            first_tick: None,
            pending: None,
            setpoint_seq: SeqTracker::default(),
            misses_in_row: 0,
            acc: LoopAccounting::new(0, false, true)?,
            emu_counters: EmulatorCounters::default(),
            internal_force_max_n: 0.0,
        })
    }

    /// The physics.
    pub fn emulator(&self) -> &Emulator {
        &self.emu
    }

    /// The physics, mutable (fault hooks).
    pub fn emulator_mut(&mut self) -> &mut Emulator {
        &mut self.emu
    }

    /// Whether the setpoints of the last published tick have come.
    pub fn answered(&self) -> bool {
        self.pending.is_some()
    }

    /// Whether the actuators are in safe hold (no timely setpoints for [`SAFE_HOLD_AFTER`]
    /// ticks or more).
    pub fn safe_holding(&self) -> bool {
        self.misses_in_row >= SAFE_HOLD_AFTER
    }

    /// Setpoints `sp` received at `now_ns`.
    pub fn on_setpoints(&mut self, sp: &Setpoints, now_ns: u64) {
        // Setpoints for a tick this emulator never published (the topic's history after a
        // restart, or a peer's leftovers) are stale: counted late, kept out of the sequence
        // and latency accounting.
        if self.first_tick.is_none_or(|k0| sp.env.seq < k0) {
            self.acc.counters.late_setpoints += 1;
            return;
        }
        let c = &mut self.acc.counters;
        let restarted = sp.env.flags & envelope_flags::RESTARTED != 0;
        match self.setpoint_seq.observe(sp.env.seq) {
            // A stage on the way restarted: the ticks it missed were never produced.
            SeqClass::Gap(n) if restarted => self.emu_counters.outage_gaps += n,
            SeqClass::Gap(n) => self.emu_counters.setpoint_gaps += n,
            SeqClass::Duplicate => c.duplicates += 1,
            SeqClass::Reordered => c.reordered += 1,
            SeqClass::Jump => c.sequence_jumps += 1,
            SeqClass::First | SeqClass::Next => {}
        }
        let stamps = &sp.env.stamps;
        if stamps.tick_ns > 0 && now_ns >= stamps.tick_ns {
            self.acc.record_e2e(now_ns - stamps.tick_ns);
        }
        if stamps.emulator_pub_ns > 0 && now_ns >= stamps.emulator_pub_ns {
            self.acc.record_chain(now_ns - stamps.emulator_pub_ns);
        }
        self.acc.record_hops(stamps, now_ns);
        let n = self.n.min(MAX_LEGS);
        let sane = sp.n_legs as usize == self.n && sp.length_m[..n].iter().all(|v| v.is_finite());
        if !sane {
            self.acc.counters.refused_setpoints += 1;
            return;
        }
        match self.last_published {
            Some((seq, due, _)) if sp.env.seq == seq && now_ns <= due + self.deadline_ns => {
                self.pending = Some(*sp)
            }
            _ => self.acc.counters.late_setpoints += 1,
        }
    }

    /// Applies one fault aimed at the emulator; one it cannot apply (a leg the walker does not
    /// have, an unknown kind) is counted and ignored.
    pub fn on_fault(&mut self, f: &Fault) {
        let leg = f.target as usize;
        let n = self.n;
        let fx = self.emu.faults_mut();
        match f.kind {
            fault::STALL_ACTUATOR if leg < n => fx.stuck[leg] = true,
            fault::UNSTALL if leg < n => fx.stuck[leg] = false,
            fault::DROP_FRAMES => fx.drop_frames = fx.drop_frames.saturating_add(f.count),
            fault::NAN_FIELD if f.target <= 2 => {
                fx.corrupt_frames = fx.corrupt_frames.saturating_add(f.count);
                fx.corrupt_field = f.target;
            }
            _ => self.emu_counters.refused_faults += 1,
        }
    }

    /// Tick `wake.k`: applies setpoints or holds, runs the physics, and fills the frame to
    /// publish (false when the dropped-frame fault swallows it).
    pub fn on_tick(&mut self, wake: Wake, clock: &impl Clock, out: &mut RawFrame) -> bool {
        let Wake {
            k,
            due_ns,
            now_ns,
            expirations,
        } = wake;
        let missed = expirations.saturating_sub(1);
        let first = self.last_published.is_none();
        self.acc.begin_tick(k);
        let c = &mut self.acc.counters;
        c.overruns += missed;
        c.ticks += if first { missed } else { expirations };
        self.acc.record_jitter(now_ns.saturating_sub(due_ns));
        let held = !first && self.apply_pending();
        let c = &mut self.acc.counters;
        // Overrun periods are ticks too: they had no setpoints in time.
        c.deadline_misses += missed;
        c.held_ticks += missed;
        if held || missed > 0 {
            c.miss_events += 1;
        }
        let safe_hold = held && self.misses_in_row >= SAFE_HOLD_AFTER;
        let before = *self.emu.lengths();
        if self.emu.faults().stuck[..self.n].contains(&true) {
            self.emu_counters.stalled_ticks += 1;
        }
        if self.tipped.is_some() {
            self.emu.hold();
        }
        for _ in 0..expirations.clamp(1, 1000) {
            let t0 = clock.now_ns();
            match self.emu.tick() {
                Ok(_) => {}
                Err(e @ minslip_emulator::EmulatorError::TipOver { .. }) => {
                    self.emu_counters.tip_overs += 1;
                    self.emu.hold();
                    self.tipped.get_or_insert(e);
                }
                Err(_) => self.emu_counters.physics_failures += 1,
            }
            self.acc.record_physics(clock.now_ns().saturating_sub(t0));
            self.walk.on_tick(&self.emu, self.walk_at.0, self.walk_at.1);
        }
        if safe_hold {
            self.acc.counters.safe_hold_ticks += 1;
            if (0..self.n).any(|i| (self.emu.lengths()[i] - before[i]).abs() > 1e-12) {
                self.emu_counters.moved_on_stale += 1;
            }
        }
        self.internal_force_max_n = self.internal_force_max_n.max(self.emu.internal_force_n());
        self.last_published = Some((k, due_ns, now_ns));
        self.first_tick.get_or_insert(k);
        self.acc.last_tick = k;
        let Some(f) = self.emu.frame() else {
            self.emu_counters.dropped_frames += 1;
            return false;
        };
        // The payload only: the envelope is the runtime's (`ActuatorSide::publish`).
        *out = RawFrame {
            n_legs: self.n as u32,
            held: u8::from(held),
            overran_periods: u32::try_from(missed).unwrap_or(u32::MAX),
            ..RawFrame::default()
        };
        for i in 0..self.n {
            out.length_m[i] = f.length_m[i];
            out.normal_force_n[i] = f.normal_force_n[i];
            out.contact[i] = u8::from(f.contact[i]);
        }
        out.pitch_rad = f.pitch_rad;
        out.roll_rad = f.roll_rad;
        out.drive_m = self.emu.drive_m();
        out.has_drive = u8::from(self.emu.has_drive());
        // What really happened, for the views and the report (no stage reads it).
        let (a, p) = (self.emu.attitude(), self.emu.position());
        out.truth_valid = 1;
        out.truth_body_position_m = p.into();
        out.truth_pitch_rad = a.pitch_rad;
        out.truth_roll_rad = a.roll_rad;
        for i in 0..self.n {
            out.truth_foot_m[i] = self.emu.foot(i).into();
            let c = self.emu.contact(i);
            out.truth_slip_m[i] = c.slip_vector().into();
            out.truth_contact[i] = u8::from(c.anchor.is_some());
        }
        true
    }

    /// Applies the setpoints that came in time for this tick, or holds; true when held (a
    /// deadline miss).
    fn apply_pending(&mut self) -> bool {
        let c = &mut self.acc.counters;
        let Some(sp) = self.pending.take() else {
            c.deadline_misses += 1;
            c.held_ticks += 1;
            if let Some((_, due, woke)) = self.last_published
                && woke.saturating_sub(due) > self.deadline_ns / 2
            {
                c.late_wake_misses += 1;
            }
            self.misses_in_row += 1;
            if self.misses_in_row >= SAFE_HOLD_AFTER {
                self.emu.hold();
            }
            return true;
        };
        c.on_time += 1;
        self.misses_in_row = 0;
        let mut buf = [0.0; MAX_LEGS];
        buf[..self.n].copy_from_slice(&sp.length_m[..self.n]);
        self.walk_at = (sp.walk, sp.step);
        if sp.valid == 0 || !self.emu.set_setpoints(&buf) {
            c.hold_commanded += 1;
            self.emu.hold();
        } else if sp.has_drive != 0 && !self.emu.set_drive_setpoint(sp.drive_m) {
            self.emu_counters.refused_drive_setpoints += 1;
        }
        false
    }

    /// Closes the status window at `now_ns` into `out`.
    pub fn loop_status(&mut self, now_ns: u64, out: &mut LoopStatus) {
        let a = self.emu.attitude();
        let lengths = *self.emu.lengths();
        self.acc.loop_status(
            now_ns,
            ServiceId::ActuatorEmulator,
            (a.pitch_rad, a.roll_rad),
            &lengths[..self.n],
            out,
        );
        (out.walk, out.step) = self.walk_at;
        out.has_drive = u8::from(self.emu.has_drive());
        out.drive_m = self.emu.drive_m();
    }

    /// The loop's counters so far, with the losses in transport: sequence gaps that injected
    /// drops and timer overruns (ticks that never had a frame) do not explain.
    pub fn loop_counters(&self) -> LoopCounters {
        let mut counters = self.acc.counters;
        let e = &self.emu_counters;
        counters.lost_samples = e
            .setpoint_gaps
            .saturating_sub(e.dropped_frames)
            .saturating_sub(counters.overruns);
        counters
    }

    /// The actuator-side figures for the statistics.
    pub fn actuator_stats(&self) -> ActuatorStats {
        let a = self.emu.attitude();
        ActuatorStats {
            histograms: self.acc.histograms(),
            last_tick: self.acc.last_tick,
            final_pitch_rad: a.pitch_rad,
            final_roll_rad: a.roll_rad,
            final_body_position_m: Some(self.emu.position().into()),
            internal_force_n_max: Some(self.internal_force_max_n),
            feet: (0..self.n)
                .map(|i| FootEnd {
                    length_m: self.emu.lengths()[i],
                    slip_m: Some(self.emu.contact(i).slip_net_m()),
                    slip_path_m: Some(self.emu.contact(i).slip_path_m),
                })
                .collect(),
            duration_s: self.emu.ticks() as f64 * self.emu.dt_s(),
            windows: self.acc.windows(),
            walk: self.walk.steps(),
            tip_over: self.tipped.as_ref().map(|e| e.to_string()),
        }
    }

    /// Statistics for the launcher.
    pub fn stats(&self, ctx: &ServiceCtx, allocs: Allocs) -> ServiceStats {
        ServiceStats::new(
            ctx,
            allocs,
            Counted::of(&self.beat()),
            Detail::Actuator(Box::new(self.actuator_stats())),
        )
    }

    /// Its counters: the loop's, then the emulator's own (what heartbeats carry).
    pub fn beat(&self) -> EmulatorBeat {
        (self.loop_counters(), self.emu_counters)
    }
}

impl ActuatorLogic for Actuators {
    type Counters = EmulatorBeat;

    fn accounting(&mut self) -> &mut LoopAccounting {
        &mut self.acc
    }

    fn counters(&self) -> EmulatorBeat {
        self.beat()
    }

    fn loop_status(&mut self, now_ns: u64, out: &mut LoopStatus) {
        Actuators::loop_status(self, now_ns, out);
    }

    fn stats(&self, ctx: &ServiceCtx, allocs: Allocs) -> ServiceStats {
        Actuators::stats(self, ctx, allocs)
    }
}

/// The tick's timing: tick k is due at `origin_ns + k * period_ns`.
#[derive(Debug, Clone, Copy)]
struct Ticker {
    origin_ns: u64,
    period_ns: u64,
    next: u64,
}

impl Ticker {
    fn due(&self, k: u64) -> u64 {
        self.origin_ns
            .saturating_add(k.saturating_mul(self.period_ns))
    }

    /// The first tick at or after `now_ns` (a restarted emulator continues the numbering).
    fn starting(origin_ns: u64, period_ns: u64, now_ns: u64, at_least: u64) -> Self {
        let first = now_ns
            .saturating_sub(origin_ns)
            .div_ceil(period_ns)
            .max(at_least);
        Self {
            origin_ns,
            period_ns,
            next: first,
        }
    }
}

/// Runs the emulator service until stopped: waits for the launcher's START (or starts at
/// once with `--autostart`), then ticks.
pub fn run<T: Transport, C: Clock>(t: &T, clock: &C, rig: &Rig, ctx: &ServiceCtx) -> ServiceResult {
    let mut control = t.side_subscriber::<Control>()?;
    let mut faults = Injector::new(t.side_subscriber::<Fault>()?, ctx.service)?;
    let mut act = Actuators::new(rig)?;
    let mut side = ActuatorSide::open(t, ctx, &mut act)?;
    let period = rig.deploy.control_loop.period_ns();
    let mut frame = RawFrame::default();
    ctx.enter_loop();
    side.ready(clock)?;
    // No launcher: the first tick is one period from now.
    let mut ticker = ctx
        .autostart
        .then(|| Ticker::starting(clock.now_ns(), period, clock.now_ns(), 1));
    if let (Some(t), Some(l)) = (&ticker, &act.acc.hlog) {
        l.set_origin(t.due(0));
    }
    // The chain is answering the last frame: nothing else may run before its setpoints (the
    // emulator has the highest priority on the loop's core), unless they are overdue.
    let mut in_flight: Option<u64> = None;
    let half_deadline = rig.deploy.control_loop.deadline_ns() / 2;
    let deadline = rig.deploy.control_loop.deadline_ns();
    let spin = rig.deploy.control_loop.tick_spin_ns();
    while !ctx.stopping() {
        let now = clock.now_ns();
        if in_flight.is_none_or(|due| now >= due + half_deadline) {
            while let Some(c) = control.try_recv()? {
                if c.command == command::START && ticker.is_none() {
                    let t = Ticker::starting(c.at_ns, period, clock.now_ns(), 0);
                    if let Some(l) = &act.acc.hlog {
                        l.set_origin(c.at_ns);
                    }
                    ticker = Some(t);
                }
            }
            while let Some(f) = faults.poll()? {
                act.on_fault(&f);
            }
            side.housekeep(clock, now, state::RUNNING, &mut act)?;
        }
        let Some(tk) = &mut ticker else {
            side.setpoints.wait(MAX_WAIT)?;
            while side.setpoints.recv_with(|_| ())?.is_some() {}
            continue;
        };
        let due = tk.due(tk.next);
        let now = clock.now_ns();
        // The hybrid wait spins the last `spin` before the tick, but never while the chain is
        // answering the last frame within its deadline: a late chain is not preempted by it.
        let may_spin = spin > 0 && in_flight.is_none_or(|d| now >= d + deadline);
        let wake_at = if may_spin {
            due.saturating_sub(spin)
        } else {
            due
        };
        if now < due {
            if now >= wake_at {
                let t0 = now;
                while clock.now_ns() < due {
                    std::hint::spin_loop();
                }
                act.emu_counters.tick_spin_ns += clock.now_ns().saturating_sub(t0);
                act.emu_counters.spun_ticks += 1;
            } else {
                // Sleep in the listener until the tick (or the spin before it) is due, or
                // setpoints come.
                side.setpoints.wait(Duration::from_nanos(
                    (wake_at - now).min(MAX_WAIT.as_nanos() as u64),
                ))?;
            }
            // What came meanwhile (overdue setpoints during a spin count before the tick, as
            // in a wait).
            while side
                .setpoints
                .recv_with(|s| act.on_setpoints(s, clock.now_ns()))?
                .is_some()
            {}
            if act.answered() {
                in_flight = None;
            }
            continue;
        }
        // The tick: periods that passed without a wake-up are overruns.
        let exp = 1 + (now - due) / period;
        let k = tk.next + exp - 1;
        if act.on_tick(Wake::new(k, tk.due(k), now, exp), clock, &mut frame) {
            side.publish(clock, k, tk.due(k), &frame, &mut act)?;
            in_flight = Some(tk.due(k));
        }
        tk.next = k + 1;
    }
    Ok(side.finish(clock.now_ns(), ctx, &mut act))
}

#[cfg(test)]
mod tests;
