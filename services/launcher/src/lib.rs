//! The `minslip` command-line tool and launcher. Each command is a module with a thin
//! `main`; the parts they share are modules of their own:
//!
//! - [`group`]: the group supervisor (spawn, member state, readiness, heartbeats, restart
//!   policy, stall compensation), used by `run`, `bench` and `replay --live`;
//! - [`run`]: one run of the group, its report, summary and files;
//! - [`bench`]: the benchmark matrix, the platform's timer and wake-up floors, the payload
//!   sweep;
//! - [`replay`]: `replay` (offline byte identity, and `--live`) and `log` (summary, CSV,
//!   exports);
//! - [`onboard`]: `install` (systemd units), `top`, `zenoh-bridge`, `ground`;
//! - [`maneuver`], [`compare`], [`hardware`], [`terrain`], [`traverse`]: the in-process
//!   commands;
//! - [`host`]: `minslip service NAME`, how each process of the group starts.

pub mod bench;
pub mod child;
pub mod cli;
pub mod compare;
pub mod group;
pub mod hardware;
pub mod host;
pub mod maneuver;
pub mod onboard;
pub mod output;
pub mod replay;
pub mod run;
pub mod terrain;
pub mod traverse;

use anyhow::Result;
use cli::{Cli, Command};

/// Exit code for a maneuver that was computed but is infeasible.
pub const EXIT_INFEASIBLE: u8 = 3;

/// Exit code of a replay whose outputs differ from the recording.
pub const EXIT_DIFFER: u8 = 4;

pub use run::EXIT_GOAL;

/// Calls `$f::<T>(args)` with the transport type `T` of a `TransportKind`: the one place a
/// runtime transport choice becomes a type.
#[macro_export]
macro_rules! on_transport {
    ($kind:expr, $f:ident ( $($arg:expr),* $(,)? )) => {
        match $kind {
            minslip_rig::TransportKind::Iceoryx2 => {
                $f::<minslip_transport::iox::Iox<minslip_transport::iox::LoopIpc>>($($arg),*)
            }
            minslip_rig::TransportKind::Iceoryx2Socket => {
                $f::<minslip_transport::iox::Iox<iceoryx2::prelude::ipc::Service>>($($arg),*)
            }
            minslip_rig::TransportKind::Uds => $f::<minslip_transport::uds::Uds>($($arg),*),
        }
    };
}

/// Runs the command; returns the process exit code.
pub fn dispatch(cli: Cli) -> Result<u8> {
    // iceoryx2's own notices (config defaults, cleaned stale nodes) would garble the output;
    // its errors still show.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    match cli.command {
        None => run::main(&cli::RunArgs::default()),
        Some(Command::Run(a)) => run::main(&a),
        Some(Command::Solve(a)) => maneuver::solve_main(&a),
        Some(Command::Evaluate(a)) => maneuver::evaluate_main(&a),
        Some(Command::Bench(a)) => bench::main(&a),
        Some(Command::Compare(a)) => compare::main(&a),
        Some(Command::Terrain(a)) => terrain::main(&a),
        Some(Command::Traverse(a)) => traverse::main(&a),
        Some(Command::Replay(a)) => replay::main(&a),
        Some(Command::Log(a)) => replay::log::main(&a),
        Some(Command::EmulateHardware(a)) => hardware::main(&a),
        Some(Command::Top(a)) => onboard::top::main(&a),
        Some(Command::Install(a)) => onboard::install::main(&a),
        Some(Command::ZenohBridge(a)) => onboard::ground::bridge_main(&a),
        Some(Command::Ground(a)) => onboard::ground::ground_main(&a),
        Some(Command::ZenohKeys(a)) => onboard::keys::main(&a),
        Some(Command::Foxglove(a)) => onboard::foxglove::main(&a),
        Some(Command::Service(a)) => host::main(&a),
        Some(Command::WakeProbe(a)) => bench::wake::child_main(&a),
        Some(Command::PayloadPeer(a)) => bench::payload::peer_main(&a),
    }
}
