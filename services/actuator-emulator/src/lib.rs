//! Actuator emulator: owns the loop's tick. An absolute periodic timerfd fires at the rig's
//! rate; each tick applies the setpoints that arrived in time for the previous tick to the
//! walker physics (or holds), advances the physics and publishes the raw hardware frame.
//!
//! It closes the loop, so it is where the loop is measured: from the stamps every setpoint
//! carries it records each hop's latency, the end-to-end latency (tick due -> setpoints here)
//! and the tick jitter, and counts deadline misses, held ticks and lost samples.
//! Safe hold: a deadline miss keeps the last setpoints; from the second miss in a row, or when
//! the setpoints say hold, the actuators hold their current lengths.

pub mod controller;

use hdrhistogram::Histogram;
use minslip_emulator::Emulator;
use minslip_math::MAX_LEGS;
use minslip_messages::control::{Control, command};
use minslip_messages::fault::{Fault, kind as fault};
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::state;
use minslip_rig::Rig;
use minslip_transport::poll::Poller;
use minslip_transport::service::{
    HEARTBEAT_NS, Heartbeat, Injector, LoopWindow, ServiceCtx, ServiceError, ServiceStats,
    new_histogram, new_histograms,
};
use minslip_transport::timer::TickTimer;
use minslip_transport::{Clock, Publish, Subscribe, Transport};

const TIMER: u64 = 0;
const SETPOINTS: u64 = 1;
const CONTROL: u64 = 2;

/// Consecutive deadline misses after which the actuators hold their current lengths.
pub const SAFE_HOLD_AFTER: u32 = 2;

/// Loop accounting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Ticks whose deadline was checked: every timer period after the first (overrun periods
    /// included); each is either on time or a deadline miss.
    pub ticks: u64,
    /// Ticks whose setpoints arrived before the deadline.
    pub on_time: u64,
    /// Ticks whose setpoints did not arrive before the deadline.
    pub deadline_misses: u64,
    /// Ticks the actuators held for want of timely setpoints.
    pub held_ticks: u64,
    /// Ticks the setpoints themselves said hold.
    pub hold_commanded: u64,
    /// Setpoints that arrived after their deadline.
    pub late_setpoints: u64,
    /// Sequence gaps in the setpoints received.
    pub setpoint_gaps: u64,
    /// Timer periods that passed without a wake-up (overruns).
    pub overruns: u64,
    /// Wake-ups with at least one deadline miss (a held tick or overrun periods): a stall of
    /// N periods counts once, as a floor probe's late wake-up does.
    pub miss_events: u64,
    /// Frames swallowed by the dropped-frame fault.
    pub dropped_frames: u64,
    /// Physics ticks that failed (the pose is kept).
    pub physics_failures: u64,
    /// Ticks in safe hold (from the second deadline miss in a row).
    pub safe_hold_ticks: u64,
    /// Ticks in safe hold in which a leg still moved (must stay 0: no motion on stale data).
    pub moved_on_stale: u64,
    /// Ticks an actuator was stalled by an injected fault.
    pub stalled_ticks: u64,
}

impl Counters {
    /// Samples lost in transport: setpoint sequence gaps that injected drops and timer
    /// overruns (ticks that never had a frame) do not explain.
    pub fn lost_samples(&self) -> u64 {
        self.setpoint_gaps
            .saturating_sub(self.dropped_frames)
            .saturating_sub(self.overruns)
    }
}

/// The loop's measurements.
#[derive(Debug)]
pub struct Measurements {
    /// End to end: tick due -> its setpoints received here, ns.
    pub e2e: Histogram<u64>,
    /// The chain alone: the raw frame's publish -> its setpoints received here, ns (the
    /// end-to-end latency without the tick's own wake-up lateness).
    pub chain: Histogram<u64>,
    /// Per hop, in [`minslip_messages::HOPS`] order, ns.
    pub hops: [Histogram<u64>; 5],
    /// Timer wake-up lateness, ns.
    pub jitter: Histogram<u64>,
    /// Physics tick duration, ns.
    pub physics: Histogram<u64>,
}

impl Measurements {
    fn new() -> Result<Self, ServiceError> {
        Ok(Self {
            e2e: new_histogram()?,
            chain: new_histogram()?,
            hops: new_histograms()?,
            jitter: new_histogram()?,
            physics: new_histogram()?,
        })
    }
}

/// The emulator side of the loop, without transport: what to do with setpoints and ticks.
#[derive(Debug)]
pub struct Actuators {
    emu: Emulator,
    n: usize,
    deadline_ns: u64,
    last_published: Option<(u64, u64)>,
    pending: Option<Setpoints>,
    last_setpoint_seq: Option<u64>,
    misses_in_row: u32,
    /// Counters.
    pub counters: Counters,
    /// Histograms.
    pub measurements: Measurements,
    /// Peak internal force, N.
    pub internal_force_max_n: f64,
    /// The current window of the loop status (`minslip top`).
    pub window: LoopWindow,
}

impl Actuators {
    /// Builds the physics for `rig`.
    pub fn new(rig: &Rig) -> Result<Self, ServiceError> {
        let emu = Emulator::new(rig).map_err(|e| ServiceError::Setup(format!("emulator: {e}")))?;
        Ok(Self {
            n: rig.legs(),
            emu,
            deadline_ns: (rig.control_loop.deadline_us * 1e3) as u64,
            last_published: None,
            pending: None,
            last_setpoint_seq: None,
            misses_in_row: 0,
            counters: Counters::default(),
            measurements: Measurements::new()?,
            internal_force_max_n: 0.0,
            window: LoopWindow::new(0)?,
        })
    }

    /// The physics.
    pub fn emulator(&self) -> &Emulator {
        &self.emu
    }

    /// Whether the actuators are in safe hold (no timely setpoints for [`SAFE_HOLD_AFTER`]
    /// ticks or more).
    pub fn safe_holding(&self) -> bool {
        self.misses_in_row >= SAFE_HOLD_AFTER
    }

    /// The physics, mutable (fault hooks).
    pub fn emulator_mut(&mut self) -> &mut Emulator {
        &mut self.emu
    }

    /// Setpoints `sp` received at `now_ns`.
    pub fn on_setpoints(&mut self, sp: &Setpoints, now_ns: u64) {
        if let Some(last) = self.last_setpoint_seq
            && sp.seq > last + 1
        {
            self.counters.setpoint_gaps += sp.seq - last - 1;
        }
        self.last_setpoint_seq = Some(sp.seq);
        let m = &mut self.measurements;
        let w = &mut self.window;
        if sp.stamps.tick_ns > 0 && now_ns >= sp.stamps.tick_ns {
            let _ = m.e2e.record((now_ns - sp.stamps.tick_ns).max(1));
            let _ = w.e2e.record((now_ns - sp.stamps.tick_ns).max(1));
        }
        if sp.stamps.emulator_pub_ns > 0 && now_ns >= sp.stamps.emulator_pub_ns {
            let _ = m.chain.record((now_ns - sp.stamps.emulator_pub_ns).max(1));
        }
        w.record_hops(&mut m.hops, &sp.stamps, now_ns);
        match self.last_published {
            Some((seq, due)) if sp.seq == seq && now_ns <= due + self.deadline_ns => {
                self.pending = Some(*sp)
            }
            _ => self.counters.late_setpoints += 1,
        }
    }

    /// Tick `k` (due at `due_ns`, woken at `now_ns`, `expirations` timer periods since the
    /// last wake): applies setpoints or holds, runs the physics, and fills the frame to
    /// publish (`None` when the dropped-frame fault swallows it).
    pub fn on_tick(
        &mut self,
        k: u64,
        due_ns: u64,
        now_ns: u64,
        expirations: u64,
        clock: &impl Clock,
        out: &mut RawFrame,
    ) -> bool {
        let missed = expirations.saturating_sub(1);
        self.counters.overruns += missed;
        if self.last_published.is_some() {
            self.counters.ticks += expirations;
        } else {
            self.counters.ticks += missed;
        }
        let _ = self
            .measurements
            .jitter
            .record(now_ns.saturating_sub(due_ns).max(1));
        let mut held = false;
        if self.last_published.is_some() {
            match self.pending.take() {
                Some(sp) => {
                    self.counters.on_time += 1;
                    self.misses_in_row = 0;
                    if sp.valid != 0 && sp.n_legs as usize == self.n {
                        let mut buf = [0.0; MAX_LEGS];
                        buf[..self.n].copy_from_slice(&sp.length_m[..self.n]);
                        self.emu.set_setpoints(&buf);
                    } else {
                        self.counters.hold_commanded += 1;
                        self.emu.hold();
                    }
                }
                None => {
                    self.counters.deadline_misses += 1;
                    self.counters.held_ticks += 1;
                    self.misses_in_row += 1;
                    held = true;
                    if self.misses_in_row >= SAFE_HOLD_AFTER {
                        self.emu.hold();
                    }
                }
            }
        }
        // Overrun periods are ticks too: they had no setpoints in time.
        self.counters.deadline_misses += missed;
        self.counters.held_ticks += missed;
        if held || missed > 0 {
            self.counters.miss_events += 1;
        }
        let safe_hold = held && self.misses_in_row >= SAFE_HOLD_AFTER;
        let before = *self.emu.lengths();
        if self.emu.faults().stuck[..self.n].contains(&true) {
            self.counters.stalled_ticks += 1;
        }
        for _ in 0..expirations.max(1) {
            let t0 = clock.now_ns();
            if self.emu.tick().is_err() {
                self.counters.physics_failures += 1;
            }
            let _ = self
                .measurements
                .physics
                .record(clock.now_ns().saturating_sub(t0).max(1));
        }
        if safe_hold {
            self.counters.safe_hold_ticks += 1;
            if (0..self.n).any(|i| (self.emu.lengths()[i] - before[i]).abs() > 1e-12) {
                self.counters.moved_on_stale += 1;
            }
        }
        self.internal_force_max_n = self.internal_force_max_n.max(self.emu.internal_force_n());
        self.last_published = Some((k, due_ns));
        let Some(f) = self.emu.frame() else {
            self.counters.dropped_frames += 1;
            return false;
        };
        *out = RawFrame {
            seq: k,
            n_legs: self.n as u32,
            held: u8::from(held),
            ..RawFrame::default()
        };
        out.stamps.tick_ns = due_ns;
        for i in 0..self.n {
            out.length_m[i] = f.length_m[i];
            out.normal_force_n[i] = f.normal_force_n[i];
            out.contact[i] = u8::from(f.contact[i]);
        }
        out.pitch_rad = f.pitch_rad;
        out.roll_rad = f.roll_rad;
        true
    }

    /// Closes the status window at `now_ns` into `out`: the window's latency, the counters,
    /// attitude and leg lengths.
    pub fn loop_status(&mut self, now_ns: u64, out: &mut LoopStatus) {
        self.window.close(now_ns, out);
        let c = &self.counters;
        out.n_legs = self.n as u32;
        out.ticks = c.ticks;
        out.on_time = c.on_time;
        out.deadline_misses = c.deadline_misses;
        out.held_ticks = c.held_ticks;
        out.lost_samples = c.lost_samples();
        let a = self.emu.attitude();
        out.pitch_rad = a.pitch_rad;
        out.roll_rad = a.roll_rad;
        out.length_m[..self.n].copy_from_slice(&self.emu.lengths()[..self.n]);
    }

    /// Statistics for the launcher.
    pub fn stats(&self, ctx: &ServiceCtx) -> ServiceStats {
        let mut st = ServiceStats::new("actuator-emulator", ctx);
        let c = &self.counters;
        st.add_counters(&[
            ("ticks", c.ticks),
            ("on_time", c.on_time),
            ("deadline_misses", c.deadline_misses),
            ("held_ticks", c.held_ticks),
            ("hold_commanded", c.hold_commanded),
            ("late_setpoints", c.late_setpoints),
            ("setpoint_gaps", c.setpoint_gaps),
            ("lost_samples", c.lost_samples()),
            ("overruns", c.overruns),
            ("miss_events", c.miss_events),
            ("dropped_frames", c.dropped_frames),
            ("physics_failures", c.physics_failures),
            ("safe_hold_ticks", c.safe_hold_ticks),
            ("moved_on_stale", c.moved_on_stale),
            ("stalled_ticks", c.stalled_ticks),
        ]);
        let m = &self.measurements;
        st.add_loop_histograms(&m.e2e, &m.chain, &m.hops, &m.jitter);
        st.add_histogram("physics", &m.physics);
        let a = self.emu.attitude();
        st.values.insert("final_pitch_rad".into(), a.pitch_rad);
        st.values.insert("final_roll_rad".into(), a.roll_rad);
        st.values
            .insert("internal_force_n_max".into(), self.internal_force_max_n);
        st.values.insert(
            "duration_s".into(),
            self.emu.ticks() as f64 * self.emu.dt_s(),
        );
        st.arrays.insert(
            "slip_m".into(),
            (0..self.n)
                .map(|i| self.emu.contact(i).slip_net_m())
                .collect(),
        );
        st.arrays.insert(
            "slip_path_m".into(),
            (0..self.n)
                .map(|i| self.emu.contact(i).slip_path_m)
                .collect(),
        );
        st.arrays
            .insert("length_m".into(), self.emu.lengths()[..self.n].to_vec());
        st
    }
}

/// Runs the emulator service until stopped: waits for the launcher's START, then ticks.
pub fn run<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    rig: &Rig,
    ctx: &ServiceCtx,
) -> Result<ServiceStats, ServiceError> {
    let mut frames = t.publisher::<RawFrame>()?;
    let mut setpoints = t.subscriber::<Setpoints>()?;
    let mut control = t.subscriber::<Control>()?;
    let mut status = t.publisher::<LoopStatus>()?;
    let mut hb = Heartbeat::new(t, ctx.index)?;
    let mut faults = Injector::new(t.side_subscriber::<Fault>()?, ctx.index)?;
    let mut act = Actuators::new(rig)?;
    let os = |what| move |source| ServiceError::Os { what, source };
    let mut poller = Poller::new().map_err(os("epoll"))?;
    poller
        .add(setpoints.raw_fd(), SETPOINTS)
        .map_err(os("epoll add setpoints"))?;
    poller
        .add(control.raw_fd(), CONTROL)
        .map_err(os("epoll add control"))?;
    ctx.enter_loop();
    hb.ready(clock)?;
    let mut next_beat = clock.now_ns() + HEARTBEAT_NS;
    let mut timer: Option<TickTimer> = None;
    let mut k: u64 = 0;
    if ctx.autostart {
        // No launcher: the first tick is one period from now.
        let tt = TickTimer::from_index(clock.now_ns(), rig.control_loop.period_ns(), 1)
            .map_err(os("timerfd"))?;
        poller
            .add(tt.raw_fd(), TIMER)
            .map_err(os("epoll add timer"))?;
        timer = Some(tt);
        k = 1;
    }
    let mut frame = RawFrame::default();
    let period = rig.control_loop.period_ns();
    while !ctx.stopping() {
        let (mut tick, mut sp, mut ctl) = (false, false, false);
        poller
            .wait(5, |tok| match tok {
                TIMER => tick = true,
                SETPOINTS => sp = true,
                _ => ctl = true,
            })
            .map_err(os("epoll wait"))?;
        if ctl {
            control.drain_notifications()?;
        }
        // Read every control sample (the launcher re-sends START; an unread sample would keep
        // a socket transport's descriptor readable). The first START arms the tick: tick k is
        // due at START + k periods, also for a restarted emulator, which continues the
        // numbering from now.
        while let Some(c) = control.try_recv()? {
            if c.command == command::START && timer.is_none() {
                let now = clock.now_ns();
                let first = if now > c.at_ns {
                    (now - c.at_ns).div_ceil(period)
                } else {
                    0
                };
                let tt = TickTimer::from_index(c.at_ns, period, first).map_err(os("timerfd"))?;
                poller
                    .add(tt.raw_fd(), TIMER)
                    .map_err(os("epoll add timer"))?;
                timer = Some(tt);
                k = first;
            }
        }
        while let Some(f) = faults.poll()? {
            let leg = f.target as usize;
            let fx = act.emulator_mut().faults_mut();
            match f.kind {
                fault::STALL_ACTUATOR if leg < MAX_LEGS => fx.stuck[leg] = true,
                fault::UNSTALL if leg < MAX_LEGS => fx.stuck[leg] = false,
                fault::DROP_FRAMES => fx.drop_frames += f.count,
                fault::NAN_FIELD => {
                    fx.corrupt_frames += f.count;
                    fx.corrupt_field = f.target;
                }
                _ => {}
            }
        }
        if sp {
            setpoints.drain_notifications()?;
            while setpoints
                .recv_with(|s| act.on_setpoints(s, clock.now_ns()))?
                .is_some()
            {}
        }
        if tick && let Some(tt) = &timer {
            let exp = tt.wait().map_err(os("timerfd read"))?;
            let now = clock.now_ns();
            let kk = k + exp.saturating_sub(1);
            if act.on_tick(kk, tt.due_ns(kk), now, exp, clock, &mut frame) {
                frames.publish_with(|f| {
                    *f = frame;
                    f.stamps.emulator_pub_ns = clock.now_ns();
                })?;
            }
            k = kk + 1;
        }
        let now = clock.now_ns();
        if now >= next_beat {
            hb.beat(clock, state::RUNNING, act.counters.ticks, k)?;
            next_beat = now + HEARTBEAT_NS;
        }
        if act.window.due(now) {
            status.publish_with(|s| act.loop_status(now, s))?;
        }
    }
    Ok(act.stats(ctx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use minslip_transport::ManualClock;

    #[test]
    fn deadline_accounting_and_safe_hold() {
        let rig = Rig::default_rig().unwrap_or_else(|e| panic!("{e}"));
        let mut act = Actuators::new(&rig).unwrap_or_else(|e| panic!("{e}"));
        let clock = ManualClock::new(0);
        let mut frame = RawFrame::default();
        let ms = 1_000_000;
        // Tick 0: nothing to check yet.
        assert!(act.on_tick(0, ms, ms + 20_000, 1, &clock, &mut frame));
        assert_eq!(
            (frame.seq, frame.stamps.tick_ns, act.counters.ticks),
            (0, ms, 0)
        );
        // Setpoints for tick 0 arrive in time: applied at tick 1.
        let mut sp = Setpoints {
            seq: 0,
            n_legs: 8,
            valid: 1,
            ..Default::default()
        };
        sp.stamps.tick_ns = ms;
        sp.stamps.emulator_pub_ns = ms + 25_000;
        for i in 0..8 {
            sp.length_m[i] = rig.initial.lengths_m[i] + 0.01;
        }
        act.on_setpoints(&sp, ms + 90_000);
        assert!(act.on_tick(1, 2 * ms, 2 * ms + 10_000, 1, &clock, &mut frame));
        assert_eq!((act.counters.on_time, act.counters.deadline_misses), (1, 0));
        assert_eq!(act.measurements.e2e.len(), 1);
        assert!(
            act.measurements
                .e2e
                .equivalent(act.measurements.e2e.max(), 90_000)
        );
        // No setpoints for tick 1: a miss, the last setpoints kept (the legs still move).
        let before = *act.emulator().lengths();
        assert!(act.on_tick(2, 3 * ms, 3 * ms + 10_000, 1, &clock, &mut frame));
        assert_eq!(
            (
                act.counters.deadline_misses,
                act.counters.held_ticks,
                frame.held
            ),
            (1, 1, 1)
        );
        assert!(act.emulator().lengths()[0] > before[0]);
        // Second miss in a row: safe hold, nothing moves.
        act.on_tick(3, 4 * ms, 4 * ms + 10_000, 1, &clock, &mut frame);
        assert_eq!(
            (act.counters.safe_hold_ticks, act.counters.moved_on_stale),
            (1, 0)
        );
        // Late setpoints (for tick 0, long after their deadline) are counted, not applied.
        act.on_setpoints(&sp, 5 * ms);
        assert_eq!(act.counters.late_setpoints, 1);
        // An overrun: the timer fired 3 periods at once: 2 more missed ticks.
        act.on_tick(6, 7 * ms, 7 * ms + 10_000, 3, &clock, &mut frame);
        assert_eq!(act.counters.overruns, 2);
        // Misses so far: ticks 2 and 3, then 3 at once in one late wake-up: 5 misses, 3 events.
        assert_eq!(
            (act.counters.deadline_misses, act.counters.miss_events),
            (5, 3)
        );
        assert_eq!(
            act.counters.ticks,
            act.counters.on_time + act.counters.deadline_misses
        );
        // "Hold" setpoints hold the current lengths.
        let hold = Setpoints {
            seq: 6,
            n_legs: 8,
            valid: 0,
            ..Default::default()
        };
        act.on_setpoints(&hold, 7 * ms + 200_000);
        act.on_tick(7, 8 * ms, 8 * ms + 10_000, 1, &clock, &mut frame);
        assert_eq!(act.counters.hold_commanded, 1);
    }
}
