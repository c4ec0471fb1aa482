//! Encoding and decoding: round trips, every refusal, and fuzzed frames.

use super::*;
use proptest::prelude::*;

fn sensor() -> SensorFrame {
    let mut f = SensorFrame {
        seq: 7,
        flags: flags::HELD,
        n_legs: 3,
        tick: 1234,
        sample_ns: 99,
        answered_tick: 1233,
        answer_e2e_ns: 81_000,
        answer_tx_ns: 12_000,
        pitch_rad: 0.01,
        roll_rad: -0.02,
        contact_mask: 0b101,
        ..SensorFrame::default()
    };
    f.length_m[..3].copy_from_slice(&[0.5, 0.6, 0.7]);
    f.normal_force_n[..3].copy_from_slice(&[100.0, 0.0, 250.5]);
    f
}

#[test]
fn frames_round_trip() {
    let mut buf = [0; MAX_FRAME];
    let s = sensor();
    let n = s.encode(&mut buf);
    assert_eq!(n, HEADER + 64 + 48 + 4);
    assert_eq!(decode(&buf[..n]), Ok(Frame::Sensor(s)));
    let mut sp = SetpointFrame {
        seq: u32::MAX,
        flags: flags::MOVE,
        n_legs: 16,
        tick: 5,
        residence_ns: 40_000,
        ..SetpointFrame::default()
    };
    sp.length_m[15] = 1.25;
    let n = sp.encode(&mut buf);
    assert_eq!(n, HEADER + 16 + 128 + 4);
    assert_eq!(decode(&buf[..n]), Ok(Frame::Setpoint(sp)));
    let h = HelloFrame {
        seq: 1,
        n_legs: 8,
        session: 42,
    };
    let n = h.encode(&mut buf);
    assert_eq!(decode(&buf[..n]), Ok(Frame::Hello(h)));
}

#[test]
fn the_drive_rides_in_version_2_and_frames_without_it_stay_version_1() {
    let mut buf = [0; MAX_FRAME];
    // Without the drive: version 1, the same bytes as before the drive existed.
    let plain = sensor();
    let n = plain.encode(&mut buf);
    assert_eq!((buf[4], n), (VERSION_NO_DRIVE, HEADER + 64 + 48 + 4));
    // With it: version 2, 8 bytes more, the position read back.
    let mut s = sensor();
    s.flags |= flags::DRIVE;
    s.drive_m = -0.375;
    let n = s.encode(&mut buf);
    assert_eq!((buf[4], n), (VERSION, HEADER + 64 + 48 + 8 + 4));
    assert_eq!(decode(&buf[..n]), Ok(Frame::Sensor(s)));
    assert_eq!(
        f64::from_le_bytes(buf[n - 12..n - 4].try_into().unwrap_or_default()),
        -0.375
    );
    // A setpoint frame of the most legs with the drive: the largest setpoint frame.
    let mut sp = SetpointFrame {
        flags: flags::MOVE | flags::DRIVE,
        n_legs: 16,
        tick: 9,
        drive_m: 0.5,
        ..SetpointFrame::default()
    };
    sp.length_m[..16].fill(0.7);
    let n = sp.encode(&mut buf);
    assert_eq!((buf[4], n), (VERSION, HEADER + 16 + 128 + 8 + 4));
    assert_eq!(decode(&buf[..n]), Ok(Frame::Setpoint(sp)));
    // A drive that is not finite is refused like a length.
    sp.drive_m = f64::NAN;
    let n = sp.encode(&mut buf);
    assert_eq!(decode(&buf[..n]), Err(DecodeError::NotFinite));
    // A version-1 frame claiming the drive is refused, whatever its length says.
    let n = s.encode(&mut buf);
    let mut b = buf[..n].to_vec();
    b[4] = VERSION_NO_DRIVE;
    fix_crc(&mut b);
    assert_eq!(decode(&b), Err(DecodeError::BadVersion { got: 1 }));
    // The drive flag without its bytes: the length is wrong.
    let n = plain.encode(&mut buf);
    let mut b = buf[..n].to_vec();
    b[4] = VERSION;
    b[7] |= flags::DRIVE;
    fix_crc(&mut b);
    assert_eq!(
        decode(&b),
        Err(DecodeError::BadLength {
            got: 64 + 48,
            want: 64 + 48 + 8
        })
    );
    // The largest frame fits the buffer: a sensor frame of the most legs with the drive.
    let mut big = sensor();
    big.n_legs = 16;
    big.flags |= flags::DRIVE;
    assert_eq!(big.encode(&mut buf), MAX_FRAME);
}

/// Corrupts a valid sensor frame with `f` and checks the error `decode` gives.
fn check(f: impl Fn(&mut Vec<u8>), want: DecodeError) {
    let mut buf = [0; MAX_FRAME];
    let n = sensor().encode(&mut buf);
    let mut b = buf[..n].to_vec();
    f(&mut b);
    assert_eq!(decode(&b), Err(want), "{b:02x?}");
}

fn fix_crc(b: &mut [u8]) {
    let end = b.len() - 4;
    let crc = crc32fast::hash(&b[..end]);
    b[end..].copy_from_slice(&crc.to_le_bytes());
}

#[test]
fn bad_frames_are_refused_with_their_reason() {
    let n = HEADER + 64 + 48 + 4;
    check(
        |b| b.truncate(10),
        DecodeError::Truncated { len: 10, need: 20 },
    );
    check(|b| b[0] = b'X', DecodeError::BadMagic { got: *b"XSHW" });
    check(|b| b[4] = 3, DecodeError::BadVersion { got: 3 });
    check(|b| b[4] = 0, DecodeError::BadVersion { got: 0 });
    check(|b| b[5] = 9, DecodeError::BadKind { got: 9 });
    check(|b| b[6] = 0, DecodeError::BadLegs { got: 0 });
    check(|b| b[6] = 17, DecodeError::BadLegs { got: 17 });
    check(
        |b| b[6] = 2,
        DecodeError::BadLength {
            got: 64 + 48,
            want: 64 + 32,
        },
    );
    check(
        |b| b.truncate(n - 1),
        DecodeError::Truncated {
            len: n - 1,
            need: n,
        },
    );
    check(
        |b| b.push(0),
        DecodeError::BadLength {
            got: 64 + 48 + 1,
            want: 64 + 48,
        },
    );
    // One flipped bit in the payload: the checksum catches it.
    let mut buf = [0; MAX_FRAME];
    sensor().encode(&mut buf);
    let want = u32::from_le_bytes([buf[n - 4], buf[n - 3], buf[n - 2], buf[n - 1]]);
    let mut b = buf[..n].to_vec();
    b[40] ^= 0x10;
    let got = crc32fast::hash(&b[..n - 4]);
    assert_eq!(
        decode(&b),
        Err(DecodeError::BadChecksum {
            got: want,
            want: got
        })
    );
    // With its checksum fixed, a corrupted frame decodes (to other values): the
    // checksum is what guards the payload.
    fix_crc(&mut b);
    assert!(decode(&b).is_ok());
}

#[test]
fn every_refusal_has_its_own_counter_slot_and_name() {
    let all = [
        DecodeError::Truncated { len: 0, need: 1 },
        DecodeError::BadMagic { got: [0; 4] },
        DecodeError::BadVersion { got: 0 },
        DecodeError::BadKind { got: 0 },
        DecodeError::BadLegs { got: 0 },
        DecodeError::BadLength { got: 0, want: 1 },
        DecodeError::BadChecksum { got: 0, want: 1 },
        DecodeError::NotFinite,
    ];
    assert_eq!(all.len(), DecodeError::COUNT);
    for (i, e) in all.iter().enumerate() {
        assert_eq!((e.index(), e.name()), (i, DecodeError::NAMES[i]));
    }
}

#[test]
fn a_frame_with_a_nan_is_refused_even_with_a_valid_checksum() {
    let mut buf = [0; MAX_FRAME];
    for (leg, v) in [(0, f64::NAN), (2, f64::INFINITY)] {
        let mut sp = SetpointFrame {
            flags: flags::MOVE,
            n_legs: 8,
            tick: 5,
            ..SetpointFrame::default()
        };
        sp.length_m[..8].fill(0.7);
        sp.length_m[leg] = v;
        let n = sp.encode(&mut buf);
        assert_eq!(decode(&buf[..n]), Err(DecodeError::NotFinite));
    }
    let mut s = sensor();
    s.pitch_rad = f64::NAN;
    let n = s.encode(&mut buf);
    assert_eq!(decode(&buf[..n]), Err(DecodeError::NotFinite));
}

proptest! {
    #[test]
    fn decode_never_panics(b in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = decode(&b);
    }

    #[test]
    fn any_sensor_frame_round_trips(
        n in 1u8..=16,
        tick in any::<u64>(),
        seq in any::<u32>(),
        v in proptest::collection::vec(-1e6f64..1e6, 32),
    ) {
        let mut f = SensorFrame { seq, n_legs: n, tick, ..SensorFrame::default() };
        let k = n as usize;
        f.length_m[..k].copy_from_slice(&v[..k]);
        f.normal_force_n[..k].copy_from_slice(&v[16..16 + k]);
        let mut buf = [0; MAX_FRAME];
        let len = f.encode(&mut buf);
        prop_assert_eq!(decode(&buf[..len]), Ok(Frame::Sensor(f)));
    }
}
