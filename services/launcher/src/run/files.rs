//! The files of a run's report directory: one `.hgrm` per latency curve, the SVG plot of the
//! curves with the deadline, and `report.json`.

use super::report::{RunReport, Stats};
use crate::output::{plot, write_hgrm};
use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use minslip_messages::Hop;
use minslip_node::ServiceStats;
use minslip_rig::Rig;
use std::collections::BTreeMap;
use std::path::Path;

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

/// Writes the `.hgrm` files and the plot into `dir`, then `report.json` (the report notes
/// every file, so it goes last). A curve or the plot that cannot be written (a full disk) is
/// a note in the report, not a reason to lose it; only `report.json` itself is an error.
pub fn write(dir: &Path, rig: &Rig, stats: &Stats, r: &mut RunReport) -> Result<()> {
    let mut curves = curves(rig, stats);
    if let Some(h) = &r.floor_histogram {
        curves.insert("floor".to_string(), h.clone());
    }
    let mut failed = Vec::new();
    for (name, h) in &curves {
        let path = dir.join(format!("{name}.hgrm"));
        match write_hgrm(&path, h) {
            Ok(()) => r.files.hgrm.push(path.display().to_string()),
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
    match plot(&svg, &title, &curves, r.figures.deadline_us) {
        Ok(()) => r.files.plot_svg = svg.display().to_string(),
        Err(e) => {
            let _ = std::fs::remove_file(&svg);
            failed.push(format!("plotting {}: {e:#}", svg.display()));
        }
    }
    for f in failed {
        r.notes.push(format!("not written: {f}"));
    }
    write_json(dir, r)
}

/// Where iceoryx2's tools find a configuration when started in `dir`: iceoryx2 looks for
/// `config/iceoryx2.toml` under the working directory first.
pub fn iceoryx2_config_path(dir: &Path) -> std::path::PathBuf {
    dir.join("config").join("iceoryx2.toml")
}

/// Writes iceoryx2's configuration for group `prefix` where its tools find it from `dir`
/// (`cd dir && iox2 service list`); returns the file.
pub fn write_iceoryx2_config(dir: &Path, prefix: &str) -> Result<std::path::PathBuf> {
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
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Writes (or rewrites) `report.json` in `dir`.
pub fn write_json(dir: &Path, r: &mut RunReport) -> Result<()> {
    let json = dir.join("report.json");
    r.files.report_json = json.display().to_string();
    r.files.dir = dir.display().to_string();
    let text = serde_json::to_string_pretty(r)? + "\n";
    // Whole or not at all: a full disk leaves no empty or cut report behind.
    let tmp = dir.join(".report.json.tmp");
    let done = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, &json));
    if let Err(e) = done {
        let _ = std::fs::remove_file(&tmp);
        r.files.report_json.clear();
        return Err(e).with_context(|| format!("writing {}", json.display()));
    }
    Ok(())
}
