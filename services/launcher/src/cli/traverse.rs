//! `minslip traverse`'s flags: the campaign (rig, terrains, seeds, steps, methods), its
//! threads and shards, and the merge of shards.

use super::named;
use clap::Args;
use minslip_names::Named;
use std::path::PathBuf;

/// Which methods `minslip traverse` walks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum MethodChoice {
    /// Every method.
    #[default]
    All,
    /// One.
    One(minslip_math::Method),
}

impl MethodChoice {
    /// The methods chosen.
    pub fn methods(self) -> Vec<minslip_math::Method> {
        match self {
            Self::All => minslip_math::Method::ALL.to_vec(),
            Self::One(m) => vec![m],
        }
    }
}

/// `--method`: a method's name or `all`.
pub fn method_choice(s: &str) -> Result<MethodChoice, String> {
    if s == "all" {
        return Ok(MethodChoice::All);
    }
    minslip_math::Method::parse_or_err(s)
        .map(MethodChoice::One)
        .map_err(|e| format!("{e} (or all)"))
}

/// `minslip traverse`.
#[derive(Debug, Args, Clone, PartialEq)]
#[command(group(clap::ArgGroup::new("campaign").multiple(true).args(["rig", "generator", "seeds", "seed", "params", "steps", "method", "jobs", "shard"]).conflicts_with("merge")))]
pub struct TraverseArgs {
    /// Rig file or shipped rig name: a frame walker (default: dante-walk).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Terrain generators walked, comma-separated (default: rough). The rig's own generator
    /// keeps the rig's parameters; the others have their defaults; `--param` sets one.
    #[arg(long, value_delimiter = ',', value_parser = named::<minslip_math::generate::GeneratorKind>())]
    pub generator: Vec<minslip_math::generate::GeneratorKind>,
    /// Seeds 0..K-1 of every generator.
    #[arg(long, conflicts_with = "seed", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub seeds: Option<u64>,
    /// One seed (default: the rig's, or 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// A generator parameter, KEY=VALUE (repeatable; every generator walked must have it).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// Steps per traverse (a step: one frame's lift, slide, lowering and the leveling after).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub steps: u32,
    /// The leveling methods: sza, iaza, msza, msza-exact or all.
    #[arg(long, default_value = "all", value_parser = method_choice)]
    pub method: MethodChoice,
    /// Threads the traverses run on (default: the cores there are).
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..=1024))]
    pub jobs: Option<u16>,
    /// Run only the I-th of N shards of the campaign (1 <= I <= N): every N-th traverse from
    /// the I-th; `--merge` joins the shards' report directories into the campaign's.
    #[arg(long, value_name = "I/N", value_parser = crate::traverse::parse_shard)]
    pub shard: Option<(u32, u32)>,
    /// Join the report directories of a campaign's shards (each of `--shard I/N`) into its
    /// report, byte for byte the unsharded run's.
    #[arg(long, num_args = 1.., value_name = "DIR")]
    pub merge: Vec<PathBuf>,
    /// Where to write traverse.json, traverse.csv, timing.json and the plots (default:
    /// minslip-reports/traverse-<time>-<pid>).
    #[arg(long)]
    pub report_dir: Option<PathBuf>,
    /// Replace those files where they exist (regular files only).
    #[arg(long)]
    pub force: bool,
    /// Print the JSON report instead of the table.
    #[arg(long)]
    pub json: bool,
}
