//! The command line: subcommands, flags and their documentation (`minslip --help`).

mod internal;
mod traverse;

pub use crate::bench::payload::{PeerRole, PeerTransport};
use clap::{Args, Parser, Subcommand};
pub use internal::{PayloadPeerArgs, ServiceArgs, WakeProbeArgs};
use minslip_names::Named;
use minslip_rig::TransportKind;
use std::path::PathBuf;
pub use traverse::{MethodChoice, TraverseArgs, method_choice};

/// minslip: minimum-slip body leveling for legged walkers (Nagy 1992), as a HIL rig.
#[derive(Debug, Parser)]
#[command(name = "minslip", version, about, long_about = None)]
pub struct Cli {
    /// What to do (default: `run` on the default rig).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the five-process HIL loop on a rig and report leveling and latency.
    Run(RunArgs),
    /// Plan one leveling maneuver and show the commanded lengths and predicted slip.
    Solve(SolveArgs),
    /// Plan a maneuver and drive it through the emulator in-process; compare slips.
    Evaluate(EvaluateArgs),
    /// Benchmark the loop under a matrix of transport, placement, scheduling and load.
    Bench(BenchArgs),
    /// Compare SZA, IAZA, MSZA and msza-exact over a terrain set and maneuvers (in-process).
    Compare(CompareArgs),
    /// Draw a rig's terrain, or a seeded generator's: a height-map CSV and a shaded relief.
    Terrain(TerrainArgs),
    /// Walk a frame walker over seeded terrains with each method leveling after every step
    /// (in-process): cumulative slip, attitude error, internal force, per step.
    Traverse(TraverseArgs),
    /// Re-run estimator, solver and trajectory offline on a recorded log; check byte identity.
    Replay(ReplayArgs),
    /// Summarize a recorded log, or export one topic to CSV.
    Log(LogArgs),
    /// Serve the emulated walker behind the hardware bridge's UDP protocol (its controllers).
    EmulateHardware(EmulateHardwareArgs),
    /// Live view of a running group: services, rates, latency percentiles, attitude.
    Top(TopArgs),
    /// Write systemd units that run the group onboard (affinity, SCHED_FIFO, mlock, restarts).
    Install(InstallArgs),
    /// Bridge a running group to zenoh: state out, attitude commands in (ground stations).
    ZenohBridge(ZenohBridgeArgs),
    /// A ground-station peer on zenoh: watch the walker, optionally command an attitude.
    Ground(GroundArgs),
    /// Make a CA and certificates for zenoh's mutual TLS, with the walker's and the stations'
    /// zenoh configurations (only the `--ground` stations may command).
    ZenohKeys(ZenohKeysArgs),
    /// Serve a running group live to Foxglove (its WebSocket protocol), off the loop's CPU.
    Foxglove(FoxgloveArgs),
    /// Run one service of the group (used by `run`; also the entry point for onboard units).
    #[command(hide = true)]
    Service(ServiceArgs),
    /// The wake-up floor probe's second process (used by `run --floor` and `bench`).
    #[command(hide = true)]
    WakeProbe(WakeProbeArgs),
    /// One side of the payload benchmark (used by `bench --payload`).
    #[command(hide = true)]
    PayloadPeer(PayloadPeerArgs),
}

/// `minslip run`.
#[derive(Debug, Args, Default, Clone)]
pub struct RunArgs {
    /// Rig file, or the name of a shipped rig (dante, planar2, planar3-slope, ambler, dante-walk).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Scenario file, or a shipped scenario name (level-then-tilt, table1, traverse).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Run length in seconds (default: the scenario's, else 20).
    #[arg(long, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
    /// Where to write the report (default: minslip-reports/run-<time>-<pid>).
    #[arg(long)]
    pub report_dir: Option<PathBuf>,
    /// Transport (default: the rig's `loop.transport`).
    #[arg(long, value_parser = named::<TransportKind>())]
    pub transport: Option<TransportKind>,
    /// Do not record the run's samples (recording to `<report-dir>/run.mslog` is the default).
    #[arg(long)]
    pub no_record: bool,
    /// Most megabytes the log may take (default 2048); recording stops cleanly at it, with a
    /// note in the summary and the report.
    #[arg(long, allow_hyphen_values = true)]
    pub record_max_mb: Option<f64>,
    /// Print the JSON report on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Measure the platform floor (cyclictest when installed, else the built-in probe) in the
    /// loop's window, at the tick's scheduling: JSON `floor`, and a line in the summary.
    #[arg(long)]
    pub floor: bool,
    /// Also write the run's log as MCAP (`<report-dir>/run.mcap`, with the supervision events)
    /// for Foxglove, after the run.
    #[arg(long)]
    pub mcap: bool,
    /// Serve the run live to Foxglove on HOST:PORT (e.g. 127.0.0.1:8765), from a side process
    /// on the CPUs the loop does not use (`minslip foxglove`).
    #[arg(long, value_name = "ADDR")]
    pub foxglove: Option<String>,
    /// What the live view's clients may cost it.
    #[command(flatten)]
    pub foxglove_limits: FoxgloveLimitArgs,
    /// Run the group without the terrain mapper, whatever the rig's `mapper.enabled` (an
    /// estimator set for the live map then falls back to `foot-line`, counted as `no_map`).
    #[arg(long)]
    pub no_mapper: bool,
    /// Run into a report directory that already holds a run, replacing its files (regular
    /// files only; without it such a directory is refused).
    #[arg(long)]
    pub force: bool,
}

/// `minslip bench`.
#[derive(Debug, Args, Default, Clone)]
pub struct BenchArgs {
    /// Base rig (default: the default rig).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Seconds per configuration (default 10; 2 with --quick).
    #[arg(long, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
    /// Only the payload benchmark: iceoryx2, UDS and zenoh from 64 B to 4 MB beside memcpy
    /// (the full bench runs it after the matrix).
    #[arg(long)]
    pub payload: bool,
    /// Short runs: the whole matrix in about two minutes.
    #[arg(long)]
    pub quick: bool,
    /// Print the JSON report instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Where to write the report (default: minslip-reports/bench-<time>-<pid>).
    #[arg(long)]
    pub report_dir: Option<PathBuf>,
    /// Replace the report files of a directory that already holds a bench (regular files
    /// only; without it such a directory is refused).
    #[arg(long)]
    pub force: bool,
}

/// `minslip compare`.
#[derive(Debug, Args, Default, Clone)]
pub struct CompareArgs {
    /// Base rig of the terrain set (default: the default rig).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Where to write the report (default: minslip-reports/compare-<time>-<pid>).
    #[arg(long)]
    pub report_dir: Option<PathBuf>,
    /// Replace the report files of a directory that already holds a comparison (regular
    /// files only; without it such a directory is refused).
    #[arg(long)]
    pub force: bool,
    /// Print the JSON report instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// `minslip terrain`.
#[derive(Debug, Args, Clone, PartialEq)]
pub struct TerrainArgs {
    /// Rig file or shipped rig name whose terrain to draw (default: the default rig).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Draw a generator's terrain instead, with its default parameters and `--param`s.
    #[arg(long, value_parser = named::<minslip_math::generate::GeneratorKind>())]
    pub generator: Option<minslip_math::generate::GeneratorKind>,
    /// The generator's seed (default 0, or the rig's when its terrain is generated).
    #[arg(long)]
    pub seed: Option<u64>,
    /// One of the generator's parameters, KEY=VALUE (repeatable; keys as in a rig file's
    /// `[terrain]`).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// The area drawn, m: XMIN,XMAX,YMIN,YMAX (default -5,5,-5,25; the walker walks +y).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub extent_m: Option<Vec<f64>>,
    /// The grid's spacing, m.
    #[arg(long, default_value_t = 0.05)]
    pub spacing_m: f64,
    /// A `traverse.json` (`minslip traverse`): draw the footholds of its walk on this terrain
    /// (the first method's; the inner frame's feet blue, the outer's red).
    #[arg(long)]
    pub traverse: Option<PathBuf>,
    /// Where to write `terrain.csv`, `terrain.png` and `terrain.json` (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Replace those files where they exist (regular files only).
    #[arg(long)]
    pub force: bool,
    /// Print the JSON report instead of the summary.
    #[arg(long)]
    pub json: bool,
}

/// `minslip replay`.
#[derive(Debug, Args, Clone)]
pub struct ReplayArgs {
    /// The log (`<report-dir>/run.mslog` of a run).
    pub log: PathBuf,
    /// Re-inject the recorded frames into a live group (the four chain services) at the
    /// recorded pace, in place of the emulator, and compare its setpoints to the recording.
    #[arg(long)]
    pub live: bool,
    /// Pace factor for --live (2 = twice as fast).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub speed: f64,
    /// Where --live writes its service logs (default: next to the log).
    #[arg(long)]
    pub report_dir: Option<PathBuf>,
    /// With --live: replace the files of a report directory that already holds a live replay
    /// (regular files only).
    #[arg(long)]
    pub force: bool,
    /// Print the JSON report.
    #[arg(long)]
    pub json: bool,
}

/// `minslip log`.
#[derive(Debug, Args, Clone)]
pub struct LogArgs {
    /// The log.
    pub log: PathBuf,
    /// Export this topic as CSV (raw_frame, sensor_sample, foot_estimate, leg_targets, setpoints, attitude_command, fault).
    #[arg(long)]
    pub topic: Option<String>,
    /// Write the CSV here (`-`: standard output, as without the flag).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write the log as MCAP here (every topic as a channel, the walker as a 3-D scene,
    /// events as foxglove.Log), for Foxglove; `-`: standard output.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// Replace the --csv or --mcap file if it exists (a regular file, never the log itself).
    #[arg(long)]
    pub force: bool,
}

/// Maneuver selection shared by `solve` and `evaluate`.
#[derive(Debug, Args, Clone)]
pub struct ManeuverArgs {
    /// Rig file, or the name of a shipped rig.
    #[arg(long)]
    pub rig: PathBuf,
    /// Leveling method (default: the rig's).
    #[arg(long, value_parser = named::<minslip_math::Method>())]
    pub method: Option<minslip_math::Method>,
    /// Target pitch (absolute), degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub pitch_deg: f64,
    /// Target roll (absolute), degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub roll_deg: f64,
    /// Non-slip foot strategy (default: the rig's).
    #[arg(long, value_parser = named::<minslip_math::Strategy>())]
    pub strategy: Option<minslip_math::Strategy>,
    /// Presume this foot (leg index) does not slip, overriding the strategy.
    #[arg(long)]
    pub non_slip_foot: Option<usize>,
    /// Maximum predicted slip per step, m: splits the maneuver into steps under it.
    #[arg(long, allow_hyphen_values = true)]
    pub max_slip_m: Option<f64>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// `minslip solve`.
#[derive(Debug, Args, Clone)]
pub struct SolveArgs {
    /// The maneuver.
    #[command(flatten)]
    pub maneuver: ManeuverArgs,
}

/// `minslip evaluate`.
#[derive(Debug, Args, Clone)]
pub struct EvaluateArgs {
    /// The maneuver.
    #[command(flatten)]
    pub maneuver: ManeuverArgs,
}

/// `minslip emulate-hardware`.
#[derive(Debug, Args, Clone)]
pub struct EmulateHardwareArgs {
    /// Rig file, or the name of a shipped rig (the walker to emulate).
    #[arg(long)]
    pub rig: PathBuf,
    /// UDP address to listen on (port 0: any free port, printed on stderr).
    #[arg(long)]
    pub listen: String,
    /// Stop after this many seconds (default: at Ctrl-C or SIGTERM).
    #[arg(long, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
    /// Print the JSON report on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON report to this file.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Replace the --report file if it exists (a regular file only).
    #[arg(long)]
    pub force: bool,
}

/// `minslip top`.
#[derive(Debug, Args, Clone)]
pub struct TopArgs {
    /// The group and its transport.
    #[command(flatten)]
    pub target: GroupArgs,
    /// Refresh period, ms.
    #[arg(long, default_value_t = 500.0, allow_hyphen_values = true)]
    pub interval_ms: f64,
    /// Print one snapshot and exit.
    #[arg(long)]
    pub once: bool,
    /// Stop after this many seconds.
    #[arg(long, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
    /// JSON instead of the table (one object per refresh).
    #[arg(long)]
    pub json: bool,
}

/// `minslip install`.
#[derive(Debug, Args, Clone)]
pub struct InstallArgs {
    /// Rig file, or the name of a shipped rig.
    #[arg(long)]
    pub rig: PathBuf,
    /// Root to install under (`/` for real; any other directory stages the files).
    #[arg(long)]
    pub prefix: PathBuf,
    /// The minslip executable the units run (default: this one).
    #[arg(long)]
    pub exe: Option<PathBuf>,
    /// Also write `minslip-zenoh-bridge.service`, listening on this zenoh endpoint
    /// (repeatable), e.g. tcp/0.0.0.0:7447.
    #[arg(long)]
    pub zenoh_listen: Vec<String>,
    /// Also write `minslip-zenoh-bridge.service`, connecting to this zenoh endpoint
    /// (repeatable), e.g. tcp/192.168.1.10:7447.
    #[arg(long)]
    pub zenoh_connect: Vec<String>,
    /// Also write `minslip-zenoh-bridge.service`, finding peers by multicast scouting.
    #[arg(long)]
    pub zenoh_multicast: bool,
    /// Also write `minslip-zenoh-bridge.service`, with this zenoh configuration (zenoh's own
    /// json5: TLS, user/password, access control) instead of the default one (every peer
    /// authenticates; only the user `ground` may command).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Replace files a previous install wrote (regular files only; without it an existing
    /// file is refused and nothing is written).
    #[arg(long)]
    pub force: bool,
    /// Print what was written as JSON.
    #[arg(long)]
    pub json: bool,
}

/// A zenoh session's peers, as `zenoh-bridge` and `ground` take them.
#[derive(Debug, Args, Clone, Default, PartialEq)]
pub struct ZenohArgs {
    /// zenoh endpoint to listen on (repeatable), e.g. tcp/0.0.0.0:7447.
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh endpoint to connect to (repeatable), e.g. tcp/192.168.1.20:7447.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Find peers by multicast scouting too.
    #[arg(long)]
    pub multicast: bool,
    /// A zenoh configuration file (zenoh's own json5 schema: TLS and mTLS, user and password,
    /// access control); --listen and --connect replace its endpoints when given.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

/// `minslip zenoh-keys`.
#[derive(Debug, Args, Clone)]
pub struct ZenohKeysArgs {
    /// Where to write them (created; keys root-only). On the walker, e.g. /etc/minslip/tls:
    /// the configurations name the files there.
    #[arg(long)]
    pub out: PathBuf,
    /// A name or address the stations reach the walker by (repeatable; localhost and
    /// 127.0.0.1 are always in its certificate). The first one is what the stations connect to.
    #[arg(long)]
    pub host: Vec<String>,
    /// The walker's TLS endpoint (default tls/0.0.0.0:7447).
    #[arg(long, default_value = "tls/0.0.0.0:7447")]
    pub listen: String,
    /// A station that may command the walker (repeatable; default one named `ground`).
    #[arg(long)]
    pub ground: Vec<String>,
    /// A station that may only read the walker's state (repeatable).
    #[arg(long)]
    pub viewer: Vec<String>,
    /// Replace the files of an earlier run of it (regular files only).
    #[arg(long)]
    pub force: bool,
    /// Print what was written as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `minslip zenoh-bridge`.
#[derive(Debug, Args, Clone, PartialEq)]
pub struct ZenohBridgeArgs {
    /// The group and its transport.
    #[command(flatten)]
    pub target: GroupArgs,
    /// The walker's name in the zenoh keys (`minslip/<walker>/...`).
    #[arg(long, default_value = "walker")]
    pub walker: String,
    /// Its zenoh peers.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// CPUs the bridge (and zenoh's threads) may run on, comma-separated; keep it off the
    /// loop's CPU (the default rig runs the loop on CPU 1). Empty: any.
    #[arg(long, default_value = "0")]
    pub cpus: String,
    /// Stop after this many seconds (default: at Ctrl-C or SIGTERM).
    #[arg(long, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
}

/// What outside clients may cost the live Foxglove view (`run --foxglove`, `foxglove`).
#[derive(Debug, Args, Clone, Default, PartialEq)]
pub struct FoxgloveLimitArgs {
    /// Connections the view takes at once, handshakes included (default 8); more are answered
    /// 503 and closed, counted as `clients_refused`.
    #[arg(long, value_name = "N")]
    pub foxglove_max_clients: Option<usize>,
    /// Megabytes queued for one client at most (default 8, 16 terrain maps): a client that
    /// reads slower loses its oldest messages, counted as `dropped_bytes`.
    #[arg(long, value_name = "MB", allow_hyphen_values = true)]
    pub foxglove_client_buffer_mb: Option<f64>,
    /// Seconds a connection may take to finish its handshake (default 10).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub foxglove_handshake_timeout_s: Option<f64>,
    /// Seconds a client may send nothing, not even a pong to the view's pings (default 30).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub foxglove_idle_timeout_s: Option<f64>,
    /// A web origin browsers may connect from besides this machine's, as the browser sends it
    /// (`scheme://host[:port]`, e.g. https://app.foxglove.dev; repeatable). Others are refused
    /// (403), counted as `origins_refused`; clients that send no `Origin` are taken.
    #[arg(long, value_name = "ORIGIN")]
    pub foxglove_allow_origin: Vec<String>,
    /// Let Foxglove clients command an attitude: the view advertises client publishing, and
    /// a JSON `{"pitch_deg", "roll_deg", "request_id"}` on `/minslip/command/attitude` goes to
    /// the walker under the zenoh bridge's rules, each answered with a status message. Only on
    /// a loopback address (the view has no TLS).
    #[arg(long)]
    pub foxglove_commands: bool,
}

/// `minslip foxglove`.
#[derive(Debug, Args, Clone, PartialEq)]
pub struct FoxgloveArgs {
    /// The group and its transport.
    #[command(flatten)]
    pub target: GroupArgs,
    /// The group's rig (file or shipped name), for the walker's shape in the 3-D scene.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// The group's checked rig (`rig.snapshot` of its run), instead of `--rig`.
    #[arg(long, conflicts_with = "rig")]
    pub snapshot: Option<PathBuf>,
    /// Address to serve on, HOST:PORT (port 0: any free port, said on stderr and in the JSON).
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub listen: String,
    /// CPUs the view may run on, comma-separated; keep it off the loop's CPU (the default rig
    /// runs the loop on CPU 1). Empty: any.
    #[arg(long, default_value = "0")]
    pub cpus: String,
    /// Stop after this many seconds (default: at Ctrl-C or SIGTERM).
    #[arg(long, allow_hyphen_values = true)]
    pub duration_s: Option<f64>,
    /// What its clients may cost it.
    #[command(flatten)]
    pub limits: FoxgloveLimitArgs,
}

/// `minslip ground`.
#[derive(Debug, Args, Clone)]
pub struct GroundArgs {
    /// The walker's name in the zenoh keys (default: the one walker whose liveliness token
    /// answers).
    #[arg(long)]
    pub walker: Option<String>,
    /// List the walkers whose liveliness tokens answer, and stop.
    #[arg(long)]
    pub discover: bool,
    /// Send this raw JSON as a command query and record the bridge's reply (repeatable;
    /// e.g. '{"pitch_deg": 1, "roll_deg": 0}'). Refused ones are replied to with the reason.
    #[arg(long)]
    pub send: Vec<String>,
    /// Its zenoh peers.
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Command this absolute pitch, degrees (with --roll-deg); the command is sent again
    /// whenever the walker does not show it in force.
    #[arg(long, allow_hyphen_values = true)]
    pub pitch_deg: Option<f64>,
    /// Command this absolute roll, degrees (with --pitch-deg).
    #[arg(long, allow_hyphen_values = true)]
    pub roll_deg: Option<f64>,
    /// How long to watch, seconds.
    #[arg(long, default_value_t = 5.0, allow_hyphen_values = true)]
    pub watch_s: f64,
    /// Print the JSON report.
    #[arg(long)]
    pub json: bool,
}

/// clap's parser for a [`Named`] enum: it accepts exactly the enum's names, lists them in
/// `--help` and in its refusal, and gives the value (one name table, `minslip_names`).
pub fn named<E: Named + Send + Sync + Clone>() -> impl clap::builder::TypedValueParser<Value = E> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(E::ALL.iter().map(|v| v.name()))
        .try_map(|s: String| E::parse_or_err(&s))
}

/// Which running group a monitor or bridge attaches to, and over what.
#[derive(Debug, Args, Clone, Default, PartialEq)]
pub struct GroupArgs {
    /// The group: its iceoryx2 prefix or its launcher's pid (default: the only one running).
    #[arg(long)]
    pub group: Option<String>,
    /// Transport of the group (default iceoryx2).
    #[arg(long, value_parser = named::<TransportKind>())]
    pub transport: Option<TransportKind>,
}

impl GroupArgs {
    /// The transport, iceoryx2 when not given.
    pub fn transport(&self) -> TransportKind {
        self.transport.unwrap_or(TransportKind::Iceoryx2)
    }
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// A subcommand's `--rig` or `--scenario` help that lists shipped ones lists them all.
    #[test]
    fn help_names_every_shipped_rig_and_scenario() {
        let cli = Cli::command();
        let mut seen = 0;
        for sub in cli.get_subcommands() {
            for arg in sub.get_arguments() {
                let (table, id): (&[(&str, &str, &str)], _) = match arg.get_id().as_str() {
                    "rig" => (&minslip_rig::EMBEDDED, "rig"),
                    "scenario" => (&minslip_rig::scenario::EMBEDDED, "scenario"),
                    _ => continue,
                };
                let help = arg.get_help().map(ToString::to_string).unwrap_or_default();
                // A list: two names or more (a default alone is not one).
                let words: Vec<&str> = help
                    .split(|c: char| !(c.is_ascii_alphanumeric() || c == '-'))
                    .collect();
                let named = table.iter().filter(|(n, _, _)| words.contains(n)).count();
                if named < 2 {
                    continue;
                }
                seen += 1;
                for (name, _, _) in table {
                    assert!(
                        words.contains(name),
                        "{} --{id}: '{help}' lacks {name}",
                        sub.get_name()
                    );
                }
            }
        }
        assert!(seen >= 2, "{seen}");
    }
}
