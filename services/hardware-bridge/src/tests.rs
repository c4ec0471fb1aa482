//! The bridge's logic without sockets: frames in, setpoints out, the deadline, the link,
//! the wire's round trip, and hostile frames.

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
    encoded(&mut f)
}

/// `f`'s datagram, leg 0 at 0.7 m.
fn encoded(f: &mut SensorFrame) -> Vec<u8> {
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
    let k0 = b.on_datagram(&f0, 200 * ms, &mut raw);
    // The payload only: the envelope is the runtime's.
    assert_eq!(raw.env, minslip_messages::Envelope::default());
    assert_eq!((k0, raw.contact[1], raw.contact[2]), (Some(0), 1, 0));
    assert!(b.link_up() && b.on_idle(200 * ms).is_none());
    // Its setpoints in time: sent, with the residence.
    let mut sp = Setpoints {
        n_legs: b.n as u32,
        valid: 1,
        ..Setpoints::default()
    };
    sp.env.seq = 0;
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
    assert!(
        b.on_datagram(&sensor(&b, 2, 12), 202 * ms, &mut raw)
            .is_some()
    );
    assert_eq!(
        (b.acc.counters.on_time, b.acc.counters.lost_samples),
        (1, 1)
    );
    // Its setpoints come after the deadline: not sent; the frame counts as a miss.
    sp.env.seq = 1;
    assert!(b.on_setpoints(&sp, 204 * ms).is_none());
    assert!(
        b.on_datagram(&sensor(&b, 3, 13), 205 * ms, &mut raw)
            .is_some()
    );
    assert_eq!(
        (
            b.acc.counters.deadline_misses,
            b.acc.counters.late_setpoints
        ),
        (1, 2)
    );
    // Hold setpoints go out as hold, without lengths.
    sp.env.seq = 2;
    sp.valid = 0;
    let out = b
        .on_setpoints(&sp, 205 * ms + 1000)
        .unwrap_or_else(|| panic!("no hold"));
    assert_eq!((out.flags, out.length_m[0]), (0, 0.0));
    // Garbage and wrong-kind frames are refused and counted.
    let mut bad = sensor(&b, 4, 14);
    bad[30] ^= 1;
    assert!(b.on_datagram(&bad, 206 * ms, &mut raw).is_none());
    let mut buf = [0; hw::MAX_FRAME];
    let n = HelloFrame {
        n_legs: b.n as u8,
        ..HelloFrame::default()
    }
    .encode(&mut buf);
    assert!(b.on_datagram(&buf[..n], 206 * ms, &mut raw).is_none());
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
    assert!(
        b.on_datagram(&sensor(&b, 0, 5), 1_000_000, &mut raw)
            .is_some()
    );
    let sp = Setpoints {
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
    assert!(
        b.on_datagram(&encoded(&mut f), 2_000_000, &mut raw)
            .is_some()
    );
    let a = &b.acc;
    let udp = a.udp.as_ref().unwrap_or_else(|| panic!("no udp histogram"));
    assert_eq!((a.e2e.len(), udp.len()), (1, 1));
    // 290 - 10 - 200 = 80 us on the wire, both ways.
    assert!(udp.equivalent(udp.max(), 80_000));
    assert!(a.e2e.equivalent(a.e2e.max(), 290_000));
}

#[test]
fn hostile_frame_counters_are_classified_and_the_loop_tick_stays_monotonic() {
    let rig = rig();
    let mut b = Bridge::new(&rig, 1).unwrap_or_else(|e| panic!("{e}"));
    let mut raw = RawFrame::default();
    let ms = 1_000_000;
    assert!(
        b.on_datagram(&sensor(&b, 10, 100), 100 * ms, &mut raw)
            .is_some()
    );
    // 200 copies of one frame: dropped as duplicates, nothing lost, no tick for them.
    for k in 0..200 {
        assert!(
            b.on_datagram(&sensor(&b, 10, 100), (101 + k) * ms, &mut raw)
                .is_none()
        );
    }
    // A frame from the past, then a controller tick of 2^63: the loop's own tick goes on by
    // one per new frame, whatever the controllers' tick says.
    assert!(
        b.on_datagram(&sensor(&b, 9, 99), 301 * ms, &mut raw)
            .is_none()
    );
    assert_eq!(
        b.on_datagram(&sensor(&b, 11, 1 << 63), 302 * ms, &mut raw),
        Some(1)
    );
    assert_eq!(
        b.on_datagram(&sensor(&b, 12, 5), 303 * ms, &mut raw),
        Some(2)
    );
    let c = b.acc.counters;
    assert_eq!(
        (c.duplicates, c.reordered, c.lost_samples, c.ticks),
        (200, 1, 0, 2)
    );
    // Setpoints for the latest frame go out for the controllers' own tick.
    let mut sp = Setpoints {
        n_legs: b.n as u32,
        valid: 1,
        ..Setpoints::default()
    };
    sp.env.seq = 2;
    sp.length_m[0] = f64::NAN;
    let f = b
        .on_setpoints(&sp, 303 * ms + 100_000)
        .unwrap_or_else(|| panic!("not answered"));
    // A NaN setpoint goes out as hold, counted.
    assert_eq!((f.tick, f.flags), (5, 0));
    assert_eq!(b.acc.counters.refused_setpoints, 1);
}

#[test]
fn the_frame_drive_crosses_the_wire_both_ways() {
    let rig = rig();
    let mut b = Bridge::new(&rig, 1).unwrap_or_else(|e| panic!("{e}"));
    let ms = 1_000_000;
    let mut raw = RawFrame::default();
    // A controller with a drive: its position reaches the raw frame.
    let mut f = SensorFrame {
        n_legs: b.n as u8,
        tick: 10,
        answered_tick: hw::NONE,
        flags: flags::DRIVE,
        drive_m: 0.125,
        ..SensorFrame::default()
    };
    let d = encoded(&mut f);
    assert_eq!(b.on_datagram(&d, 200 * ms, &mut raw), Some(0));
    assert_eq!((raw.has_drive, raw.drive_m), (1, 0.125));
    // Setpoints with the drive: it goes out with the legs, version 2.
    let mut sp = Setpoints {
        n_legs: b.n as u32,
        valid: 1,
        has_drive: 1,
        drive_m: 0.25,
        ..Setpoints::default()
    };
    sp.length_m[..b.n].fill(0.7);
    let out = b
        .on_setpoints(&sp, 200 * ms + 300_000)
        .unwrap_or_else(|| panic!("setpoints not sent"));
    assert_eq!((out.flags, out.drive_m), (flags::MOVE | flags::DRIVE, 0.25));
    let mut buf = [0; hw::MAX_FRAME];
    let n = out.encode(&mut buf);
    assert_eq!(buf[4], hw::VERSION);
    // A drive setpoint that is not finite: the whole tick holds, counted as refused.
    let mut f = SensorFrame {
        seq: 1,
        n_legs: b.n as u8,
        tick: 11,
        answered_tick: hw::NONE,
        ..SensorFrame::default()
    };
    let d = encoded(&mut f);
    assert_eq!(b.on_datagram(&d, 201 * ms, &mut raw), Some(1));
    assert_eq!(raw.has_drive, 0);
    sp.env.seq = 1;
    sp.drive_m = f64::INFINITY;
    let refused = b.acc.counters.refused_setpoints;
    let out = b
        .on_setpoints(&sp, 201 * ms + 300_000)
        .unwrap_or_else(|| panic!("no frame"));
    assert_eq!((out.flags, out.drive_m), (0, 0.0));
    assert_eq!(b.acc.counters.refused_setpoints, refused + 1);
    assert!(n > 0);
}
