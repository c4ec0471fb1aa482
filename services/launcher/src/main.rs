//! `minslip`: parses the command line and hands it to the launcher library; maps errors to
//! exit codes (1 error, 2 usage, 3 infeasible maneuver).

use clap::Parser;
use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = minslip_launcher::cli::Cli::parse();
    match minslip_launcher::dispatch(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            let _ = writeln!(std::io::stderr(), "minslip: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
