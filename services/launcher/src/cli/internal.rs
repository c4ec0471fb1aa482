//! The hidden subcommands the launcher starts its own children with (`service`,
//! `wake-probe`, `payload-peer`): their arguments, spelled by `crate::child`.

use super::named;
use crate::bench::payload::{PeerRole, PeerTransport};
use clap::Args;
use minslip_messages::ServiceId;
use minslip_rig::TransportKind;
use std::path::PathBuf;

/// `minslip payload-peer` (internal).
#[derive(Debug, Args, Clone, PartialEq)]
pub struct PayloadPeerArgs {
    /// Which end.
    #[arg(long, value_parser = named::<PeerRole>())]
    pub role: PeerRole,
    /// Over what.
    #[arg(long, value_parser = named::<PeerTransport>())]
    pub transport: PeerTransport,
    /// Sample size, bytes.
    #[arg(long)]
    pub bytes: usize,
    /// The iceoryx2 prefix / socket name of the pair.
    #[arg(long)]
    pub name: String,
    /// zenoh's TCP port on loopback.
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// CPU to run on.
    #[arg(long)]
    pub cpu: usize,
    /// SCHED_FIFO priority (0: keep the default policy).
    #[arg(long, default_value_t = 0)]
    pub priority: i32,
    /// Samples per second (publisher).
    #[arg(long, default_value_t = 250.0)]
    pub rate_hz: f64,
    /// Samples measured, after the warm-up (publisher).
    #[arg(long, default_value_t = 500)]
    pub samples: u64,
}

/// `minslip wake-probe` (internal).
#[derive(Debug, Args, Clone, PartialEq)]
pub struct WakeProbeArgs {
    /// The eventfd the pings come on.
    #[arg(long)]
    pub ping_fd: i32,
    /// The eventfd the pongs go on.
    #[arg(long)]
    pub pong_fd: i32,
    /// CPU to run on.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority.
    #[arg(long)]
    pub priority: Option<i32>,
}

/// `minslip service` (internal).
#[derive(Debug, Args, Clone, PartialEq)]
#[command(group(clap::ArgGroup::new("which_rig").required(true).args(["rig", "snapshot"])))]
pub struct ServiceArgs {
    /// Which service.
    #[arg(value_parser = named::<ServiceId>())]
    pub name: ServiceId,
    /// Rig file or shipped rig name (parsed here; a launcher passes `--snapshot` instead).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// The checked rig the launcher wrote (`rig.snapshot`): run exactly it, parse nothing.
    #[arg(long, conflicts_with = "rig")]
    pub snapshot: Option<PathBuf>,
    /// iceoryx2 prefix of the run.
    #[arg(long)]
    pub prefix: String,
    /// Run directory for the statistics.
    #[arg(long)]
    pub report_dir: PathBuf,
    /// Transport (default: the rig's).
    #[arg(long, value_parser = named::<TransportKind>())]
    pub transport: Option<TransportKind>,
    /// Start the loop without a launcher (onboard units): the actuator emulator ticks at once.
    #[arg(long)]
    pub autostart: bool,
    /// The actuator side files its figures under probe-on and probe-off windows of this many
    /// ticks (the launcher runs the floor probes in the odd ones: `run --floor`).
    #[arg(long)]
    pub probe_window_ticks: Option<u64>,
    /// The run's length in ticks, with `--probe-window-ticks`: later ticks are in neither kind.
    #[arg(long, requires = "probe_window_ticks")]
    pub probe_run_ticks: Option<u64>,
}
