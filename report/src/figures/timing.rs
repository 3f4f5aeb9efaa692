//! The timing of a real-time run: histograms of the loop latency and the
//! tick lateness on log scales.

use std::path::Path;

use plotters::coord::combinators::LogCoord;
use plotters::prelude::*;

use super::style::{self, Scale, BLUE, CAPTION_FONT, FONT, GREEN, ORANGE, PURPLE, RED};
use super::{render, titled, Area, DynResult, FigureInfo};
use crate::data::Timing;
use crate::ReportError;

/// Log-spaced histogram bins over the positive values: `(lo, hi, count)`,
/// and how many values were not positive.
fn log_histogram(values: &[f64], per_decade: usize) -> (Vec<(f64, f64, u64)>, usize) {
    let positive: Vec<f64> = values
        .iter()
        .copied()
        .filter(|v| *v > 0.0 && v.is_finite())
        .collect();
    let skipped = values.len() - positive.len();
    let (lo, hi) = positive
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if positive.is_empty() {
        return (Vec::new(), skipped);
    }
    let pd = per_decade as f64;
    let first = (lo.log10() * pd).floor();
    let n = ((hi.log10() * pd).floor() - first) as usize + 1;
    let edge = |i: usize| 10f64.powf((first + i as f64) / pd);
    let mut counts = vec![0u64; n];
    for v in positive {
        let i = (v.log10() * pd).floor() - first;
        counts[(i.max(0.0) as usize).min(n - 1)] += 1;
    }
    let bins = counts
        .into_iter()
        .enumerate()
        .map(|(i, c)| (edge(i), edge(i + 1), c))
        .collect();
    (bins, skipped)
}

fn fmt_us(v: f64) -> String {
    if v >= 10_000.0 {
        format!("{:.1} ms", v / 1e3)
    } else {
        format!("{v:.1} µs")
    }
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

type HistogramChart<'a> =
    ChartContext<'a, BitMapBackend<'a>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// One histogram: the bars, dashed lines at p50, p99 and the maximum, and a
/// legend that counts the periods and carries `note`.
fn histogram_panel(
    area: &Area,
    caption: &str,
    values: &[f64],
    note: &str,
    color: RGBColor,
) -> DynResult {
    let (bins, skipped) = log_histogram(values, 20);
    let max_count = bins.iter().map(|b| b.2).max().unwrap_or(1).max(1) as f64;
    // Room above the tallest bar for the legend.
    let top = max_count * (max_count / 0.8).powf(0.45).max(3.0);
    let x = match (bins.first(), bins.last()) {
        (Some(a), Some(b)) => a.0..b.1,
        _ => 1.0..10.0,
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, CAPTION_FONT))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x.log_scale(), (0.8..top).log_scale())?;
    style::draw_axes(
        &mut chart.configure_mesh(),
        ("µs, log scale", Scale::Log),
        ("periods, log scale", Scale::Log),
    )?;
    chart.draw_series(bins.iter().filter(|b| b.2 > 0).map(|&(lo, hi, c)| {
        Rectangle::new([(lo, 0.8), (hi, c as f64)], color.mix(0.8).filled())
    }))?;
    draw_quantiles(&mut chart, values, top)?;
    let mut label = format!("{} periods", values.len());
    if skipped > 0 {
        label.push_str(&format!(", {skipped} ≤ 0 not shown"));
    }
    for text in [label.as_str(), note].into_iter().filter(|t| !t.is_empty()) {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(text)
            .legend(style::no_key);
    }
    style::legend(&mut chart, SeriesLabelPosition::UpperRight)
}

/// Dashed lines at p50, p99 and the maximum of the positive ones.
fn draw_quantiles(chart: &mut HistogramChart<'_>, values: &[f64], top: f64) -> DynResult {
    let mut sorted: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    sorted.sort_by(f64::total_cmp);
    for (name, q, c) in [
        ("p50", 0.5, GREEN),
        ("p99", 0.99, ORANGE),
        ("max", 1.0, RED),
    ] {
        let v = quantile(&sorted, q);
        if v > 0.0 {
            chart
                .draw_series(style::dashed((v, 0.8), (v, top), c))?
                .label(format!("{name} {}", fmt_us(v)))
                .legend(style::dashed_key(c));
        }
    }
    Ok(())
}

/// The loop latency and tick lateness of a real-time run as histograms on
/// log scales. `notes` are one line each under the two panels' legends
/// (e.g. the plant's own percentiles, for comparison).
pub fn plot_timing(
    timing: &Timing,
    info: &FigureInfo,
    notes: [&str; 2],
    path: &Path,
) -> Result<(), ReportError> {
    render(path, |root| {
        let area = titled(root, &format!("{}: real-time timing", info.label))?;
        let (left, right) = area.split_horizontally(area.dim_in_pixel().0 / 2);
        histogram_panel(
            &left,
            "loop latency: command stamp − measurement stamp",
            &timing.loop_latency_us,
            notes[0],
            BLUE,
        )?;
        histogram_panel(
            &right,
            "tick lateness: stamp_k − k·Ts, from the earliest tick",
            &timing.tick_lateness_us,
            notes[1],
            PURPLE,
        )?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_histogram_bins_cover_every_positive_value() {
        let values = [0.0, 1.0, 5.0, 9.99, 10.0, 250.0, -3.0];
        let (bins, skipped) = log_histogram(&values, 10);
        assert_eq!(skipped, 2);
        assert_eq!(bins.iter().map(|b| b.2).sum::<u64>(), 5);
        assert!(
            bins.first().is_some_and(|b| b.0 <= 1.0) && bins.last().is_some_and(|b| b.1 > 250.0)
        );
    }
}
