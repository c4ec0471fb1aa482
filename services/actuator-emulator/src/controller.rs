//! `minslip emulate-hardware`: the walker physics behind the hardware UDP protocol
//! ([`minslip_hwproto`]), so the hardware bridge is tested end to end over real sockets.
//!
//! It behaves as the walker's controllers would: it waits for the bridge's hello, then ticks
//! on its own absolute timer (the controllers own the tick), sends a sensor frame each tick to
//! the address the bridge last spoke from, and applies setpoint frames with the emulator's
//! deadline and safe-hold rules ([`crate::Actuators`], the same code): setpoints for tick k
//! count only if they arrive before tick k+1; otherwise the last setpoints are kept once, then
//! the legs hold their current lengths. Malformed frames are counted by reason and ignored.

use crate::{Actuators, EmulatorBeat, Wake};
use minslip_hwproto::{self as hw, Frame, SensorFrame, flags};
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::seq::{SeqClass, SeqTracker};
use minslip_messages::setpoints::Setpoints;
use minslip_node::counters::Counted;
use minslip_node::stats::Allocs;
use minslip_node::{ActuatorLogic, Detail, LoopAccounting, ServiceCtx, ServiceError, ServiceStats};
use minslip_rig::Rig;
use minslip_transport::Clock;
use minslip_transport::poll::Poller;
use minslip_transport::timer::TickTimer;
use minslip_transport::udp;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;

const SOCKET: u64 = 0;
const TIMER: u64 = 1;

minslip_node::counters! {
    /// What the emulated controllers (`emulate-hardware`) count on the wire.
    pub struct WireCounters {
        /// Sensor frames sent.
        frames_sent,
        /// Setpoint frames received (well-formed).
        setpoint_frames,
        /// Hellos received.
        hellos,
        /// Setpoint frames lost on the way (sequence gaps).
        setpoint_frames_lost,
        /// Setpoint frames that repeated one already received.
        setpoint_duplicates,
        /// Setpoint frames older than the last one.
        setpoint_reordered,
        /// Setpoint frame counters that jumped.
        setpoint_jumps,
        /// Well-formed frames with the wrong leg count.
        wrong_legs,
        /// Sends that failed (peer unreachable).
        send_errors,
    }
}

/// The emulated controllers: the physics with its deadline rules, and the wire side.
#[derive(Debug)]
pub struct Controller {
    act: Actuators,
    n: usize,
    /// Wire counters.
    pub wire: WireCounters,
    /// Datagrams refused, per reason, in `DecodeError::NAMES` order (`refused_<reason>`).
    pub refused: [u64; hw::DecodeError::COUNT],
    seq: u32,
    setpoint_seq: SeqTracker,
    /// (tick, due, sent) of the last sensor frame sent.
    last_sent: Option<(u64, u64, u64)>,
    /// (tick, due -> setpoints received, due -> frame sent) of the last setpoints applied.
    answer: Option<(u64, u64, u64)>,
}

impl Controller {
    /// Controllers for `rig`.
    pub fn new(rig: &Rig) -> Result<Self, ServiceError> {
        Ok(Self {
            act: Actuators::new(rig)?,
            n: rig.legs(),
            wire: WireCounters::default(),
            refused: [0; hw::DecodeError::COUNT],
            seq: 0,
            setpoint_seq: SeqTracker::default(),
            last_sent: None,
            answer: None,
        })
    }

    /// The physics and its deadline accounting.
    pub fn actuators(&self) -> &Actuators {
        &self.act
    }

    /// One datagram `b` received at `now_ns` on a tick timer `timer` (None: not started).
    /// Returns true when it came from the bridge (so its source is where frames go).
    pub fn on_datagram(&mut self, b: &[u8], now_ns: u64, timer: Option<&TickTimer>) -> bool {
        let f = match hw::decode(b) {
            Ok(f) => f,
            Err(e) => {
                self.refused[e.index()] += 1;
                return false;
            }
        };
        match f {
            Frame::Hello(_) => {
                self.wire.hellos += 1;
                true
            }
            Frame::Setpoint(s) => {
                if s.n_legs as usize != self.n {
                    self.wire.wrong_legs += 1;
                    return false;
                }
                self.wire.setpoint_frames += 1;
                let w = &mut self.wire;
                match self.setpoint_seq.observe_wrapping(s.seq) {
                    SeqClass::Gap(n) => w.setpoint_frames_lost += n,
                    SeqClass::Duplicate => w.setpoint_duplicates += 1,
                    SeqClass::Reordered => w.setpoint_reordered += 1,
                    SeqClass::Jump => w.setpoint_jumps += 1,
                    SeqClass::First | SeqClass::Next => {}
                }
                let Some(t) = timer else { return true };
                let mut sp = Setpoints {
                    n_legs: self.n as u32,
                    valid: u8::from(s.flags & flags::MOVE != 0),
                    ..Setpoints::default()
                };
                sp.env.seq = s.tick;
                sp.length_m[..self.n].copy_from_slice(&s.length_m[..self.n]);
                if s.flags & flags::DRIVE != 0 {
                    sp.has_drive = 1;
                    sp.drive_m = s.drive_m;
                }
                let due = t.due_ns(s.tick);
                sp.env.stamps.tick_ns = due;
                let late_before = self.act.acc.counters.late_setpoints;
                if let Some((tick, _, sent)) = self.last_sent
                    && tick == s.tick
                {
                    sp.env.stamps.emulator_pub_ns = sent;
                    self.act.on_setpoints(&sp, now_ns);
                    if self.act.acc.counters.late_setpoints == late_before && self.act.answered() {
                        self.answer =
                            Some((s.tick, now_ns.saturating_sub(due), sent.saturating_sub(due)));
                    }
                } else {
                    // For an older tick: counted late by the same rule, never applied.
                    self.act.on_setpoints(&sp, now_ns);
                }
                true
            }
            Frame::Sensor(_) => {
                self.refused[hw::DecodeError::BadKind { got: 1 }.index()] += 1;
                false
            }
        }
    }

    /// Tick `wake.k`: runs the physics and writes the sensor frame into `buf`; returns its length (0: no frame, the
    /// dropped-frame fault).
    pub fn on_tick(
        &mut self,
        wake: Wake,
        clock: &impl Clock,
        buf: &mut [u8; hw::MAX_FRAME],
    ) -> usize {
        let mut raw = RawFrame::default();
        if !self.act.on_tick(wake, clock, &mut raw) {
            return 0;
        }
        let mut f = SensorFrame {
            seq: self.seq,
            flags: if raw.held != 0 { flags::HELD } else { 0 },
            n_legs: self.n as u8,
            tick: wake.k,
            sample_ns: wake.now_ns,
            answered_tick: hw::NONE,
            pitch_rad: raw.pitch_rad,
            roll_rad: raw.roll_rad,
            ..SensorFrame::default()
        };
        if self.act.safe_holding() {
            f.flags |= flags::SAFE_HOLD;
        }
        if raw.has_drive != 0 {
            f.flags |= flags::DRIVE;
            f.drive_m = raw.drive_m;
        }
        if let Some((tick, e2e, tx)) = self.answer {
            f.answered_tick = tick;
            f.answer_e2e_ns = e2e;
            f.answer_tx_ns = tx;
        }
        for i in 0..self.n {
            f.length_m[i] = raw.length_m[i];
            f.normal_force_n[i] = raw.normal_force_n[i];
            if raw.contact[i] != 0 {
                f.contact_mask |= 1 << i;
            }
        }
        self.seq = self.seq.wrapping_add(1);
        f.encode(buf)
    }

    /// The frame of tick `k` (due `due_ns`) left at `sent_ns`.
    pub fn sent(&mut self, k: u64, due_ns: u64, sent_ns: u64) {
        self.wire.frames_sent += 1;
        self.last_sent = Some((k, due_ns, sent_ns));
    }
}

impl ActuatorLogic for Controller {
    type Counters = (EmulatorBeat, WireCounters);

    fn accounting(&mut self) -> &mut LoopAccounting {
        &mut self.act.acc
    }

    fn counters(&self) -> Self::Counters {
        (self.act.beat(), self.wire)
    }

    fn loop_status(&mut self, now_ns: u64, out: &mut LoopStatus) {
        self.act.loop_status(now_ns, out);
    }

    /// Statistics: the emulator's, plus the wire counters (and one per refusal reason).
    fn stats(&self, ctx: &ServiceCtx, allocs: Allocs) -> ServiceStats {
        let refused = hw::DecodeError::NAMES
            .iter()
            .zip(self.refused)
            .map(|(name, n)| (format!("refused_{name}"), n));
        let counters = Counted::of(&self.counters()).with(refused);
        let a = self.act.actuator_stats();
        ServiceStats::new(ctx, allocs, counters, Detail::Actuator(Box::new(a)))
    }
}

/// Serves the UDP protocol on `listen` until `ctx.stop` is set; returns the statistics.
pub fn serve<C: Clock>(
    rig: &Rig,
    listen: SocketAddr,
    clock: &C,
    ctx: &ServiceCtx,
    mut on_bound: impl FnMut(SocketAddr),
) -> Result<ServiceStats, ServiceError> {
    let os = |what| move |cause| ServiceError::Os { what, cause };
    let sock = UdpSocket::bind(listen).map_err(os("udp bind"))?;
    sock.set_nonblocking(true).map_err(os("udp nonblocking"))?;
    on_bound(sock.local_addr().map_err(os("udp local address"))?);
    let mut c = Controller::new(rig)?;
    let mut poller = Poller::new().map_err(os("epoll"))?;
    poller
        .add(sock.as_raw_fd(), SOCKET)
        .map_err(os("epoll add socket"))?;
    let period = rig.deploy.control_loop.period_ns();
    let mut timer: Option<TickTimer> = None;
    let mut peer: Option<SocketAddr> = None;
    let mut k = 0u64;
    let mut rx = [0u8; 2048];
    let mut tx = [0u8; hw::MAX_FRAME];
    while !ctx.stopping() {
        let (mut tick, mut net) = (false, false);
        poller
            .wait(5, |t| match t {
                TIMER => tick = true,
                _ => net = true,
            })
            .map_err(os("epoll wait"))?;
        if net {
            udp::drain(
                &sock,
                &mut rx,
                |d, from| {
                    if !c.on_datagram(d, clock.now_ns(), timer.as_ref()) {
                        return Ok(());
                    }
                    peer = Some(from);
                    if timer.is_none() {
                        // The bridge is here: start ticking one period from now.
                        let tt = TickTimer::from_index(clock.now_ns(), period, 1)
                            .map_err(os("timerfd"))?;
                        poller
                            .add(tt.raw_fd(), TIMER)
                            .map_err(os("epoll add timer"))?;
                        timer = Some(tt);
                        k = 1;
                    }
                    Ok(())
                },
                os("udp recv"),
            )?;
        }
        if tick && let Some(tt) = &timer {
            let exp = tt.wait().map_err(os("timerfd read"))?;
            let now = clock.now_ns();
            let kk = k + exp.saturating_sub(1);
            let due = tt.due_ns(kk);
            let len = c.on_tick(Wake::new(kk, due, now, exp), clock, &mut tx);
            if len > 0
                && let Some(p) = peer
            {
                // Stamped before the send: the bridge may read the frame before send_to
                // returns here.
                let sent = clock.now_ns();
                match sock.send_to(&tx[..len], p) {
                    Ok(_) => c.sent(kk, due, sent),
                    Err(_) => c.wire.send_errors += 1,
                }
            }
            k = kk + 1;
            Allocs::warm(c.act.acc.counters.ticks);
        }
    }
    Ok(minslip_node::actuator::finish(clock.now_ns(), ctx, &mut c))
}
