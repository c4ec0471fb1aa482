//! What the commands write: `--json` output, latency percentiles, `.hgrm` percentile
//! distributions, and the SVG plot of percentile curves with the deadline.

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use plotters::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// Writes `v` as the commands' `--json` output: pretty JSON and a final newline.
pub fn write_json(w: &mut impl Write, v: &impl Serialize) -> Result<()> {
    serde_json::to_writer_pretty(&mut *w, v)?;
    writeln!(w)?;
    Ok(())
}

/// Percentiles of a latency histogram, microseconds.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Percentiles {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 90th.
    pub p90: f64,
    /// 99th.
    pub p99: f64,
    /// 99.9th.
    pub p999: f64,
    /// 99.99th.
    pub p9999: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// From a histogram of nanoseconds.
    pub fn of(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1e3;
        if h.is_empty() {
            return Self::default();
        }
        Self {
            count: h.len(),
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            p9999: us(h.value_at_quantile(0.9999)),
            max: us(h.max()),
        }
    }
}

/// Writes HdrHistogram's percentile-distribution text (values in microseconds).
pub fn write_hgrm(path: &Path, h: &Histogram<u64>) -> Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("{}", path.display()))?,
    );
    writeln!(
        f,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    )?;
    if !h.is_empty() {
        for v in h.iter_quantiles(5) {
            let q = v.quantile_iterated_to();
            let inv = if q < 1.0 {
                format!("{:14.2}", 1.0 / (1.0 - q))
            } else {
                format!("{:>14}", "")
            };
            writeln!(
                f,
                "{:12.3} {:14.12} {:10} {}",
                v.value_iterated_to() as f64 / 1e3,
                q,
                v.count_since_last_iteration(),
                inv
            )?;
        }
    }
    let mean = h.mean() / 1e3;
    let sd = h.stdev() / 1e3;
    writeln!(f, "#[Mean    = {mean:12.3}, StdDeviation   = {sd:12.3}]")?;
    writeln!(
        f,
        "#[Max     = {:12.3}, Total count    = {:12}]",
        h.max() as f64 / 1e3,
        h.len()
    )?;
    f.flush()?;
    Ok(())
}

/// Plots percentile curves (x: 1/(1-p), log; y: latency in us, log) with the deadline line.
pub fn plot(
    path: &Path,
    title: &str,
    curves: &BTreeMap<String, Histogram<u64>>,
    deadline_us: f64,
) -> Result<()> {
    let root = SVGBackend::new(path, (1000, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut y_max = deadline_us * 2.0;
    for h in curves.values() {
        if !h.is_empty() {
            y_max = y_max.max(h.max() as f64 / 1e3 * 1.5);
        }
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d((1.0f64..1e6f64).log_scale(), (0.5f64..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("percentile (1/(1-p): 10 = p90, 100 = p99, 1000 = p99.9)")
        .y_desc("latency (us)")
        .draw()?;
    // Eleven distinct colours (Tableau's ten without its red, which is the deadline's, plus
    // black and navy): a run plots up to ten curves, none may share a colour.
    let palette = [
        &RGBColor(31, 119, 180),
        &RGBColor(255, 127, 14),
        &RGBColor(44, 160, 44),
        &RGBColor(148, 103, 189),
        &RGBColor(140, 86, 75),
        &RGBColor(227, 119, 194),
        &RGBColor(127, 127, 127),
        &RGBColor(188, 189, 34),
        &RGBColor(23, 190, 207),
        &BLACK,
        &RGBColor(0, 0, 128),
    ];
    for (k, (name, h)) in curves.iter().enumerate() {
        if h.is_empty() {
            continue;
        }
        let color = palette[k % palette.len()];
        let pts: Vec<(f64, f64)> = h
            .iter_quantiles(4)
            .filter(|v| v.quantile_iterated_to() < 1.0)
            .map(|v| {
                (
                    1.0 / (1.0 - v.quantile_iterated_to()),
                    (v.value_iterated_to() as f64 / 1e3).max(0.5),
                )
            })
            .filter(|(x, _)| *x <= 1e6)
            .collect();
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .draw_series(LineSeries::new(
            vec![(1.0, deadline_us), (1e6, deadline_us)],
            RED.stroke_width(2),
        ))?
        .label(format!("deadline {deadline_us:.0} us"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}
