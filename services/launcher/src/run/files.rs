//! The files of a run's report directory: every name a run writes (checked before the run,
//! so a directory holding a run is refused, not overwritten), one `.hgrm` per latency curve,
//! the SVG plot of the curves with the deadline, and `report.json`.

use super::RunOptions;
use super::report::{RunReport, Stats};
use crate::output::{hgrm_text, plot};
use anyhow::{Context, Result, bail};
use hdrhistogram::Histogram;
use minslip_messages::Hop;
use minslip_node::ServiceStats;
use minslip_outfile::{OutFileError, Rules};
use minslip_rig::Rig;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The run's latency curves by file stem: e2e, chain, each hop, the jitter.
pub fn curves(rig: &Rig, stats: &Stats) -> BTreeMap<String, Histogram<u64>> {
    let mut out = BTreeMap::new();
    let Some(a) = stats.get(&rig.actuator()).and_then(ServiceStats::actuator) else {
        return out;
    };
    let h = &a.histograms;
    out.insert("e2e".to_string(), h.e2e.0.clone());
    out.insert("chain".to_string(), h.chain.0.clone());
    for (hop, v) in Hop::CHAIN.iter().zip(&h.hops) {
        out.insert(format!("hop-{}", hop.name()), v.0.clone());
    }
    if let Some(u) = &h.udp {
        out.insert(format!("hop-{}", Hop::Udp.name()), u.0.clone());
    }
    out.insert("jitter".to_string(), h.jitter.0.clone());
    out
}

/// The stems of every curve a run may write as `<stem>.hgrm`.
fn curve_stems() -> Vec<String> {
    ["e2e", "chain", "jitter", "floor"]
        .into_iter()
        .map(String::from)
        .chain(Hop::ALL.iter().map(|h| format!("hop-{}", h.name())))
        .collect()
}

/// Every file a run of `opts` may write into `dir`.
pub fn outputs(dir: &Path, opts: &RunOptions) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = [
        "report.json",
        "latency.svg",
        super::pictures::ATTITUDE_SVG,
        super::pictures::SLIP_SVG,
        minslip_node::hlog::FILE,
    ]
    .into_iter()
    .map(|f| dir.join(f))
    .collect();
    v.push(iceoryx2_config_path(dir));
    v.push(dir.join(minslip_rig::snapshot::FILE_NAME));
    v.extend(curve_stems().iter().map(|c| dir.join(format!("{c}.hgrm"))));
    v.push(dir.join(super::LOG_FILE));
    v.push(dir.join(super::MCAP_FILE));
    for s in opts.rig.group() {
        v.push(ServiceStats::path(dir, s));
        v.push(crate::group::spawn::log_path(dir, s));
    }
    v.extend(crate::onboard::foxglove::view_files(dir));
    v
}

/// Checks every file a run would write against `rules` before the run: a directory that
/// already holds a run is refused (naming what it holds and `--force`) and nothing of it is
/// touched; what is not a regular file is refused even with `--force`.
pub fn check_outputs(dir: &Path, opts: &RunOptions, rules: &Rules) -> Result<()> {
    let mut held = Vec::new();
    for p in outputs(dir, opts) {
        match rules.check(&p) {
            Ok(_) => {}
            Err(OutFileError::Exists { path }) => held.push(path),
            Err(e) => return Err(e.into()),
        }
    }
    if !held.is_empty() {
        let names: Vec<String> = held
            .iter()
            .take(4)
            .filter_map(|p| p.strip_prefix(dir).ok())
            .map(|p| p.display().to_string())
            .collect();
        bail!(
            "report directory {} already holds a run ({}{}): pass --force to replace its files, or choose another --report-dir",
            dir.display(),
            names.join(", "),
            if held.len() > names.len() {
                format!(" and {} more", held.len() - names.len())
            } else {
                String::new()
            }
        );
    }
    Ok(())
}

/// Writes the `.hgrm` files and the plot into `dir`, then `report.json` (the report notes
/// every file, so it goes last), under `rules`. A curve or the plot that cannot be written (a
/// full disk) is a note in the report, not a reason to lose it; on a nearly full file system
/// they are left out so the room `report.json` needs stays free. Only `report.json` itself is
/// an error.
pub fn write(
    dir: &Path,
    rig: &Rig,
    stats: &Stats,
    r: &mut RunReport,
    rules: &Rules,
    traces: Option<&super::pictures::Traces>,
) -> Result<()> {
    let mut curves = curves(rig, stats);
    if let Some(h) = &r.floor_histogram {
        curves.insert("floor".to_string(), h.clone());
    }
    // Twice the report as it stands (notes and file names still to come), and a page; each
    // file counted in whole 4 KiB blocks, as file systems (tmpfs in pages) allocate them.
    let blocks = |bytes: u64| bytes.div_ceil(4096) * 4096;
    let keep = blocks(2 * serde_json::to_string_pretty(r)?.len() as u64) + 4096;
    let fits = |bytes: usize| {
        minslip_outfile::free_bytes(dir).is_none_or(|f| f >= blocks(bytes as u64) + keep)
    };
    let mut failed = Vec::new();
    for (name, h) in &curves {
        let path = dir.join(format!("{name}.hgrm"));
        let text = hgrm_text(h);
        if !fits(text.len()) {
            failed.push(format!(
                "{}: the room left is kept for report.json",
                path.display()
            ));
            continue;
        }
        match rules.write(&path, text.as_bytes()) {
            Ok(_) => r.files.hgrm.push(path.display().to_string()),
            Err(e) => failed.push(format!("{e:#}")),
        }
    }
    if let Some(h) = curves.remove("floor") {
        curves.insert(
            format!("floor ({})", r.floor.as_ref().map_or("probe", |f| f.source)),
            h,
        );
    }
    let svg = dir.join("latency.svg");
    let title = format!(
        "minslip {} on {}: loop latency, {} ticks at {} Hz",
        r.scenario, r.rig, r.figures.ticks, r.rate_hz
    );
    // A latency plot is about 20 KB.
    if !fits(32 << 10) {
        failed.push(format!(
            "{}: the room left is kept for report.json",
            svg.display()
        ));
    } else {
        match plot(&svg, &title, &curves, r.figures.deadline_us, rules) {
            Ok(()) => r.files.plot_svg = svg.display().to_string(),
            Err(e) => failed.push(format!("plotting {}: {e:#}", svg.display())),
        }
    }
    if let Some(tr) = traces {
        pictures(dir, rig, r, tr, rules, &fits, &mut failed);
    }
    for f in failed {
        r.notes.push(format!("not written: {f}"));
    }
    write_json(dir, r, rules)
}

/// Draws `attitude.svg` and `slip.svg` from the recording's traces, when `fits` says the
/// room is there; what is not drawn goes into `failed` with its reason.
fn pictures(
    dir: &Path,
    rig: &Rig,
    r: &mut RunReport,
    tr: &super::pictures::Traces,
    rules: &Rules,
    fits: &dyn Fn(usize) -> bool,
    failed: &mut Vec<String>,
) {
    use super::pictures::{ATTITUDE_SVG, SLIP_SVG, attitude, slip};
    if tr.points.is_empty() {
        failed.push(format!(
            "{ATTITUDE_SVG}, {SLIP_SVG}: the recording holds no raw frame to draw them from"
        ));
        return;
    }
    let title = format!("minslip {} on {}", r.scenario, r.rig);
    let names: Vec<String> = (0..rig.legs())
        .map(|i| rig.walker.geometry.name(i).to_string())
        .collect();
    // A picture is at most about 400 KB (two traces of MAX_POINTS points, or one per leg).
    let room = 64 * super::pictures::MAX_POINTS * (tr.n_legs + 2);
    let path = dir.join(ATTITUDE_SVG);
    if !fits(room) {
        failed.push(format!(
            "{}: the room left is kept for report.json",
            path.display()
        ));
    } else {
        match attitude(&path, &title, tr, r.goal.tolerance_deg, rules) {
            Ok(()) => r.files.attitude_svg = Some(path.display().to_string()),
            Err(e) => failed.push(format!("plotting {}: {e:#}", path.display())),
        }
    }
    let path = dir.join(SLIP_SVG);
    if !tr.truth {
        r.notes.push(format!(
            "{SLIP_SVG} not drawn: the raw frames carry no emulator truth (hardware), so no slip"
        ));
    } else if !fits(room) {
        failed.push(format!(
            "{}: the room left is kept for report.json",
            path.display()
        ));
    } else {
        match slip(&path, &title, tr, &names, rules) {
            Ok(()) => r.files.slip_svg = Some(path.display().to_string()),
            Err(e) => failed.push(format!("plotting {}: {e:#}", path.display())),
        }
    }
}

/// Where iceoryx2's tools find a configuration when started in `dir`: iceoryx2 looks for
/// `config/iceoryx2.toml` under the working directory first.
pub fn iceoryx2_config_path(dir: &Path) -> PathBuf {
    dir.join("config").join("iceoryx2.toml")
}

/// Writes iceoryx2's configuration for group `prefix` where its tools find it from `dir`
/// (`cd dir && iox2 service list`); returns the file.
pub fn write_iceoryx2_config(dir: &Path, prefix: &str, rules: &Rules) -> Result<PathBuf> {
    let path = iceoryx2_config_path(dir);
    let cfg = minslip_transport::iox::config(prefix)?;
    let text = format!(
        "# iceoryx2's configuration for the minslip group {prefix}: run iceoryx2's tools from\n# {} (e.g. `iox2 service list`, `iox2 node list`) to see the group.\n{}",
        dir.display(),
        toml::to_string(&cfg).context("encoding the iceoryx2 configuration")?
    );
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    Ok(rules.write(&path, text.as_bytes())?)
}

/// Writes `report.json` in `dir` under `rules`, whole or not at all (a full disk leaves no
/// empty or cut report behind).
pub fn write_json(dir: &Path, r: &mut RunReport, rules: &Rules) -> Result<()> {
    let json = dir.join("report.json");
    r.files.report_json = json.display().to_string();
    r.files.dir = dir.display().to_string();
    let text = serde_json::to_string_pretty(r)? + "\n";
    if let Err(e) = rules.write(&json, text.as_bytes()) {
        r.files.report_json.clear();
        return Err(e.into());
    }
    Ok(())
}
