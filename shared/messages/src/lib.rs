//! The IPC contract of minslip: who the processes are ([`ServiceId`]), what they exchange
//! ([`TopicId`], one module per topic with its type and service name), how a sample travels
//! the loop ([`Envelope`], [`Hop`]), and how big a walker can be ([`MAX_LEGS`]). Every list of
//! services, topics or hops in the project is derived from the enums here.
//!
//! # Wire rules
//!
//! - Every payload is `#[repr(C)]`, `Copy`, [`ZeroCopySend`], with a stable
//!   `#[type_name]`, and holds only primitives and fixed arrays: it is written in place in
//!   shared memory and read in place by the subscribers, never serialized.
//! - Per-leg data sits in arrays of [`MAX_LEGS`]; `n_legs` says how many entries are used.
//!   Booleans travel as `u8` (0 or 1); services travel as a [`ServiceCode`].
//! - Units are in the field names (`_m`, `_rad`, `_n`, `_ns`); times are CLOCK_MONOTONIC
//!   nanoseconds.
//! - Every loop sample starts with an [`Envelope`]: the sequence number of the tick it belongs
//!   to (the actuator side's tick count) and the [`Stamps`] of every hop so far. The node
//!   runtime writes it (copies it from the input, stamps receive and publish); a stage's
//!   logic never touches it.
//! - One module per topic, holding its type and its service name (`SERVICE`); each topic is a
//!   publish-subscribe service paired with an event service of the same name.
//! - Any bit pattern is a valid value of every message (integers, floats, arrays of them), so
//!   a reader of recorded bytes never has undefined behaviour; enumerations travel as codes
//!   and are checked where they are read ([`ServiceCode::id`], [`TopicId::from_tag`]).
#![warn(missing_docs)]

#[macro_use]
mod macros;

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Most legs a sample carries; the one limit of the project (rig files, UDP frames and
/// messages all use it; the math crate's buffers are at least this big).
pub const MAX_LEGS: usize = 16;

/// A process of the group.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ServiceId {
    /// Owns the tick and runs the walker physics (HIL).
    ActuatorEmulator,
    /// Onboard: the walker's controllers over UDP, in the emulator's place.
    HardwareBridge,
    /// Validates raw frames into sensor samples.
    SensorIngest,
    /// Slopes and the non-slipping foot.
    FootEstimator,
    /// Plans maneuvers.
    MszaSolver,
    /// Per-tick setpoints.
    Trajectory,
    /// Emulated scanning range sensor and elevation map (off the loop's path: the estimator
    /// reads its newest map without waiting for it).
    TerrainMapper,
}

/// A service goes by its one name in rig files, snapshots, logs and reports.
impl minslip_names::Named for ServiceId {
    const KIND: &'static str = "service";
    const ALL: &'static [Self] = &ServiceId::ALL;
    fn name(self) -> &'static str {
        ServiceId::name(self)
    }
}

impl serde::Serialize for ServiceId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        minslip_names::serialize(self, s)
    }
}

impl<'de> serde::Deserialize<'de> for ServiceId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        minslip_names::deserialize(d)
    }
}

impl ServiceId {
    /// Every service.
    pub const ALL: [ServiceId; 7] = [
        ServiceId::ActuatorEmulator,
        ServiceId::HardwareBridge,
        ServiceId::SensorIngest,
        ServiceId::FootEstimator,
        ServiceId::MszaSolver,
        ServiceId::Trajectory,
        ServiceId::TerrainMapper,
    ];

    /// The four stages between the actuator side's raw frame and its setpoints, in order.
    pub const CHAIN: [ServiceId; 4] = [
        ServiceId::SensorIngest,
        ServiceId::FootEstimator,
        ServiceId::MszaSolver,
        ServiceId::Trajectory,
    ];

    /// The name used on the command line, in rig files, reports and logs.
    pub const fn name(self) -> &'static str {
        match self {
            ServiceId::ActuatorEmulator => "actuator-emulator",
            ServiceId::HardwareBridge => "hardware-bridge",
            ServiceId::SensorIngest => "sensor-ingest",
            ServiceId::FootEstimator => "foot-estimator",
            ServiceId::MszaSolver => "msza-solver",
            ServiceId::Trajectory => "trajectory",
            ServiceId::TerrainMapper => "terrain-mapper",
        }
    }

    /// The service of that name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The names of every service, for messages that list them.
    pub fn names() -> String {
        Self::ALL.map(ServiceId::name).join(", ")
    }

    /// Whether it stands at the actuator end of the loop (owns or relays the tick).
    pub const fn is_actuator_side(self) -> bool {
        matches!(
            self,
            ServiceId::ActuatorEmulator | ServiceId::HardwareBridge
        )
    }

    /// Whether it is on the loop's path and takes the loop's real-time priority (the
    /// actuator side and the chain); the terrain mapper is not: it runs at the default
    /// policy, off the loop's core, and nothing on the loop waits for it.
    pub const fn is_realtime(self) -> bool {
        !matches!(self, ServiceId::TerrainMapper)
    }

    /// Its code on the wire.
    pub const fn code(self) -> ServiceCode {
        ServiceCode(self as u32 + 1)
    }
}

impl core::fmt::Display for ServiceId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// A [`ServiceId`] as it travels (0: none).
#[repr(transparent)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServiceCode(pub u32);

// SAFETY: a u32 in a transparent wrapper: the layout is the u32's.
unsafe impl ZeroCopySend for ServiceCode {}

impl ServiceCode {
    /// The service, if the code names one.
    pub fn id(self) -> Option<ServiceId> {
        ServiceId::ALL.into_iter().find(|s| s.code() == self)
    }
}

/// The hops of the loop, and the wire's round trip (hardware backend).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Hop {
    /// Actuator side -> sensor ingest.
    RawFrame,
    /// Sensor ingest -> foot estimator.
    SensorSample,
    /// Foot estimator -> solver.
    FootEstimate,
    /// Solver -> trajectory.
    LegTargets,
    /// Trajectory -> actuator side.
    Setpoints,
    /// The UDP round trip to the walker's controllers (hardware backend only).
    Udp,
}

impl Hop {
    /// The five hops of the chain, in order.
    pub const CHAIN: [Hop; 5] = [
        Hop::RawFrame,
        Hop::SensorSample,
        Hop::FootEstimate,
        Hop::LegTargets,
        Hop::Setpoints,
    ];
    /// Every hop ([`Hop::index`] order).
    pub const ALL: [Hop; 6] = [
        Hop::RawFrame,
        Hop::SensorSample,
        Hop::FootEstimate,
        Hop::LegTargets,
        Hop::Setpoints,
        Hop::Udp,
    ];
    /// How many there are.
    pub const COUNT: usize = Self::ALL.len();

    /// Its position in [`Hop::ALL`] (and in per-hop arrays).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Its name in reports: the topic it carries (or `udp`).
    pub const fn name(self) -> &'static str {
        match self {
            Hop::RawFrame => raw_frame::NAME,
            Hop::SensorSample => sensor_sample::NAME,
            Hop::FootEstimate => foot_estimate::NAME,
            Hop::LegTargets => leg_targets::NAME,
            Hop::Setpoints => setpoints::NAME,
            Hop::Udp => "udp",
        }
    }
}

topic_ids! {
    RawFrame => raw_frame,
    SensorSample => sensor_sample,
    FootEstimate => foot_estimate,
    LegTargets => leg_targets,
    Setpoints => setpoints,
    AttitudeCommand => attitude_command,
    Fault => fault,
    Status => status,
    LoopStatus => loop_status,
    Control => control,
    TerrainMap => terrain_map,
}

impl TopicId {
    /// The topics a run records, in tag order.
    pub const RECORDED: [TopicId; 8] = [
        TopicId::RawFrame,
        TopicId::SensorSample,
        TopicId::FootEstimate,
        TopicId::LegTargets,
        TopicId::Setpoints,
        TopicId::AttitudeCommand,
        TopicId::Fault,
        TopicId::TerrainMap,
    ];

    /// Its tag in a recorded log (stable: logs of every version keep these numbers).
    pub const fn tag(self) -> u8 {
        self as u8
    }

    /// The topic of a log tag.
    pub fn from_tag(tag: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.tag() == tag)
    }

    /// The topic of that name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The hop it travels (loop topics only).
    pub const fn hop(self) -> Option<Hop> {
        match self {
            TopicId::RawFrame => Some(Hop::RawFrame),
            TopicId::SensorSample => Some(Hop::SensorSample),
            TopicId::FootEstimate => Some(Hop::FootEstimate),
            TopicId::LegTargets => Some(Hop::LegTargets),
            TopicId::Setpoints => Some(Hop::Setpoints),
            _ => None,
        }
    }
}

/// A sample type: its topic, from which its names and log tag follow.
pub trait Topic: Copy + Default + core::fmt::Debug + ZeroCopySend + Send + 'static {
    /// Which topic.
    const ID: TopicId;
    /// iceoryx2 service name (also the event service's).
    const SERVICE: &'static str = Self::ID.service();
    /// Short name, as used in reports and logs.
    const NAME: &'static str = Self::ID.name();
    /// Samples a subscriber queues (beyond, the oldest are overwritten): enough for a
    /// consumer the platform stalls for 256 periods; a large topic whose newest sample is all
    /// that matters asks for fewer, or its shared memory grows with every queued sample.
    const BUFFER: usize = 256;
    /// Samples a subscriber may hold at once, the one it is receiving included (iceoryx2's
    /// default, 2: a reader that keeps the newest while it takes the next).
    const BORROWS: usize = 2;
    /// The sizes of this sample's earlier layouts, bytes: each a prefix of today's (fields
    /// are only ever appended, each earlier size the `offset_of!` of the first field appended
    /// after it), read by [`Topic::upgrade`] (a log written by an earlier minslip).
    const OLDER: &'static [usize] = &[];

    /// Fills, in a sample read from an earlier layout of `len` bytes, the fields appended
    /// since that do not mean what their `Default` means (worked out from the older fields).
    fn upgraded(&mut self, _len: usize) {}

    /// A sample from the bytes of an earlier layout ([`Topic::OLDER`]): its fields as
    /// written, those appended since at their `Default` (then [`Topic::upgraded`]). `None` for
    /// any other length.
    fn upgrade(b: &[u8]) -> Option<Self> {
        if b.len() >= size_of::<Self>() || !Self::OLDER.contains(&b.len()) {
            return None;
        }
        let mut v = Self::default();
        // SAFETY: an earlier layout is this one's prefix (fields are only appended), the
        // destination is a valid sample longer than `b`, and every bit pattern of a message's
        // integer and float fields is valid (the wire rules).
        unsafe {
            std::ptr::copy_nonoverlapping(b.as_ptr(), (&raw mut v).cast::<u8>(), b.len());
        }
        v.upgraded(b.len());
        Some(v)
    }
}

/// The bytes of a plain-data sample.
pub fn bytes_of<T: Topic>(v: &T) -> &[u8] {
    // SAFETY: minslip messages are #[repr(C)] plain data with explicit padding fields; the
    // slice covers exactly the value and lives no longer than the borrow.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

/// Per-hop CLOCK_MONOTONIC timestamps of one tick's journey round the loop, ns (0: not yet).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("minslip::Stamps")]
pub struct Stamps {
    /// When the tick was due (the timer's absolute expiry): the loop's origin.
    pub tick_ns: u64,
    /// The actuator side published the raw frame.
    pub emulator_pub_ns: u64,
    /// Ingest received it.
    pub ingest_recv_ns: u64,
    /// Ingest published the sensor sample.
    pub ingest_pub_ns: u64,
    /// Foot estimator received it.
    pub estimator_recv_ns: u64,
    /// Foot estimator published the estimate.
    pub estimator_pub_ns: u64,
    /// Solver received the estimate.
    pub solver_recv_ns: u64,
    /// Solver published the leg targets.
    pub solver_pub_ns: u64,
    /// Trajectory received them.
    pub trajectory_recv_ns: u64,
    /// Trajectory published the setpoints.
    pub trajectory_pub_ns: u64,
}

impl Stamps {
    /// The stamps of `hop`: its sender's publish and its receiver's receive (None: the
    /// actuator side's receive of the setpoints is its measurement, not a stamp); None for the
    /// wire, which is not stamped here.
    fn hop_mut(&mut self, hop: Hop) -> Option<(&mut u64, Option<&mut u64>)> {
        Some(match hop {
            Hop::RawFrame => (&mut self.emulator_pub_ns, Some(&mut self.ingest_recv_ns)),
            Hop::SensorSample => (&mut self.ingest_pub_ns, Some(&mut self.estimator_recv_ns)),
            Hop::FootEstimate => (&mut self.estimator_pub_ns, Some(&mut self.solver_recv_ns)),
            Hop::LegTargets => (&mut self.solver_pub_ns, Some(&mut self.trajectory_recv_ns)),
            Hop::Setpoints => (&mut self.trajectory_pub_ns, None),
            Hop::Udp => return None,
        })
    }

    /// The publish stamp of `hop`'s sender (None: the wire, not stamped here).
    pub fn published_mut(&mut self, hop: Hop) -> Option<&mut u64> {
        self.hop_mut(hop).map(|(published, _)| published)
    }

    /// The receive stamp of `hop`'s receiver (None: the actuator side's receive of the
    /// setpoints is its measurement, not a stamp).
    pub fn received_mut(&mut self, hop: Hop) -> Option<&mut u64> {
        self.hop_mut(hop).and_then(|(_, received)| received)
    }

    /// The receive stamp of `hop`'s receiver, 0 when not stamped.
    pub fn received(&self, hop: Hop) -> u64 {
        let mut s = *self;
        s.received_mut(hop).map_or(0, |v| *v)
    }

    /// Latency of each chain hop in ns ([`Hop::CHAIN`] order), given the actuator side's
    /// receive time of the setpoints; `None` where a stamp is missing or out of order.
    pub fn hops(&self, actuator_recv_ns: u64) -> [Option<u64>; 5] {
        let d = |from: u64, to: u64| (from > 0 && to >= from).then(|| to - from);
        [
            d(self.emulator_pub_ns, self.ingest_recv_ns),
            d(self.ingest_pub_ns, self.estimator_recv_ns),
            d(self.estimator_pub_ns, self.solver_recv_ns),
            d(self.solver_pub_ns, self.trajectory_recv_ns),
            d(self.trajectory_pub_ns, actuator_recv_ns),
        ]
    }

    /// Each chain stage's receive stamp to its publish stamp in ns ([`ServiceId::CHAIN`]
    /// order); `None` where a stamp is missing or out of order. With [`Stamps::hops`] they
    /// tile the chain: the emulator's publish to the setpoints' arrival, sample by sample.
    pub fn stages(&self) -> [Option<u64>; 4] {
        let d = |from: u64, to: u64| (from > 0 && to >= from).then(|| to - from);
        [
            d(self.ingest_recv_ns, self.ingest_pub_ns),
            d(self.estimator_recv_ns, self.estimator_pub_ns),
            d(self.solver_recv_ns, self.solver_pub_ns),
            d(self.trajectory_recv_ns, self.trajectory_pub_ns),
        ]
    }
}

/// What every loop sample starts with: its tick, the stamps of its journey so far, and flags.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("minslip::Envelope")]
pub struct Envelope {
    /// Tick number (the actuator side's tick count).
    pub seq: u64,
    /// Stamps so far.
    pub stamps: Stamps,
    /// [`envelope_flags`] bits, forwarded from input to output along the chain.
    pub flags: u32,
    /// Padding.
    pub _pad: u32,
}

/// Bits of [`Envelope::flags`].
pub mod envelope_flags {
    /// A process on the way (re)started with this sample: the ticks before it that the
    /// receiver did not get were never produced (an outage), not lost in transport.
    pub const RESTARTED: u32 = 1;
}

impl Envelope {
    /// The envelope of a stage's output: the input's tick, stamps and flags, received over
    /// `hop` at `recv_ns`.
    pub fn forwarded(input: &Envelope, hop: Hop, recv_ns: u64) -> Self {
        let mut e = *input;
        if let Some(r) = e.stamps.received_mut(hop) {
            *r = recv_ns;
        }
        e
    }
}

/// A sample that travels round the loop: it carries an [`Envelope`].
pub trait LoopSample: Topic {
    /// The hop it travels.
    const HOP: Hop;
    /// Its envelope.
    fn env(&self) -> &Envelope;
    /// Its envelope, mutable (the runtime's).
    fn env_mut(&mut self) -> &mut Envelope;
}

macro_rules! loop_sample {
    ($($t:ty => $hop:expr),*) => {$(
        impl LoopSample for $t {
            const HOP: Hop = $hop;
            fn env(&self) -> &Envelope {
                &self.env
            }
            fn env_mut(&mut self) -> &mut Envelope {
                &mut self.env
            }
        }
    )*};
}

loop_sample!(
    raw_frame::RawFrame => Hop::RawFrame,
    sensor_sample::SensorSample => Hop::SensorSample,
    foot_estimate::FootEstimate => Hop::FootEstimate,
    leg_targets::LegTargets => Hop::LegTargets,
    setpoints::Setpoints => Hop::Setpoints
);

pub mod codes;
pub mod seq;
mod topics;
pub use topics::*;

#[cfg(test)]
mod tests;
