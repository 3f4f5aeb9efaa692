//! Fig. 3d/4d/7d: the deflection of the beam as a heat map.

use std::ops::Range;
use std::path::Path;

use plotters::prelude::*;

use super::scales::{fmt_tick, time_span};
use super::style::{self, Scale, DARK, GRAY, T_AXIS};
use super::{render, titled, Area, DynResult, FigureInfo};
use crate::data::Trajectory;
use crate::ReportError;

/// A diverging colour map: blue for negative, white at zero, red for positive.
fn diverging(v: f64) -> RGBColor {
    let v = v.clamp(-1.0, 1.0);
    let (neg, mid, pos) = (
        [59.0, 76.0, 192.0],
        [247.0, 247.0, 247.0],
        [180.0, 4.0, 38.0],
    );
    let (a, b, f) = if v < 0.0 {
        (mid, neg, -v)
    } else {
        (mid, pos, v)
    };
    let c = |i: usize| (a[i] + (b[i] - a[i]) * f).round() as u8;
    RGBColor(c(0), c(1), c(2))
}

/// Fig. 3d/4d/7d: the deflection `w(x, t) = Q(t) sin(πx)` of the beam
/// (one Galerkin mode, `Q = x1`) as a heat map over the beam and time.
pub fn plot_deflection(tr: &Trajectory, info: &FigureInfo, path: &Path) -> Result<(), ReportError> {
    let q = tr.deflection();
    render(path, |root| {
        let area = titled(
            root,
            &format!("{}: deflection w(x, t) = Q(t) sin(πx), Q = x1", info.label),
        )?;
        let (main, bar) = area.split_horizontally(area.dim_in_pixel().0 - 150);
        let wmax = q
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let wmax = if wmax > 0.0 { wmax } else { 1.0 };
        let w = |k: usize, x: f64| q[k] * (std::f64::consts::PI * x).sin();
        let field = Field {
            t: time_span(&tr.t),
            samples: q.len(),
            w: &w,
        };
        heat_map(&main, &field, wmax, info.settling_time)?;
        colour_bar(&bar, wmax)
    })
}

/// The deflection of an N-mode beam, `w(x, t) = Σ Q_n(t) sin(nπx)`, from
/// samples `q[k][n] = Q_{n+1}(t[k])` of its first `modes` modes: the whole
/// run above, and below, on a colour scale of its own, what remains after
/// the first tenth (the residual vibration the higher modes leave).
pub fn plot_modal_deflection(
    t: &[f64],
    q: &[[f64; 8]],
    modes: usize,
    label: &str,
    path: &Path,
) -> Result<(), ReportError> {
    let w = |k: usize, x: f64| {
        (0..modes.min(8))
            .map(|n| q[k][n] * nbeam_shared::galerkin::sin_pi((n + 1) as f64 * x))
            .sum::<f64>()
    };
    let largest = |from: usize| {
        let m = (from..q.len())
            .flat_map(|k| (0..=40).map(move |i| (k, f64::from(i) / 40.0)))
            .map(|(k, x)| w(k, x))
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        if m > 0.0 {
            m
        } else {
            1.0
        }
    };
    let split = q.len() / 10;
    let whole = Field {
        t: time_span(t),
        samples: q.len(),
        w: &w,
    };
    let shifted = |k: usize, x: f64| w(k + split, x);
    let tail = Field {
        t: time_span(&t[split.min(t.len())..]),
        samples: q.len() - split,
        w: &shifted,
    };
    render(path, |root| {
        let area = titled(
            root,
            &format!("{label}: deflection w(x, t) = Σ Q_n(t) sin(nπx), {modes} modes"),
        )?;
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
        for (part, field, from) in [(top, &whole, 0), (bottom, &tail, split)] {
            let wmax = largest(from);
            let (main, bar) = part.split_horizontally(part.dim_in_pixel().0 - 150);
            heat_map(&main, field, wmax, None)?;
            colour_bar(&bar, wmax)?;
        }
        Ok(())
    })
}

/// `w` at sample `k` and position `x`, over a time span.
struct Field<'a> {
    t: Range<f64>,
    samples: usize,
    w: &'a dyn Fn(usize, f64) -> f64,
}

/// `w` over time and the beam, with `t_s` where the run settles.
fn heat_map(area: &Area, field: &Field, wmax: f64, settling_time: Option<f64>) -> DynResult {
    let t = field.t.clone();
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(t.clone(), 0.0..1.0)?;
    style::draw_axes(
        chart.configure_mesh().disable_mesh(),
        (T_AXIS, Scale::Linear),
        ("position along the beam x (dimensionless)", Scale::Linear),
    )?;
    chart.draw_series(cells(field, wmax))?;
    if let Some(ts) = settling_time {
        chart
            .draw_series(style::dashed((ts, 0.0), (ts, 1.0), DARK))?
            .label(format!("t_s = {ts:.3}"))
            .legend(style::dashed_key(DARK));
        style::legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// The heat map's cells: up to 600 columns in time, each from the sample
/// nearest its middle, by 80 rows along the beam.
fn cells(field: &Field, wmax: f64) -> Vec<Rectangle<(f64, f64)>> {
    let t = &field.t;
    let samples = field.samples;
    let (nt, nx) = (samples.clamp(1, 600), 80usize);
    let dt = (t.end - t.start) / nt as f64;
    let mut cells = Vec::with_capacity(nt * nx);
    for j in 0..nt {
        let ta = t.start + j as f64 * dt;
        let k = ((j as f64 + 0.5) / nt as f64 * samples as f64) as usize;
        let k = k.min(samples.saturating_sub(1));
        for i in 0..nx {
            let xa = i as f64 / nx as f64;
            let xb = (i + 1) as f64 / nx as f64;
            let w = if samples == 0 {
                0.0
            } else {
                (field.w)(k, 0.5 * (xa + xb))
            };
            let color = if w.is_finite() {
                diverging(w / wmax)
            } else {
                GRAY
            };
            cells.push(Rectangle::new([(ta, xa), (ta + dt, xb)], color.filled()));
        }
    }
    cells
}

/// The colour scale from `-wmax` to `wmax`.
fn colour_bar(area: &Area, wmax: f64) -> DynResult {
    let mut scale = ChartBuilder::on(area)
        .margin_top(20)
        .margin_bottom(70)
        .margin_right(10)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..1.0, -wmax..wmax)?;
    let mut mesh = scale.configure_mesh();
    mesh.disable_mesh()
        .disable_x_axis()
        .y_desc("w (dimensionless)")
        .y_label_formatter(&|v| fmt_tick(*v));
    style::axes(&mut mesh).draw()?;
    let steps = 200;
    scale.draw_series((0..steps).map(|i| {
        let a = -wmax + 2.0 * wmax * i as f64 / steps as f64;
        let b = -wmax + 2.0 * wmax * (i + 1) as f64 / steps as f64;
        Rectangle::new(
            [(0.0, a), (1.0, b)],
            diverging(0.5 * (a + b) / wmax).filled(),
        )
    }))?;
    Ok(())
}
