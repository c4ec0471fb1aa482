//! What the commands write: `--json` output, latency percentiles, `.hgrm` percentile
//! distributions, and the SVG plot of percentile curves with the deadline.

use anyhow::Result;
use hdrhistogram::Histogram;
use minslip_outfile::Rules;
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

/// Writes a command's result on stdout: `v` as JSON with `--json` (`json`), else its human
/// view, as `human` writes it.
pub fn emit<T: Serialize>(
    json: bool,
    v: &T,
    human: impl FnOnce(&mut std::io::StdoutLock<'static>, &T) -> std::io::Result<()>,
) -> Result<()> {
    let mut w = std::io::stdout().lock();
    if json {
        write_json(&mut w, v)
    } else {
        Ok(human(&mut w, v)?)
    }
}

/// The SVG plots' log-log chart, to build over its ranges: `title` above, room for the axes'
/// labels (a latency plot and the payload sweep's).
pub fn log_log_chart<'a, 'b, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(root);
    b.caption(title, ("sans-serif", 22))
        .margin(15)
        .margin_right(45)
        .x_label_area_size(45)
        .y_label_area_size(70);
    b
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
    /// [`Percentiles::of`] a statistics record's histogram.
    pub fn of_hist(h: &minslip_node::stats::Hist) -> Self {
        Self::of(&h.0)
    }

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

/// HdrHistogram's percentile-distribution text of `h` (nanoseconds), in microseconds, as
/// `outputPercentileDistribution` writes it (5 ticks per half distance): value, percentile,
/// the running total count (ending at the histogram's count), 1/(1-percentile); then the
/// Mean/StdDeviation, Max/Total count and Buckets/SubBuckets footer lines.
pub fn hgrm_text(h: &Histogram<u64>) -> String {
    use std::fmt::Write as _;
    let mut f = String::new();
    let _ = writeln!(
        f,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    let mut total = 0u64;
    if !h.is_empty() {
        for v in h.iter_quantiles(5) {
            total += v.count_since_last_iteration();
            let q = v.quantile_iterated_to();
            let value = v.value_iterated_to() as f64 / 1e3;
            if q < 1.0 {
                let _ = writeln!(
                    f,
                    "{value:12.3} {q:2.12} {total:10} {:14.2}",
                    1.0 / (1.0 - q)
                );
            } else {
                let _ = writeln!(f, "{value:12.3} {q:1.12} {total:10}");
            }
        }
    }
    let mean = h.mean() / 1e3;
    let sd = h.stdev() / 1e3;
    // Java's sub-bucket count: the power of two at or above 2 x 10^significant figures.
    let sub_buckets = (2 * 10u64.pow(u32::from(h.sigfig()))).next_power_of_two();
    let _ = writeln!(f, "#[Mean    = {mean:12.3}, StdDeviation   = {sd:12.3}]");
    let _ = writeln!(
        f,
        "#[Max     = {:12.3}, Total count    = {:12}]",
        h.max() as f64 / 1e3,
        h.len()
    );
    let _ = writeln!(
        f,
        "#[Buckets = {:12}, SubBuckets     = {:12}]",
        h.buckets(),
        sub_buckets
    );
    f
}

/// Writes [`hgrm_text`] of `h` to `path` under `rules`.
pub fn write_hgrm(path: &Path, h: &Histogram<u64>, rules: &Rules) -> Result<()> {
    rules.write(path, hgrm_text(h).as_bytes())?;
    Ok(())
}

/// An SVG plot of `size` pixels, as `draw` draws it, written to `path` under `rules` (whole
/// or not at all): how every plot of minslip is made.
pub fn svg_file(
    path: &Path,
    size: (u32, u32),
    rules: &Rules,
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> Result<()>,
) -> Result<()> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    rules.write(path, text.as_bytes())?;
    Ok(())
}

/// The label of percentile axis position `x` = 1/(1-p), in percent, with as many decimals as
/// One foot's row of the slip table: index, name, slip, slip path and predicted slip, m.
pub type FootRow<'a> = (usize, &'a str, Option<f64>, Option<f64>, Option<f64>);

/// The per-foot slip table of `minslip evaluate` and of a run's summary, indented by
/// `indent`; a missing value prints as `-`.
pub fn write_feet<'a>(
    w: &mut impl Write,
    indent: &str,
    feet: impl IntoIterator<Item = FootRow<'a>>,
) -> std::io::Result<()> {
    let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.5}"));
    writeln!(
        w,
        "{indent}{:>3} {:<10} {:>12} {:>14} {:>17}",
        "#", "foot", "slip_m", "slip_path_m", "predicted_slip_m"
    )?;
    for (index, name, slip, path, predicted) in feet {
        let (slip, path, predicted) = (opt(slip), opt(path), opt(predicted));
        writeln!(
            w,
            "{indent}{index:>3} {name:<10} {slip:>12} {path:>14} {predicted:>17}"
        )?;
    }
    Ok(())
}

/// the position needs (1 -> "0%", 10 -> "90%", 1000 -> "99.9%", 2e4 -> "99.995%").
pub fn percent_label(x: f64) -> String {
    if !(x.is_finite() && x >= 1.0) {
        return String::new();
    }
    let p = 100.0 * (1.0 - 1.0 / x);
    let decimals = (x.log10().ceil() as i64 - 2).clamp(0, 7) as usize + 1;
    let t = format!("{p:.decimals$}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    format!("{t}%")
}

/// The percentile axis' end: the next power of ten at or past the curves' last point.
fn x_end(curves: &BTreeMap<String, Histogram<u64>>) -> f64 {
    let last = curves
        .values()
        .filter(|h| !h.is_empty())
        .map(|h| h.len() as f64)
        .fold(10.0, f64::max);
    10f64.powf(last.log10().ceil()).max(10.0)
}

/// Plots percentile curves (x: percentile on HdrHistogram's 1/(1-p) log axis, labelled in
/// percent and cut where the data ends; y: latency in us, log) with the deadline line, into
/// `path` under `rules`.
pub fn plot(
    path: &Path,
    title: &str,
    curves: &BTreeMap<String, Histogram<u64>>,
    deadline_us: f64,
    rules: &Rules,
) -> Result<()> {
    svg_file(path, (1000, 640), rules, |root| {
        plot_on(root, title, curves, deadline_us)
    })
}

fn plot_on(
    root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    title: &str,
    curves: &BTreeMap<String, Histogram<u64>>,
    deadline_us: f64,
) -> Result<()> {
    let mut y_max = deadline_us * 2.0;
    let mut y_min = deadline_us;
    for h in curves.values() {
        if !h.is_empty() {
            y_max = y_max.max(h.max() as f64 / 1e3 * 1.5);
            y_min = y_min.min(h.min() as f64 / 1e3 * 0.7);
        }
    }
    let y_min = 10f64.powf(y_min.max(0.01).log10().floor());
    let x_max = x_end(curves);
    let mut chart = log_log_chart(root, title)
        .build_cartesian_2d((1.0f64..x_max).log_scale(), (y_min..y_max).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("percentile")
        .x_label_formatter(&|x| percent_label(*x))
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
                    (v.value_iterated_to() as f64 / 1e3).max(y_min),
                )
            })
            .filter(|(x, _)| *x <= x_max)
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
            vec![(1.0, deadline_us), (x_max, deadline_us)],
            RED.stroke_width(2),
        ))?
        .label(format!("deadline {deadline_us:.0} us"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
    legend(&mut chart)
}

/// Draws a chart's legend (upper left, on white): how every plot of minslip ends.
pub fn legend<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The data lines' (value, percentile, total count) of an `.hgrm` text.
    fn rows(text: &str) -> Vec<(f64, f64, u64)> {
        text.lines()
            .skip(2)
            .take_while(|l| !l.starts_with('#'))
            .map(|l| {
                let f: Vec<&str> = l.split_whitespace().collect();
                let num = |i: usize| f[i].parse::<f64>().unwrap_or(f64::NAN);
                (num(0), num(1), f[2].parse().unwrap_or(u64::MAX))
            })
            .collect()
    }

    #[test]
    fn the_percentile_axis_reads_in_percent() {
        for (x, want) in [
            (1.0, "0%"),
            (2.0, "50%"),
            (10.0, "90%"),
            (100.0, "99%"),
            (1000.0, "99.9%"),
            (1e4, "99.99%"),
            (2e4, "99.995%"),
            (1e6, "99.9999%"),
        ] {
            assert_eq!(percent_label(x), want, "{x}");
        }
        assert_eq!(percent_label(0.5), "");
    }

    #[test]
    fn hgrm_follows_hdrhistograms_format() {
        let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
            .unwrap_or_else(|e| panic!("{e}"));
        for v in 1..=1000u64 {
            h.record(v * 1000).unwrap_or_else(|e| panic!("{e}"));
        }
        let text = hgrm_text(&h);
        let r = rows(&text);
        assert!(r.len() > 20, "{text}");
        // Running totals, never falling, ending at the count; percentiles rising to 1.
        assert!(
            r.windows(2).all(|w| w[0].2 <= w[1].2 && w[0].1 <= w[1].1),
            "{text}"
        );
        let last = r[r.len() - 1];
        assert_eq!((last.1, last.2), (1.0, 1000), "{text}");
        assert!((last.0 - 1000.0).abs() < 1.0, "{text}");
        let footer: Vec<&str> = text.lines().filter(|l| l.starts_with("#[")).collect();
        assert_eq!(footer.len(), 3, "{text}");
        assert!(
            footer[1].contains("Total count    =         1000"),
            "{text}"
        );
        assert!(
            footer[2].starts_with("#[Buckets = ")
                && footer[2].contains("SubBuckets     =         2048"),
            "{text}"
        );
        // An empty histogram: the header and the footer only.
        let e = hgrm_text(&Histogram::<u64>::new(3).unwrap_or_else(|e| panic!("{e}")));
        assert!(
            rows(&e).is_empty() && e.contains("Total count    =            0"),
            "{e}"
        );
    }
}
