//! `minslip`: parses the command line and hands it to the launcher library; maps errors to
//! exit codes (1 error, 2 usage, 3 infeasible maneuver, 4 replay differs, 5 goal not met).

use clap::Parser;
use std::io::Write;
use std::process::ExitCode;

/// Every process of the group is this binary: its loop threads count their allocations.
#[global_allocator]
static ALLOC: minslip_node::alloc::CountingAlloc = minslip_node::alloc::CountingAlloc;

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
