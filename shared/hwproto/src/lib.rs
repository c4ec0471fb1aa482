//! The UDP frame protocol between the hardware bridge (onboard computer) and the walker's
//! motor/sensor controllers: setpoints out, encoder, load-cell and IMU readings in.
//!
//! # Wire format, versions 1 and 2
//!
//! One frame per UDP datagram, little-endian, no padding. Version 2 is version 1 with the
//! frame drive of a frame walker: a sensor or setpoint frame with [`flags::DRIVE`] set is a
//! version-2 frame whose payload ends with `drive_m` f64 (the drive's encoder position, or its
//! setpoint). A frame without it is a version-1 frame, byte for byte, so controllers of a
//! walker without a drive speak version 1 as before; a version-1 frame with the flag set is
//! refused (bad version).
//!
//!
//! | offset | size | field | |
//! |---|---|---|---|
//! | 0 | 4 | magic | `b"MSHW"` |
//! | 4 | 1 | version | 1, or [`VERSION`] (2) with the drive |
//! | 5 | 1 | kind | [`Kind`]: 1 sensor, 2 setpoint, 3 hello |
//! | 6 | 1 | n_legs | 1 to [`MAX_LEGS`] |
//! | 7 | 1 | flags | per kind, see [`flags`] |
//! | 8 | 4 | seq | the sender's frame counter, +1 per frame of this kind (gaps are losses) |
//! | 12 | 2 | payload_len | bytes after the header, before the checksum |
//! | 14 | 2 | reserved | 0 |
//! | 16 | payload_len | payload | per kind, below |
//! | 16 + payload_len | 4 | crc32 | IEEE CRC-32 of every byte before it |
//!
//! Sensor payload (controller -> bridge), 64 + 16 n bytes: `tick` u64 (the controller's tick
//! count), `sample_ns` u64 (the controller's clock when it sampled; informational, its clock
//! need not be the bridge's), `answered_tick` u64 (tick of the last setpoint frame the
//! controller applied, [`NONE`] if none), `answer_e2e_ns` u64 (the controller's own measure
//! of that tick: due -> its setpoints received), `answer_tx_ns` u64 (that tick: due -> its
//! sensor frame sent), `pitch_rad` f64, `roll_rad` f64, `contact_mask` u32 (bit i: foot i in
//! contact), reserved u32, then per leg `length_m` f64 and `normal_force_n` f64; with
//! [`flags::DRIVE`], then `drive_m` f64 (8 bytes more).
//!
//! Setpoint payload (bridge -> controller), 16 + 8 n bytes: `tick` u64 (the sensor tick these
//! setpoints answer), `residence_ns` u64 (bridge: that sensor frame received -> this frame
//! sent), then per leg `length_m` f64; with [`flags::DRIVE`], then `drive_m` f64 (the drive
//! moves there with the legs under [`flags::MOVE`], and holds with them without it).
//!
//! Hello payload (bridge -> controller), 8 bytes: `session` u64 (changes when the bridge
//! restarts). The bridge says hello while it hears no sensor frames; the controller sends its
//! frames to the address the last hello or setpoint frame came from.
//!
//! # Rules
//!
//! - A frame whose magic, version, kind, length or checksum is wrong, or which holds a number
//!   that is not finite (NaN, infinity), is dropped and counted by reason; nothing in it is
//!   used.
//! - Frame counters (`seq`) wrap at 2^32; a receiver classifies each as the next, a gap, a
//!   jump, a duplicate or a reordered frame (`minslip_messages::seq`) and counts each class,
//!   so no peer can make a loss counter absurd.
//! - The controller moves only on a setpoint frame for its latest tick or the one before;
//!   with `flags::MOVE` clear, or when no fresh frame came, it holds its current lengths.
//! - The round trip on the wire for a tick is `answer_e2e_ns - answer_tx_ns - residence_ns`:
//!   every term is measured on one clock, so the controller's and the bridge's clocks need
//!   not agree.
#![warn(missing_docs)]

/// Protocol version: frames with the drive ([`flags::DRIVE`]); those without are version 1.
pub const VERSION: u8 = 2;
/// The version of frames without the drive.
pub const VERSION_NO_DRIVE: u8 = 1;
/// First bytes of every frame.
pub const MAGIC: [u8; 4] = *b"MSHW";
/// Most legs a frame carries: the project's one limit.
pub use minslip_messages::MAX_LEGS;
/// Header size, bytes.
pub const HEADER: usize = 16;
/// Largest frame, bytes (a sensor frame of [`MAX_LEGS`] legs, with the drive).
pub const MAX_FRAME: usize = HEADER + 64 + 16 * MAX_LEGS + 8 + 4;
/// "None" for tick fields.
pub const NONE: u64 = u64::MAX;

/// Frame kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Controller -> bridge readings.
    Sensor = 1,
    /// Bridge -> controller setpoints.
    Setpoint = 2,
    /// Bridge -> controller: here I am.
    Hello = 3,
}

/// Flag bits, by kind.
pub mod flags {
    /// Sensor: the controller held (no fresh setpoints) this tick.
    pub const HELD: u8 = 1;
    /// Sensor: the controller is in safe hold (no fresh setpoints for two ticks or more).
    pub const SAFE_HOLD: u8 = 2;
    /// Setpoint: move to these lengths (clear: hold the current lengths).
    pub const MOVE: u8 = 1;
    /// Sensor and setpoint: the walker has a frame drive, and the payload ends with its
    /// position (sensor) or setpoint (setpoint), `drive_m` (version 2).
    pub const DRIVE: u8 = 4;
}

/// Controller -> bridge readings of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    /// Frame counter.
    pub seq: u32,
    /// [`flags`] bits.
    pub flags: u8,
    /// Legs in use.
    pub n_legs: u8,
    /// The controller's tick count.
    pub tick: u64,
    /// The controller's clock at sampling, ns.
    pub sample_ns: u64,
    /// Tick of the last setpoints applied ([`NONE`]: none).
    pub answered_tick: u64,
    /// That tick: due -> its setpoints received, on the controller's clock, ns.
    pub answer_e2e_ns: u64,
    /// That tick: due -> its sensor frame sent, ns.
    pub answer_tx_ns: u64,
    /// IMU pitch, rad.
    pub pitch_rad: f64,
    /// IMU roll, rad.
    pub roll_rad: f64,
    /// Bit i: foot i in contact.
    pub contact_mask: u32,
    /// Encoder leg lengths, m.
    pub length_m: [f64; MAX_LEGS],
    /// Load-cell normal forces, N.
    pub normal_force_n: [f64; MAX_LEGS],
    /// The frame drive's encoder position, m (with [`flags::DRIVE`]).
    pub drive_m: f64,
}

/// Bridge -> controller setpoints for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SetpointFrame {
    /// Frame counter.
    pub seq: u32,
    /// [`flags`] bits.
    pub flags: u8,
    /// Legs in use.
    pub n_legs: u8,
    /// The sensor tick answered.
    pub tick: u64,
    /// Bridge: that sensor frame received -> this frame sent, ns.
    pub residence_ns: u64,
    /// Setpoints, m.
    pub length_m: [f64; MAX_LEGS],
    /// The frame drive's setpoint, m (with [`flags::DRIVE`]).
    pub drive_m: f64,
}

/// Bridge -> controller greeting.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HelloFrame {
    /// Frame counter.
    pub seq: u32,
    /// Legs the bridge expects.
    pub n_legs: u8,
    /// Changes when the bridge restarts.
    pub session: u64,
}

/// A decoded frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Frame {
    /// Readings.
    Sensor(SensorFrame),
    /// Setpoints.
    Setpoint(SetpointFrame),
    /// Greeting.
    Hello(HelloFrame),
}

/// Why a datagram was not a valid frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Shorter than its header, or than its header says.
    #[error("frame of {len} bytes is truncated (needs {need})")]
    Truncated {
        /// Bytes received.
        len: usize,
        /// Bytes needed.
        need: usize,
    },
    /// Not a minslip frame.
    #[error("bad magic {got:02x?}")]
    BadMagic {
        /// The first four bytes.
        got: [u8; 4],
    },
    /// Another protocol version.
    #[error("protocol version {got} (this side speaks {VERSION})")]
    BadVersion {
        /// Version in the frame.
        got: u8,
    },
    /// Unknown kind.
    #[error("unknown frame kind {got}")]
    BadKind {
        /// Kind in the frame.
        got: u8,
    },
    /// Leg count outside 1..=MAX_LEGS.
    #[error("{got} legs (1 to {MAX_LEGS} allowed)")]
    BadLegs {
        /// Leg count in the frame.
        got: u8,
    },
    /// The payload length does not fit the kind and leg count.
    #[error("payload of {got} bytes, expected {want}")]
    BadLength {
        /// Payload length in the header (or received).
        got: usize,
        /// What kind and leg count require.
        want: usize,
    },
    /// Checksum mismatch.
    #[error("checksum {got:08x}, computed {want:08x}")]
    BadChecksum {
        /// In the frame.
        got: u32,
        /// Computed.
        want: u32,
    },
    /// A number in the payload is NaN or infinite.
    #[error("a value is not finite (NaN or infinite)")]
    NotFinite,
}

impl DecodeError {
    /// Short names of the refusals, for counters, in [`DecodeError::index`] order.
    pub const NAMES: [&'static str; 8] = [
        "truncated",
        "bad_magic",
        "bad_version",
        "bad_kind",
        "bad_legs",
        "bad_length",
        "bad_checksum",
        "not_finite",
    ];

    /// How many reasons there are (the size of a per-reason counter array).
    pub const COUNT: usize = Self::NAMES.len();

    /// The refusal's index in [`DecodeError::NAMES`] (a per-reason counter array's slot).
    pub fn index(&self) -> usize {
        match self {
            DecodeError::Truncated { .. } => 0,
            DecodeError::BadMagic { .. } => 1,
            DecodeError::BadVersion { .. } => 2,
            DecodeError::BadKind { .. } => 3,
            DecodeError::BadLegs { .. } => 4,
            DecodeError::BadLength { .. } => 5,
            DecodeError::BadChecksum { .. } => 6,
            DecodeError::NotFinite => 7,
        }
    }

    /// Short name, for counters.
    pub fn name(&self) -> &'static str {
        Self::NAMES[self.index()]
    }
}

/// Payload length of a frame of `kind` with `n` legs, with the drive's 8 bytes or not.
pub fn payload_len(kind: Kind, n: usize, drive: bool) -> usize {
    let d = if drive { 8 } else { 0 };
    match kind {
        Kind::Sensor => 64 + 16 * n + d,
        Kind::Setpoint => 16 + 8 * n + d,
        Kind::Hello => 8,
    }
}

/// Whether a frame of `kind` with `flags` carries the drive.
fn has_drive(kind: Kind, flags: u8) -> bool {
    kind != Kind::Hello && flags & flags::DRIVE != 0
}

struct Writer<'a> {
    buf: &'a mut [u8; MAX_FRAME],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u64(&mut self, v: u64) {
        self.put(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.put(&v.to_le_bytes());
    }
}

fn encode_with(
    buf: &mut [u8; MAX_FRAME],
    kind: Kind,
    n_legs: u8,
    flags: u8,
    seq: u32,
    body: impl FnOnce(&mut Writer<'_>),
) -> usize {
    let n = (n_legs as usize).min(MAX_LEGS);
    let drive = has_drive(kind, flags);
    let len = payload_len(kind, n, drive);
    let version = if drive { VERSION } else { VERSION_NO_DRIVE };
    let mut w = Writer { buf, at: 0 };
    w.put(&MAGIC);
    w.put(&[version, kind as u8, n as u8, flags]);
    w.put(&seq.to_le_bytes());
    w.put(&(len as u16).to_le_bytes());
    w.put(&[0, 0]);
    body(&mut w);
    debug_assert_eq!(w.at, HEADER + len);
    let crc = crc32fast::hash(&w.buf[..w.at]);
    w.put(&crc.to_le_bytes());
    w.at
}

impl SensorFrame {
    /// Writes the frame into `buf`; returns its length.
    pub fn encode(&self, buf: &mut [u8; MAX_FRAME]) -> usize {
        let n = (self.n_legs as usize).min(MAX_LEGS);
        encode_with(buf, Kind::Sensor, self.n_legs, self.flags, self.seq, |w| {
            w.u64(self.tick);
            w.u64(self.sample_ns);
            w.u64(self.answered_tick);
            w.u64(self.answer_e2e_ns);
            w.u64(self.answer_tx_ns);
            w.f64(self.pitch_rad);
            w.f64(self.roll_rad);
            w.put(&self.contact_mask.to_le_bytes());
            w.put(&[0; 4]);
            for i in 0..n {
                w.f64(self.length_m[i]);
                w.f64(self.normal_force_n[i]);
            }
            if self.flags & flags::DRIVE != 0 {
                w.f64(self.drive_m);
            }
        })
    }
}

impl SetpointFrame {
    /// Writes the frame into `buf`; returns its length.
    pub fn encode(&self, buf: &mut [u8; MAX_FRAME]) -> usize {
        let n = (self.n_legs as usize).min(MAX_LEGS);
        encode_with(
            buf,
            Kind::Setpoint,
            self.n_legs,
            self.flags,
            self.seq,
            |w| {
                w.u64(self.tick);
                w.u64(self.residence_ns);
                for i in 0..n {
                    w.f64(self.length_m[i]);
                }
                if self.flags & flags::DRIVE != 0 {
                    w.f64(self.drive_m);
                }
            },
        )
    }
}

impl HelloFrame {
    /// Writes the frame into `buf`; returns its length.
    pub fn encode(&self, buf: &mut [u8; MAX_FRAME]) -> usize {
        encode_with(buf, Kind::Hello, self.n_legs, 0, self.seq, |w| {
            w.u64(self.session)
        })
    }
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
    not_finite: bool,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut a = [0; N];
        a.copy_from_slice(&self.b[self.at..self.at + N]);
        self.at += N;
        a
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        let v = f64::from_le_bytes(self.take());
        self.not_finite |= !v.is_finite();
        v
    }
}

/// Decodes one datagram. Never panics, whatever the bytes.
pub fn decode(b: &[u8]) -> Result<Frame, DecodeError> {
    if b.len() < HEADER + 4 {
        return Err(DecodeError::Truncated {
            len: b.len(),
            need: HEADER + 4,
        });
    }
    let magic = [b[0], b[1], b[2], b[3]];
    if magic != MAGIC {
        return Err(DecodeError::BadMagic { got: magic });
    }
    if b[4] != VERSION && b[4] != VERSION_NO_DRIVE {
        return Err(DecodeError::BadVersion { got: b[4] });
    }
    let kind = match b[5] {
        1 => Kind::Sensor,
        2 => Kind::Setpoint,
        3 => Kind::Hello,
        k => return Err(DecodeError::BadKind { got: k }),
    };
    let n_legs = b[6];
    let n = n_legs as usize;
    if n == 0 || n > MAX_LEGS {
        return Err(DecodeError::BadLegs { got: n_legs });
    }
    let flags = b[7];
    let drive = has_drive(kind, flags);
    if drive && b[4] != VERSION {
        // The drive's bytes are version 2's: a version-1 peer never sets the flag.
        return Err(DecodeError::BadVersion { got: b[4] });
    }
    let seq = u32::from_le_bytes([b[8], b[9], b[10], b[11]]);
    let len = u16::from_le_bytes([b[12], b[13]]) as usize;
    let want = payload_len(kind, n, drive);
    if len != want {
        return Err(DecodeError::BadLength { got: len, want });
    }
    if b.len() != HEADER + len + 4 {
        if b.len() < HEADER + len + 4 {
            return Err(DecodeError::Truncated {
                len: b.len(),
                need: HEADER + len + 4,
            });
        }
        return Err(DecodeError::BadLength {
            got: b.len() - HEADER - 4,
            want,
        });
    }
    let end = HEADER + len;
    let got = u32::from_le_bytes([b[end], b[end + 1], b[end + 2], b[end + 3]]);
    let crc = crc32fast::hash(&b[..end]);
    if got != crc {
        return Err(DecodeError::BadChecksum { got, want: crc });
    }
    let mut r = Reader {
        b,
        at: HEADER,
        not_finite: false,
    };
    let frame = match kind {
        Kind::Sensor => {
            let mut f = SensorFrame {
                seq,
                flags,
                n_legs,
                tick: r.u64(),
                sample_ns: r.u64(),
                answered_tick: r.u64(),
                answer_e2e_ns: r.u64(),
                answer_tx_ns: r.u64(),
                pitch_rad: r.f64(),
                roll_rad: r.f64(),
                contact_mask: u32::from_le_bytes(r.take()),
                ..SensorFrame::default()
            };
            let _reserved: [u8; 4] = r.take();
            for i in 0..n {
                f.length_m[i] = r.f64();
                f.normal_force_n[i] = r.f64();
            }
            if drive {
                f.drive_m = r.f64();
            }
            Frame::Sensor(f)
        }
        Kind::Setpoint => {
            let mut f = SetpointFrame {
                seq,
                flags,
                n_legs,
                tick: r.u64(),
                residence_ns: r.u64(),
                ..SetpointFrame::default()
            };
            for i in 0..n {
                f.length_m[i] = r.f64();
            }
            if drive {
                f.drive_m = r.f64();
            }
            Frame::Setpoint(f)
        }
        Kind::Hello => Frame::Hello(HelloFrame {
            seq,
            n_legs,
            session: r.u64(),
        }),
    };
    if r.not_finite {
        return Err(DecodeError::NotFinite);
    }
    Ok(frame)
}

#[cfg(test)]
mod tests;
