//! `minslip traverse --merge DIR...`: the shards of one campaign (`--shard I/N`, run on as
//! many machines as a lab's batch system gives) joined into the campaign's report. The
//! union is the unsharded run's: the same rows in the same order, the ratios worked out over
//! all of them, so the merged `traverse.json` is byte for byte the one a single run writes.
//! Shards of different campaigns are refused, naming the argument that differs.

use super::{Campaign, Files, Timing, TraverseReport, TraverseRow, ratios, timing};
use crate::cli::TraverseArgs;
use anyhow::{Context, Result, bail};
use minslip_names::Named;
use minslip_outfile::Rules;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The first argument in which two campaigns differ: its flag and the two values.
fn differs(a: &Campaign, b: &Campaign) -> Option<(&'static str, String, String)> {
    let names = |v: &[minslip_math::generate::GeneratorKind]| {
        v.iter().map(|g| g.name()).collect::<Vec<_>>().join(",")
    };
    let methods =
        |v: &[minslip_math::Method]| v.iter().map(|m| m.name()).collect::<Vec<_>>().join(",");
    if a.rig != b.rig {
        return Some(("--rig", a.rig.clone(), b.rig.clone()));
    }
    if a.rig_crc32 != b.rig_crc32 {
        return Some((
            "--rig (the rig file's contents)",
            format!("CRC-32 {:08x}", a.rig_crc32),
            format!("CRC-32 {:08x}", b.rig_crc32),
        ));
    }
    if a.generators != b.generators {
        return Some(("--generator", names(&a.generators), names(&b.generators)));
    }
    if a.seeds != b.seeds {
        return Some((
            "--seeds / --seed",
            format!("{:?}", a.seeds),
            format!("{:?}", b.seeds),
        ));
    }
    if a.params != b.params {
        return Some(("--param", a.params.join(" "), b.params.join(" ")));
    }
    if a.steps != b.steps {
        return Some(("--steps", a.steps.to_string(), b.steps.to_string()));
    }
    if a.methods != b.methods {
        return Some(("--method", methods(&a.methods), methods(&b.methods)));
    }
    None
}

/// A shard's `traverse.json` and its `I/N`.
fn read_shard(dir: &Path) -> Result<(TraverseReport, u32, u32)> {
    let path = dir.join("traverse.json");
    let text = minslip_rig::read_bounded(&path, minslip_rig::MAX_ATTACHMENT_BYTES)
        .with_context(|| format!("--merge {}", path.display()))?;
    let r: TraverseReport = serde_json::from_str(&text).with_context(|| {
        format!(
            "--merge {}: not a minslip traverse.json of this version",
            path.display()
        )
    })?;
    let Some(s) = r.shard.as_deref() else {
        bail!(
            "--merge {}: a whole campaign, not a shard (made without --shard)",
            path.display()
        );
    };
    let (i, n) = super::parse_shard(s)
        .map_err(|e| anyhow::anyhow!("--merge {}: shard {e}", path.display()))?;
    Ok((r, i, n))
}

/// Joins the shards in `dirs`: checked to be the shards 1..N of one campaign, each once.
pub fn merge(dirs: &[PathBuf]) -> Result<TraverseReport> {
    let mut shards = Vec::with_capacity(dirs.len());
    for d in dirs {
        let (r, i, n) = read_shard(d)?;
        shards.push((d, r, i, n));
    }
    let Some((first_dir, first, _, count)) = shards.first() else {
        bail!("--merge: give the shards' report directories");
    };
    let (first_dir, count) = (*first_dir, *count);
    let campaign = first.campaign.clone();
    // What the merged report keeps of the first (the same in every shard of the campaign).
    let head = TraverseReport {
        traverses: Vec::new(),
        ..first.clone()
    };
    let mut seen: Vec<Option<&Path>> = vec![None; count as usize];
    for (d, r, i, n) in &shards {
        if let Some((flag, a, b)) = differs(&campaign, &r.campaign) {
            bail!(
                "--merge: {} and {} are shards of different campaigns: {flag} is {a} in the first and {b} in the second",
                first_dir.display(),
                d.display()
            );
        }
        if *n != count {
            bail!(
                "--merge: {} is a shard of {count}, {} of {n}",
                first_dir.display(),
                d.display()
            );
        }
        let slot = &mut seen[(*i - 1) as usize];
        if let Some(other) = slot {
            bail!(
                "--merge: shard {i}/{n} given twice ({} and {})",
                other.display(),
                d.display()
            );
        }
        *slot = Some(d.as_path());
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(k, _)| format!("{}/{count}", k + 1))
        .collect();
    if !missing.is_empty() {
        bail!(
            "--merge: shard(s) {} missing: the campaign needs all {count}",
            missing.join(", ")
        );
    }
    // The rows back in the campaign's order: terrain-major (generator, then seed), then method.
    let mut pool: Vec<TraverseRow> = shards
        .into_iter()
        .flat_map(|(_, r, ..)| r.traverses)
        .collect();
    let mut rows = Vec::with_capacity(pool.len());
    for g in &campaign.generators {
        for s in &campaign.seeds {
            for m in &campaign.methods {
                let k = pool
                    .iter()
                    .position(|t| t.generator == *g && t.seed == *s && t.method == *m)
                    .with_context(|| {
                        format!("--merge: no shard holds the traverse of {m} over {g} seed {s}")
                    })?;
                rows.push(pool.swap_remove(k));
            }
        }
    }
    if let Some(extra) = pool.first() {
        bail!(
            "--merge: the traverse of {} over {} seed {} is in two shards",
            extra.method,
            extra.generator,
            extra.seed
        );
    }
    Ok(TraverseReport {
        shard: None,
        ratios: ratios(&rows, campaign.steps, &campaign.generators),
        traverses: rows,
        ..head
    })
}

/// `minslip traverse --merge DIR...`: the merged report's files.
pub(super) fn merge_cmd(a: &TraverseArgs, started: u64) -> Result<(TraverseReport, Timing)> {
    let t0 = Instant::now();
    let report = merge(&a.merge)?;
    let dir = crate::run::options::report_dir(a.report_dir.as_deref(), "traverse")?;
    let rules = a.merge.iter().fold(Rules::force(a.force), |r, d| {
        r.input(&d.join("traverse.json"))
    });
    let files = Files::in_dir(&dir, &report.campaign.generators);
    files.check(&rules)?;
    let emulated_s: f64 = report.traverses.iter().map(|t| t.emulated_s).sum();
    let mut t = timing(
        started,
        t0.elapsed().as_secs_f64(),
        emulated_s,
        1,
        Vec::new(),
    );
    t.merged_from = a.merge.iter().map(|d| d.display().to_string()).collect();
    files.write(&report, &mut t, &rules)?;
    Ok((report, t))
}
