//! Hardware bridge: the sixth service, which takes the actuator emulator's place in the loop
//! when the rig's `[hardware] backend = "hardware"`. It speaks the UDP frame protocol of
//! [`minslip_hwproto`] to the walker's motor/sensor controllers.
//!
//! - Sensor frames in: checked (magic, version, length, checksum, leg count; sequence gaps
//!   counted as lost), then published on the loop as raw frames. The frame's arrival is the
//!   onboard loop's origin (`stamps.tick_ns`): the controllers own the tick.
//! - Setpoints out: the trajectory's setpoints for the latest frame, within the deadline
//!   after its arrival, go out as a setpoint frame; late or stale setpoints are counted and
//!   never sent, so the controllers hold (their safe-hold rule is the emulator's: the last
//!   setpoints once, then the current lengths). Setpoints that say hold go out as hold.
//! - Link: no sensor frame for `link_timeout_ms` and the link is down (counted); the bridge
//!   sends nothing but hellos, every `hello_interval_ms`, until frames come again.
//! - Measured: the controllers' own end to end (tick due -> setpoints received, echoed in
//!   their frames), the round trip on the wire (that minus the controllers' send lateness and
//!   the bridge's residence), the onboard chain (frame in -> setpoints back at the bridge)
//!   and the five iceoryx2 hops.

use hdrhistogram::Histogram;
use minslip_hwproto::{self as hw, Frame, HelloFrame, SetpointFrame, flags};
use minslip_messages::loop_status::LoopStatus;
use minslip_messages::raw_frame::RawFrame;
use minslip_messages::setpoints::Setpoints;
use minslip_messages::status::state;
use minslip_rig::Rig;
use minslip_transport::poll::Poller;
use minslip_transport::service::{
    HEARTBEAT_NS, Heartbeat, LoopWindow, ServiceCtx, ServiceError, ServiceStats, WAIT, drain_udp,
    new_histogram, new_histograms,
};
use minslip_transport::{Clock, Publish, Subscribe, Transport};
use std::net::UdpSocket;
use std::os::fd::AsRawFd;

const SOCKET: u64 = 0;
const SETPOINTS: u64 = 1;
/// Residence times kept for matching the controllers' echoes (ticks).
const RING: usize = 64;

/// The bridge's accounting.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Sensor frames whose deadline was checked (every frame after the first).
    pub ticks: u64,
    /// Frames answered with setpoints within the deadline.
    pub on_time: u64,
    /// Frames not answered within the deadline.
    pub deadline_misses: u64,
    /// Frames in which the controllers said they held.
    pub held_ticks: u64,
    /// Frames in which the controllers said they were in safe hold.
    pub safe_hold_ticks: u64,
    /// Setpoints that came after their deadline or for an older frame (not sent).
    pub late_setpoints: u64,
    /// Setpoints that said hold (sent as hold).
    pub hold_commanded: u64,
    /// Sensor frames lost on the wire (sequence gaps).
    pub lost_frames: u64,
    /// Sensor frames received and published.
    pub frames: u64,
    /// Setpoint frames sent.
    pub setpoint_frames: u64,
    /// Hellos sent.
    pub hellos: u64,
    /// Times the link went down (no frame for the link timeout).
    pub link_losses: u64,
    /// Datagrams refused (bad magic, version, kind, length or checksum).
    pub refused: u64,
    /// Well-formed frames refused: wrong leg count, or not a sensor frame.
    pub unexpected: u64,
    /// Sends that failed.
    pub send_errors: u64,
}

/// The bridge's histograms, ns.
#[derive(Debug)]
pub struct Measurements {
    /// The controllers' end to end: tick due -> setpoints received (their clock).
    pub e2e: Histogram<u64>,
    /// Onboard: sensor frame in -> setpoints back at the bridge.
    pub chain: Histogram<u64>,
    /// The iceoryx2 hops, in [`minslip_messages::HOPS`] order.
    pub hops: [Histogram<u64>; 5],
    /// Round trip on the wire: setpoints out -> in at the controllers, plus the frame's way.
    pub udp: Histogram<u64>,
    /// Frame arrival jitter: |interval - period|.
    pub jitter: Histogram<u64>,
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
    /// (tick, arrival) of the latest sensor frame, and whether it was answered in time.
    latest: Option<(u64, u64, bool)>,
    last_seq: Option<u32>,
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
    /// Counters.
    pub counters: Counters,
    /// Histograms.
    pub measurements: Measurements,
    /// The current window of the loop status (`minslip top`).
    pub window: LoopWindow,
}

impl Bridge {
    /// A bridge for `rig`, `session` distinguishing this start from the last.
    pub fn new(rig: &Rig, session: u64) -> Result<Self, ServiceError> {
        let h = &rig.hardware;
        Ok(Self {
            n: rig.legs(),
            period_ns: rig.control_loop.period_ns(),
            deadline_ns: (rig.control_loop.deadline_us * 1e3) as u64,
            link_timeout_ns: (h.link_timeout_ms * 1e6) as u64,
            hello_ns: (h.hello_interval_ms * 1e6) as u64,
            session,
            latest: None,
            last_seq: None,
            last_echo: hw::NONE,
            residence: [(hw::NONE, 0); RING],
            tx_seq: 0,
            hello_seq: 0,
            next_hello: 0,
            link_up: false,
            attitude_rad: (f64::NAN, f64::NAN),
            length_m: [f64::NAN; hw::MAX_LEGS],
            counters: Counters::default(),
            measurements: Measurements {
                e2e: new_histogram()?,
                chain: new_histogram()?,
                hops: new_histograms()?,
                udp: new_histogram()?,
                jitter: new_histogram()?,
            },
            window: LoopWindow::new(session)?,
        })
    }

    /// Whether sensor frames are coming.
    pub fn link_up(&self) -> bool {
        self.link_up
    }

    /// A datagram `b` arrived at `now_ns`; fills `out` and returns true when it is a sensor
    /// frame to publish.
    pub fn on_datagram(&mut self, b: &[u8], now_ns: u64, out: &mut RawFrame) -> bool {
        let f = match hw::decode(b) {
            Ok(Frame::Sensor(f)) => f,
            Ok(_) => {
                self.counters.unexpected += 1;
                return false;
            }
            Err(_) => {
                self.counters.refused += 1;
                return false;
            }
        };
        if f.n_legs as usize != self.n {
            self.counters.unexpected += 1;
            return false;
        }
        let c = &mut self.counters;
        if let Some(last) = self.last_seq {
            c.lost_frames += u64::from(hw::lost_between(last, f.seq));
        }
        self.last_seq = Some(f.seq);
        if let Some((_, at, answered)) = self.latest {
            c.ticks += 1;
            if answered {
                c.on_time += 1;
            } else {
                c.deadline_misses += 1;
            }
            let interval = now_ns.saturating_sub(at);
            let _ = self
                .measurements
                .jitter
                .record(interval.abs_diff(self.period_ns).max(1));
        }
        c.frames += 1;
        c.held_ticks += u64::from(f.flags & flags::HELD != 0);
        c.safe_hold_ticks += u64::from(f.flags & flags::SAFE_HOLD != 0);
        self.latest = Some((f.tick, now_ns, false));
        self.link_up = true;
        // The controllers' echo of a tick answered: their end to end, and the wire's share.
        if f.answered_tick != hw::NONE && f.answered_tick != self.last_echo {
            self.last_echo = f.answered_tick;
            let m = &mut self.measurements;
            let _ = m.e2e.record(f.answer_e2e_ns.max(1));
            let _ = self.window.e2e.record(f.answer_e2e_ns.max(1));
            let (tick, res) = self.residence[(f.answered_tick % RING as u64) as usize];
            if tick == f.answered_tick
                && let Some(wire) = f
                    .answer_e2e_ns
                    .checked_sub(f.answer_tx_ns)
                    .and_then(|v| v.checked_sub(res))
            {
                let _ = m.udp.record(wire.max(1));
                let _ = self.window.hops[5].record(wire.max(1));
            }
        }
        *out = RawFrame {
            seq: f.tick,
            n_legs: self.n as u32,
            held: u8::from(f.flags & flags::HELD != 0),
            pitch_rad: f.pitch_rad,
            roll_rad: f.roll_rad,
            ..RawFrame::default()
        };
        out.stamps.tick_ns = now_ns;
        for i in 0..self.n {
            out.length_m[i] = f.length_m[i];
            out.normal_force_n[i] = f.normal_force_n[i];
            out.contact[i] = u8::from(f.contact_mask & (1 << i) != 0);
        }
        self.attitude_rad = (f.pitch_rad, f.roll_rad);
        self.length_m = f.length_m;
        true
    }

    /// Setpoints `sp` arrived at `now_ns`; returns the frame to send, if they are for the
    /// latest sensor frame and within its deadline.
    pub fn on_setpoints(&mut self, sp: &Setpoints, now_ns: u64) -> Option<SetpointFrame> {
        let m = &mut self.measurements;
        if sp.stamps.tick_ns > 0 && now_ns >= sp.stamps.tick_ns {
            let _ = m.chain.record((now_ns - sp.stamps.tick_ns).max(1));
        }
        let w = &mut self.window;
        w.record_hops(&mut m.hops, &sp.stamps, now_ns);
        match &mut self.latest {
            Some((tick, at, answered))
                if sp.seq == *tick && !*answered && now_ns <= *at + self.deadline_ns =>
            {
                *answered = true;
                let move_ = sp.valid != 0 && sp.n_legs as usize == self.n;
                if !move_ {
                    self.counters.hold_commanded += 1;
                }
                let mut f = SetpointFrame {
                    seq: self.tx_seq,
                    flags: if move_ { flags::MOVE } else { 0 },
                    n_legs: self.n as u8,
                    tick: *tick,
                    residence_ns: now_ns - *at,
                    ..SetpointFrame::default()
                };
                if move_ {
                    f.length_m[..self.n].copy_from_slice(&sp.length_m[..self.n]);
                }
                self.tx_seq = self.tx_seq.wrapping_add(1);
                self.residence[(*tick % RING as u64) as usize] = (*tick, f.residence_ns);
                Some(f)
            }
            _ => {
                self.counters.late_setpoints += 1;
                None
            }
        }
    }

    /// Link supervision at `now_ns`: returns a hello to send while the link is down.
    pub fn on_idle(&mut self, now_ns: u64) -> Option<HelloFrame> {
        if self.link_up
            && let Some((_, at, _)) = self.latest
            && now_ns.saturating_sub(at) > self.link_timeout_ns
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
        self.window.close(now_ns, out);
        let c = &self.counters;
        out.n_legs = self.n as u32;
        out.backend = 1;
        out.ticks = c.ticks;
        out.on_time = c.on_time;
        out.deadline_misses = c.deadline_misses;
        out.held_ticks = c.held_ticks;
        out.lost_samples = c.lost_frames;
        (out.pitch_rad, out.roll_rad) = self.attitude_rad;
        out.length_m[..self.n].copy_from_slice(&self.length_m[..self.n]);
    }

    /// Statistics for the launcher (the keys the emulator's report uses, plus the wire's).
    pub fn stats(&self, ctx: &ServiceCtx) -> ServiceStats {
        let mut st = ServiceStats::new(minslip_rig::HARDWARE_BRIDGE, ctx);
        let c = &self.counters;
        st.add_counters(&[
            ("ticks", c.ticks),
            ("on_time", c.on_time),
            ("deadline_misses", c.deadline_misses),
            // One frame per tick on the wire: every miss is its own event.
            ("miss_events", c.deadline_misses),
            ("held_ticks", c.held_ticks),
            ("safe_hold_ticks", c.safe_hold_ticks),
            ("late_setpoints", c.late_setpoints),
            ("hold_commanded", c.hold_commanded),
            ("lost_samples", c.lost_frames),
            ("frames", c.frames),
            ("setpoint_frames", c.setpoint_frames),
            ("hellos", c.hellos),
            ("link_losses", c.link_losses),
            ("refused", c.refused),
            ("unexpected", c.unexpected),
            ("send_errors", c.send_errors),
        ]);
        let m = &self.measurements;
        st.add_loop_histograms(&m.e2e, &m.chain, &m.hops, &m.jitter);
        st.add_histogram("hop.udp", &m.udp);
        st.values
            .insert("final_pitch_rad".into(), self.attitude_rad.0);
        st.values
            .insert("final_roll_rad".into(), self.attitude_rad.1);
        st.arrays
            .insert("length_m".into(), self.length_m[..self.n].to_vec());
        st
    }
}

/// Runs the bridge until stopped.
pub fn run<T: Transport, C: Clock>(
    t: &T,
    clock: &C,
    rig: &Rig,
    ctx: &ServiceCtx,
) -> Result<ServiceStats, ServiceError> {
    let os = |what| move |source| ServiceError::Os { what, source };
    let controller = rig.hardware.controller.ok_or_else(|| {
        ServiceError::Setup("the rig names no [hardware] controller address".into())
    })?;
    let sock = UdpSocket::bind(rig.hardware.bind).map_err(os("udp bind"))?;
    sock.set_nonblocking(true).map_err(os("udp nonblocking"))?;
    let mut frames = t.publisher::<RawFrame>()?;
    let mut setpoints = t.subscriber::<Setpoints>()?;
    let mut status = t.publisher::<LoopStatus>()?;
    let mut hb = Heartbeat::new(t, ctx.index)?;
    let mut b = Bridge::new(rig, clock.now_ns())?;
    let mut poller = Poller::new().map_err(os("epoll"))?;
    poller
        .add(sock.as_raw_fd(), SOCKET)
        .map_err(os("epoll add socket"))?;
    poller
        .add(setpoints.raw_fd(), SETPOINTS)
        .map_err(os("epoll add setpoints"))?;
    ctx.enter_loop();
    hb.ready(clock)?;
    let mut next_beat = clock.now_ns() + HEARTBEAT_NS;
    let mut rx = [0u8; 2048];
    let mut tx = [0u8; hw::MAX_FRAME];
    let mut frame = RawFrame::default();
    let mut last_tick = 0;
    while !ctx.stopping() {
        let (mut net, mut sp) = (false, false);
        poller
            .wait(WAIT.as_millis() as i32, |tok| match tok {
                SOCKET => net = true,
                _ => sp = true,
            })
            .map_err(os("epoll wait"))?;
        if net {
            drain_udp(&sock, &mut rx, |d, _| {
                if b.on_datagram(d, clock.now_ns(), &mut frame) {
                    last_tick = frame.seq;
                    frames.publish_with(|f| {
                        *f = frame;
                        f.stamps.emulator_pub_ns = clock.now_ns();
                    })?;
                }
                Ok(())
            })?;
        }
        if sp {
            setpoints.drain_notifications()?;
            let mut out = None;
            while setpoints
                .recv_with(|s| {
                    if let Some(f) = b.on_setpoints(s, clock.now_ns()) {
                        out = Some(f);
                    }
                })?
                .is_some()
            {
                if let Some(f) = out.take() {
                    let len = f.encode(&mut tx);
                    match sock.send_to(&tx[..len], controller) {
                        Ok(_) => b.counters.setpoint_frames += 1,
                        Err(_) => b.counters.send_errors += 1,
                    }
                }
            }
        }
        let now = clock.now_ns();
        if let Some(h) = b.on_idle(now) {
            let len = h.encode(&mut tx);
            if sock.send_to(&tx[..len], controller).is_err() {
                b.counters.send_errors += 1;
            }
        }
        if now >= next_beat {
            let st = if b.link_up() {
                state::RUNNING
            } else {
                state::READY
            };
            hb.beat(clock, st, b.counters.frames, last_tick)?;
            next_beat = now + HEARTBEAT_NS;
        }
        if b.window.due(now) {
            status.publish_with(|s| b.loop_status(now, s))?;
        }
    }
    Ok(b.stats(ctx))
}

#[cfg(test)]
mod tests {
    use super::*;
    use minslip_hwproto::SensorFrame;

    fn rig() -> Rig {
        let text = format!(
            "{}\n[hardware]\nbackend = \"hardware\"\ncontroller = \"127.0.0.1:9\"\n",
            minslip_rig::EMBEDDED[0].2
        );
        Rig::parse(&text, std::path::Path::new("hw.toml")).unwrap_or_else(|e| panic!("{e}"))
    }

    fn sensor(b: &Bridge, seq: u32, tick: u64) -> Vec<u8> {
        let mut f = SensorFrame {
            seq,
            n_legs: b.n as u8,
            tick,
            answered_tick: hw::NONE,
            pitch_rad: 0.01,
            contact_mask: 0b11,
            ..SensorFrame::default()
        };
        f.length_m[0] = 0.7;
        let mut buf = [0; hw::MAX_FRAME];
        let n = f.encode(&mut buf);
        buf[..n].to_vec()
    }

    #[test]
    fn frames_in_setpoints_out_deadline_and_link() {
        let rig = rig();
        let mut b = Bridge::new(&rig, 1).unwrap_or_else(|e| panic!("{e}"));
        let ms = 1_000_000;
        let mut raw = RawFrame::default();
        // Before any frame: hellos, one per interval.
        assert!(b.on_idle(0).is_some());
        assert!(b.on_idle(50 * ms).is_none());
        assert!(b.on_idle(100 * ms).is_some());
        // A frame: published with its arrival as the origin.
        let f0 = sensor(&b, 0, 10);
        assert!(b.on_datagram(&f0, 200 * ms, &mut raw));
        assert_eq!(
            (raw.seq, raw.stamps.tick_ns, raw.contact[1], raw.contact[2]),
            (10, 200 * ms, 1, 0)
        );
        assert!(b.link_up() && b.on_idle(200 * ms).is_none());
        // Its setpoints in time: sent, with the residence.
        let mut sp = Setpoints {
            seq: 10,
            n_legs: b.n as u32,
            valid: 1,
            ..Setpoints::default()
        };
        sp.length_m[0] = 0.71;
        let out = b.on_setpoints(&sp, 200 * ms + 300_000);
        let out = out.unwrap_or_else(|| panic!("setpoints not sent"));
        assert_eq!(
            (out.tick, out.residence_ns, out.flags, out.length_m[0]),
            (10, 300_000, flags::MOVE, 0.71)
        );
        // A second copy for the same frame is not sent again.
        assert!(b.on_setpoints(&sp, 200 * ms + 400_000).is_none());
        // Next frame (one lost on the wire); the first was answered in time.
        assert!(b.on_datagram(&sensor(&b, 2, 12), 202 * ms, &mut raw));
        assert_eq!((b.counters.on_time, b.counters.lost_frames), (1, 1));
        // Its setpoints come after the deadline: not sent; the frame counts as a miss.
        sp.seq = 12;
        assert!(b.on_setpoints(&sp, 204 * ms).is_none());
        assert!(b.on_datagram(&sensor(&b, 3, 13), 205 * ms, &mut raw));
        assert_eq!(
            (b.counters.deadline_misses, b.counters.late_setpoints),
            (1, 2)
        );
        // Hold setpoints go out as hold, without lengths.
        sp.seq = 13;
        sp.valid = 0;
        let out = b
            .on_setpoints(&sp, 205 * ms + 1000)
            .unwrap_or_else(|| panic!("no hold"));
        assert_eq!((out.flags, out.length_m[0]), (0, 0.0));
        // Garbage and wrong-kind frames are refused and counted.
        let mut bad = sensor(&b, 4, 14);
        bad[30] ^= 1;
        assert!(!b.on_datagram(&bad, 206 * ms, &mut raw));
        let mut buf = [0; hw::MAX_FRAME];
        let n = HelloFrame {
            n_legs: b.n as u8,
            ..HelloFrame::default()
        }
        .encode(&mut buf);
        assert!(!b.on_datagram(&buf[..n], 206 * ms, &mut raw));
        assert_eq!((b.counters.refused, b.counters.unexpected), (1, 1));
        // Silence past the link timeout: the link is down, hellos again.
        assert!(b.on_idle(205 * ms + 21 * ms).is_some());
        assert_eq!(b.counters.link_losses, 1);
        assert!(!b.link_up());
    }

    #[test]
    fn the_wire_round_trip_comes_from_the_echo() {
        let rig = rig();
        let mut b = Bridge::new(&rig, 1).unwrap_or_else(|e| panic!("{e}"));
        let mut raw = RawFrame::default();
        assert!(b.on_datagram(&sensor(&b, 0, 5), 1_000_000, &mut raw));
        let sp = Setpoints {
            seq: 5,
            n_legs: b.n as u32,
            valid: 1,
            ..Setpoints::default()
        };
        assert!(b.on_setpoints(&sp, 1_000_000 + 200_000).is_some());
        // The controllers: frame 5 sent 10 us after due, setpoints back 290 us after due.
        let mut f = SensorFrame {
            seq: 1,
            n_legs: b.n as u8,
            tick: 6,
            answered_tick: 5,
            answer_e2e_ns: 290_000,
            answer_tx_ns: 10_000,
            ..SensorFrame::default()
        };
        f.length_m[0] = 0.7;
        let mut buf = [0; hw::MAX_FRAME];
        let n = f.encode(&mut buf);
        assert!(b.on_datagram(&buf[..n], 2_000_000, &mut raw));
        let m = &b.measurements;
        assert_eq!((m.e2e.len(), m.udp.len()), (1, 1));
        // 290 - 10 - 200 = 80 us on the wire, both ways.
        assert!(m.udp.equivalent(m.udp.max(), 80_000));
        assert!(m.e2e.equivalent(m.e2e.max(), 290_000));
    }
}
