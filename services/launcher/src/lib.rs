//! The `minslip` command-line tool and launcher: `run` starts, pins, supervises and stops the
//! five-process loop and writes its report; `solve` and `evaluate` use the math core and the
//! emulator in-process; `service` is how each process of the group is started.

pub mod bench;
pub mod cli;
pub mod compare;
pub mod floor;
pub mod ground;
pub mod hardware;
pub mod host;
pub mod install;
pub mod maneuver;
pub mod record;
pub mod replay;
pub mod report;
pub mod run;
pub mod top;

use anyhow::Result;
use cli::{Cli, Command};

/// Exit code for a maneuver that was computed but is infeasible.
pub const EXIT_INFEASIBLE: u8 = 3;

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
        Some(Command::Replay(a)) => replay::main(&a),
        Some(Command::Log(a)) => replay::log_main(&a),
        Some(Command::EmulateHardware(a)) => hardware::main(&a),
        Some(Command::Top(a)) => top::main(&a),
        Some(Command::Install(a)) => install::main(&a),
        Some(Command::ZenohBridge(a)) => ground::bridge_main(&a),
        Some(Command::Ground(a)) => ground::ground_main(&a),
        Some(Command::Service(a)) => host::main(&a),
    }
}
