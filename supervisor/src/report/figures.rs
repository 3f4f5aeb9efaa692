//! The run's figures as PNG files, equivalents of the paper's Figs. 3-7:
//! states, phase plane, control input, deflection of the beam, sliding
//! variable, the EKF's estimates, and the timing of real-time runs.
//!
//! Every function draws from plain data, so the tests (and the tuner's cost
//! history) can call them without a run directory. Time is labelled
//! dimensionless, as in the paper's model (47).

use std::error::Error;
use std::ops::Range;
use std::path::Path;

use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::data::{Timing, Trajectory};
use super::ReportError;

/// Size of every figure, pixels.
pub const SIZE: (u32, u32) = (1200, 800);

const FONT: &str = "sans-serif";
const TITLE_FONT: u32 = 26;
const CAPTION_FONT: u32 = 19;
const LABEL_FONT: u32 = 15;
const DESC_FONT: u32 = 17;
const LEGEND_FONT: u32 = 15;

const BLUE: RGBColor = RGBColor(31, 119, 180);
const ORANGE: RGBColor = RGBColor(255, 127, 14);
const GREEN: RGBColor = RGBColor(44, 160, 44);
const RED: RGBColor = RGBColor(214, 39, 40);
const PURPLE: RGBColor = RGBColor(148, 103, 189);
const GRAY: RGBColor = RGBColor(150, 150, 150);
const DARK: RGBColor = RGBColor(60, 60, 60);

const T_AXIS: &str = "t (dimensionless)";

type DynResult<T = ()> = Result<T, Box<dyn Error>>;
type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// What a figure says about the run besides the data.
#[derive(Debug, Clone, Default)]
pub struct FigureInfo {
    /// Heading of every figure, e.g. "adaptive: EKF + saturated TSMC (lockstep)".
    pub label: String,
    /// `metrics.settling_band`.
    pub settling_band: f64,
    /// `t_s` for that band, where the deflection settles.
    pub settling_time: Option<f64>,
    /// `metrics.sliding_band`.
    pub sliding_band: f64,
    /// The prescribed-time bound of Lemma 1 for `s2`, where the law has one.
    pub prescribed_time_bound: Option<f64>,
    /// The first time after which `|s2|` stays within the sliding band.
    pub sliding_time: Option<f64>,
    /// `plant.saturation` as `(u_min, u_max)`.
    pub saturation: Option<(f64, f64)>,
    /// The plant's true `K1`, for the EKF's estimate.
    pub k1_true: Option<f64>,
}

fn render(path: &Path, draw: impl FnOnce(&Area) -> DynResult) -> Result<(), ReportError> {
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    let result = (|| -> DynResult {
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
        Ok(())
    })();
    result.map_err(|e| ReportError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn titled<'a>(root: &Area<'a>, title: &str) -> DynResult<Area<'a>> {
    Ok(root.titled(title, (FONT, TITLE_FONT).into_font().style(FontStyle::Bold))?)
}

/// Finite `(x, y)` pairs of a curve in the plane, every `n`-th one so that
/// about `max` remain.
fn path_points(xs: &[f64], ys: &[f64], max: usize) -> Vec<(f64, f64)> {
    let n = xs.len().div_ceil(max.max(1)).max(1);
    xs.iter()
        .zip(ys)
        .step_by(n)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(&x, &y)| (x, y))
        .collect()
}

/// Finite `(x, y)` pairs of a function of time, thinned to about `max`
/// points by keeping the extremes of each stride, so spikes survive.
fn points(xs: &[f64], ys: &[f64], max: usize) -> Vec<(f64, f64)> {
    let pairs: Vec<(f64, f64)> = xs
        .iter()
        .zip(ys)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(&x, &y)| (x, y))
        .collect();
    let stride = pairs.len().div_ceil(max.max(2) / 2).max(1);
    if stride <= 1 {
        return pairs;
    }
    let mut out = Vec::with_capacity(2 * pairs.len() / stride + 2);
    for block in pairs.chunks(stride) {
        let lo = block
            .iter()
            .fold(block[0], |a, b| if b.1 < a.1 { *b } else { a });
        let hi = block
            .iter()
            .fold(block[0], |a, b| if b.1 > a.1 { *b } else { a });
        if lo.0 <= hi.0 {
            out.extend([lo, hi]);
        } else {
            out.extend([hi, lo]);
        }
    }
    out
}

/// A range covering the finite values with a margin; never empty.
fn span<'a>(values: impl IntoIterator<Item = &'a f64>) -> Range<f64> {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1.0)
    };
    (lo - pad)..(hi + pad)
}

/// The time axis: first to last sample.
fn time_span(t: &[f64]) -> Range<f64> {
    let finite = || t.iter().copied().filter(|v| v.is_finite());
    let lo = finite().fold(f64::INFINITY, f64::min);
    let hi = finite().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() && hi > lo {
        lo..hi
    } else if lo.is_finite() {
        lo..lo + 1.0
    } else {
        0.0..1.0
    }
}

/// A positive range for a log axis over `|values|`, reaching down to `floor`.
fn log_span<'a>(values: impl IntoIterator<Item = &'a f64>, floor: f64) -> Range<f64> {
    let hi = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let hi = if hi > 0.0 { hi * 2.0 } else { 1.0 };
    let lo = floor.min(hi / 10.0).max(hi * 1e-14);
    lo..hi
}

fn fmt_tick(v: f64) -> String {
    // Tick positions are computed in floating point: a tick at zero can come
    // out as -2e-16.
    if v.abs() < 1e-12 {
        return "0".to_string();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        format!("{v:.0e}")
    } else if a >= 100.0 || (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').to_string()
    }
}

fn fmt_log_tick(v: f64) -> String {
    let e = v.log10();
    if (e - e.round()).abs() < 1e-6 {
        if (-2.0..=4.0).contains(&e.round()) {
            fmt_tick(10f64.powi(e.round() as i32))
        } else {
            format!("1e{}", e.round())
        }
    } else {
        fmt_tick(v)
    }
}

/// One curve of a panel.
struct Curve<'a> {
    label: String,
    xs: &'a [f64],
    ys: &'a [f64],
    color: RGBColor,
    width: u32,
    /// Plot `|y|` (for log axes).
    abs: bool,
}

impl<'a> Curve<'a> {
    fn new(label: impl Into<String>, xs: &'a [f64], ys: &'a [f64], color: RGBColor) -> Self {
        Curve {
            label: label.into(),
            xs,
            ys,
            color,
            width: 2,
            abs: false,
        }
    }
    fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }
    fn abs(mut self) -> Self {
        self.abs = true;
        self
    }
}

/// A horizontal or vertical reference line.
struct Mark {
    label: String,
    at: f64,
    color: RGBColor,
}

fn mark(label: impl Into<String>, at: f64, color: RGBColor) -> Mark {
    Mark {
        label: label.into(),
        at,
        color,
    }
}

/// One chart: curves, reference lines, axes.
struct Panel<'a> {
    caption: String,
    x_desc: String,
    y_desc: String,
    curves: Vec<Curve<'a>>,
    hmarks: Vec<Mark>,
    vmarks: Vec<Mark>,
    legend: SeriesLabelPosition,
    /// Extend the y axis upwards so an upper legend does not cover the data.
    headroom: bool,
}

impl<'a> Panel<'a> {
    fn new(caption: impl Into<String>, y_desc: impl Into<String>) -> Self {
        Panel {
            caption: caption.into(),
            x_desc: T_AXIS.to_string(),
            y_desc: y_desc.into(),
            curves: Vec::new(),
            hmarks: Vec::new(),
            vmarks: Vec::new(),
            legend: SeriesLabelPosition::UpperRight,
            headroom: true,
        }
    }

    /// The fraction of the y range to add on top for the legend.
    fn headroom(&self) -> f64 {
        if !self.headroom {
            return 0.0;
        }
        let entries = self.curves.iter().filter(|c| !c.label.is_empty()).count()
            + self
                .hmarks
                .iter()
                .chain(&self.vmarks)
                .filter(|m| !m.label.is_empty())
                .count();
        (0.09 * entries as f64).min(0.45)
    }
}

fn dashed_style(color: RGBColor) -> ShapeStyle {
    color.stroke_width(2)
}

fn draw_panel<X, Y>(area: &Area, p: &Panel, x: X, y: Y, log_x: bool, log_y: bool) -> DynResult
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(&p.caption, (FONT, CAPTION_FONT))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(78)
        .build_cartesian_2d(x, y)?;
    let x_fmt = |v: &f64| {
        if log_x {
            fmt_log_tick(*v)
        } else {
            fmt_tick(*v)
        }
    };
    let y_fmt = |v: &f64| {
        if log_y {
            fmt_log_tick(*v)
        } else {
            fmt_tick(*v)
        }
    };
    chart
        .configure_mesh()
        .x_desc(p.x_desc.as_str())
        .y_desc(p.y_desc.as_str())
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, LABEL_FONT))
        .axis_desc_style((FONT, DESC_FONT))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()?;
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let mut labelled = false;
    for c in &p.curves {
        let ys: Vec<f64> = if c.abs {
            c.ys.iter().map(|v| v.abs()).collect()
        } else {
            c.ys.to_vec()
        };
        let pts: Vec<(f64, f64)> = points(c.xs, &ys, 4000)
            .into_iter()
            .map(|(px, py)| {
                // Keep log axes finite: zeros sit on the floor.
                (px, if log_y { py.max(yr.start) } else { py })
            })
            .collect();
        let style = c.color.stroke_width(c.width);
        let series = chart.draw_series(LineSeries::new(pts, style))?;
        if !c.label.is_empty() {
            labelled = true;
            let color = c.color;
            series.label(c.label.as_str()).legend(move |(lx, ly)| {
                PathElement::new(vec![(lx, ly), (lx + 24, ly)], color.stroke_width(3))
            });
        }
    }
    let horizontal = p
        .hmarks
        .iter()
        .map(|m| (vec![(xr.start, m.at), (xr.end, m.at)], m));
    let vertical = p
        .vmarks
        .iter()
        .map(|m| (vec![(m.at, yr.start), (m.at, yr.end)], m));
    for (line, m) in horizontal.chain(vertical) {
        let series = chart.draw_series(DashedLineSeries::new(line, 8, 5, dashed_style(m.color)))?;
        if !m.label.is_empty() {
            labelled = true;
            let color = m.color;
            series.label(m.label.as_str()).legend(move |(lx, ly)| {
                PathElement::new(vec![(lx, ly), (lx + 8, ly)], color.stroke_width(2))
            });
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .position(p.legend.clone())
            .label_font((FONT, LEGEND_FONT))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()?;
    }
    Ok(())
}

fn linear(area: &Area, p: &Panel, x: Range<f64>, y: Range<f64>) -> DynResult {
    let y = y.start..y.end + p.headroom() * (y.end - y.start);
    draw_panel::<RangedCoordf64, RangedCoordf64>(area, p, x.into(), y.into(), false, false)
}

fn log_y(area: &Area, p: &Panel, x: Range<f64>, y: Range<f64>) -> DynResult {
    let y = y.start..y.end * (y.end / y.start).powf(p.headroom());
    draw_panel(area, p, x, y.log_scale(), false, true)
}

fn settling_mark(info: &FigureInfo) -> Option<Mark> {
    info.settling_time.map(|ts| {
        mark(
            format!(
                "t_s = {ts:.3}: |x1| ≤ {:e} from here on",
                info.settling_band
            ),
            ts,
            RED,
        )
    })
}

fn no_settling_note(info: &FigureInfo) -> String {
    match info.settling_time {
        Some(ts) => format!("t_s = {ts:.3}"),
        None => format!(
            "|x1| is not within {:e} at the end: no t_s",
            info.settling_band
        ),
    }
}

/// Fig. 3a/4a/7a: the states over time, and `|x1|` on a log scale with the
/// settling band, where `t_s` shows as the time `|x1|` enters the band for good.
pub fn plot_states(tr: &Trajectory, info: &FigureInfo, path: &Path) -> Result<(), ReportError> {
    let truth = tr.has_truth();
    let (x1, x2, what) = if truth {
        (&tr.x1, &tr.x2, "true state")
    } else {
        (&tr.y, &tr.x2_hat, "measured y and estimated x2")
    };
    render(path, |root| {
        let area = titled(root, &format!("{}: states ({what})", info.label))?;
        let panels = area.split_evenly((3, 1));
        let t = time_span(&tr.t);
        let vm = || settling_mark(info).into_iter().collect::<Vec<_>>();

        let mut p = Panel::new("x1 = Q, the beam's modal amplitude", "x1");
        p.curves.push(Curve::new("x1", &tr.t, x1, BLUE));
        p.hmarks.push(mark("", 0.0, GRAY));
        p.vmarks = vm();
        linear(&panels[0], &p, t.clone(), span(x1.iter()))?;

        let mut p = Panel::new("x2 = dQ/dt", "x2");
        p.curves.push(Curve::new("x2", &tr.t, x2, ORANGE));
        p.hmarks.push(mark("", 0.0, GRAY));
        p.vmarks = vm();
        linear(&panels[1], &p, t.clone(), span(x2.iter()))?;

        let band = info.settling_band;
        let mut p = Panel::new(
            format!("|x1|, log scale: {}", no_settling_note(info)),
            "|x1|",
        );
        p.curves
            .push(Curve::new("|x1|", &tr.t, x1, BLUE).width(1).abs());
        p.hmarks
            .push(mark(format!("settling band {band:e}"), band, GREEN));
        p.vmarks = vm();
        log_y(&panels[2], &p, t, log_span(x1.iter(), band / 100.0))?;
        Ok(())
    })
}

/// Fig. 3b/4b/7b: the trajectory in the phase plane `(x1, x2)`.
pub fn plot_phase(tr: &Trajectory, info: &FigureInfo, path: &Path) -> Result<(), ReportError> {
    let (x1, x2) = if tr.has_truth() {
        (&tr.x1, &tr.x2)
    } else {
        (&tr.x1_hat, &tr.x2_hat)
    };
    render(path, |root| {
        let area = titled(root, &format!("{}: phase plane", info.label))?;
        let mut chart = ChartBuilder::on(&area)
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(span(x1.iter()), span(x2.iter()))?;
        chart
            .configure_mesh()
            .x_desc("x1 (dimensionless)")
            .y_desc("x2 (dimensionless)")
            .x_label_formatter(&|v| fmt_tick(*v))
            .y_label_formatter(&|v| fmt_tick(*v))
            .label_style((FONT, LABEL_FONT))
            .axis_desc_style((FONT, DESC_FONT))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()?;
        chart
            .draw_series(LineSeries::new(
                path_points(x1, x2, 20_000),
                BLUE.stroke_width(1),
            ))?
            .label("trajectory (x1(t), x2(t))")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], BLUE.stroke_width(3)));
        let finite = |i: &usize| x1[*i].is_finite() && x2[*i].is_finite();
        if let Some(first) = (0..x1.len()).find(finite) {
            let at = (x1[first], x2[first]);
            chart
                .draw_series(std::iter::once(Circle::new(at, 8, GREEN.filled())))?
                .label(format!("start ({}, {})", fmt_tick(at.0), fmt_tick(at.1)))
                .legend(|(x, y)| Circle::new((x + 12, y), 6, GREEN.filled()));
        }
        if let Some(last) = (0..x1.len()).rev().find(finite) {
            let at = (x1[last], x2[last]);
            chart
                .draw_series(std::iter::once(Cross::new(at, 9, RED.stroke_width(3))))?
                .label(format!("end ({:.2e}, {:.2e})", at.0, at.1))
                .legend(|(x, y)| Cross::new((x + 12, y), 6, RED.stroke_width(3)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, LEGEND_FONT))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .draw()?;
        Ok(())
    })
}

/// Fig. 3c/4c/7c: the requested `u_c` and the applied `u`, with the
/// saturation bounds; the lower panel zooms on the start, where the command
/// is largest.
pub fn plot_control(tr: &Trajectory, info: &FigureInfo, path: &Path) -> Result<(), ReportError> {
    render(path, |root| {
        let area = titled(root, &format!("{}: control input", info.label))?;
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 * 3 / 5);
        let t = time_span(&tr.t);
        let zoom_end = t.start + (t.end - t.start) * 0.1;
        let mut p = Panel::new("whole run", "u");
        // One pixel wide: wider strokes of a chattering signal grow long
        // miter spikes at every reversal.
        p.curves
            .push(Curve::new("u_c, requested by the controller", &tr.t, &tr.u_c, ORANGE).width(1));
        let applied = if info.saturation.is_some() {
            "u, applied by the plant (after saturation)"
        } else {
            "u, applied by the plant (= u_c: no saturation)"
        };
        p.curves
            .push(Curve::new(applied, &tr.t, &tr.u, BLUE).width(1));
        let mut y_values: Vec<f64> = tr.u_c.iter().chain(&tr.u).copied().collect();
        if let Some((lo, hi)) = info.saturation {
            p.hmarks
                .push(mark(format!("u_max = {}", fmt_tick(hi)), hi, RED));
            p.hmarks
                .push(mark(format!("u_min = {}", fmt_tick(lo)), lo, PURPLE));
            y_values.extend([lo, hi]);
        }
        linear(&top, &p, t.clone(), span(y_values.iter()))?;

        let n =
            tr.t.iter()
                .take_while(|v| **v <= zoom_end)
                .count()
                .max(2)
                .min(tr.len());
        p.caption = format!(
            "first tenth of the run, t ≤ {}",
            fmt_tick((zoom_end * 1e3).round() / 1e3)
        );
        p.curves = vec![
            Curve::new("", &tr.t[..n], &tr.u_c[..n], ORANGE).width(1),
            Curve::new("", &tr.t[..n], &tr.u[..n], BLUE).width(1),
        ];
        for m in &mut p.hmarks {
            m.label.clear();
        }
        let mut zoom_values: Vec<f64> = tr.u_c[..n].iter().chain(&tr.u[..n]).copied().collect();
        if let Some((lo, hi)) = info.saturation {
            zoom_values.extend([lo, hi]);
        }
        linear(&bottom, &p, t.start..zoom_end, span(zoom_values.iter()))?;
        Ok(())
    })
}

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
        let t = time_span(&tr.t);
        let wmax = q
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let wmax = if wmax > 0.0 { wmax } else { 1.0 };
        let mut chart = ChartBuilder::on(&main)
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(t.clone(), 0.0..1.0)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(T_AXIS)
            .y_desc("position along the beam x (dimensionless)")
            .x_label_formatter(&|v| fmt_tick(*v))
            .y_label_formatter(&|v| fmt_tick(*v))
            .label_style((FONT, LABEL_FONT))
            .axis_desc_style((FONT, DESC_FONT))
            .draw()?;
        let (nt, nx) = (q.len().clamp(1, 600), 80usize);
        let dt = (t.end - t.start) / nt as f64;
        let mut cells = Vec::with_capacity(nt * nx);
        for j in 0..nt {
            let ta = t.start + j as f64 * dt;
            // The sample nearest the middle of the column.
            let k = ((j as f64 + 0.5) / nt as f64 * q.len() as f64) as usize;
            let qj = q
                .get(k.min(q.len().saturating_sub(1)))
                .copied()
                .unwrap_or(0.0);
            for i in 0..nx {
                let xa = i as f64 / nx as f64;
                let xb = (i + 1) as f64 / nx as f64;
                let w = qj * (std::f64::consts::PI * 0.5 * (xa + xb)).sin();
                let color = if w.is_finite() {
                    diverging(w / wmax)
                } else {
                    GRAY
                };
                cells.push(Rectangle::new([(ta, xa), (ta + dt, xb)], color.filled()));
            }
        }
        chart.draw_series(cells)?;
        if let Some(ts) = info.settling_time {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(ts, 0.0), (ts, 1.0)],
                    8,
                    5,
                    DARK.stroke_width(2),
                ))?
                .label(format!("t_s = {ts:.3}"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], DARK.stroke_width(2)));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font((FONT, LEGEND_FONT))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(180, 180, 180))
                .draw()?;
        }

        let mut scale = ChartBuilder::on(&bar)
            .margin_top(20)
            .margin_bottom(70)
            .margin_right(10)
            .y_label_area_size(80)
            .build_cartesian_2d(0.0..1.0, -wmax..wmax)?;
        scale
            .configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc("w (dimensionless)")
            .y_label_formatter(&|v| fmt_tick(*v))
            .label_style((FONT, LABEL_FONT))
            .axis_desc_style((FONT, DESC_FONT))
            .draw()?;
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
    })
}

/// Fig. 5: the sliding variable `s2` over time, and `|s2|` on a log scale
/// with the sliding band and Lemma 1's prescribed-time bound.
pub fn plot_sliding(tr: &Trajectory, info: &FigureInfo, path: &Path) -> Result<(), ReportError> {
    render(path, |root| {
        let area = titled(root, &format!("{}: sliding variable s2", info.label))?;
        let (top, bottom) = area.split_vertically(area.dim_in_pixel().1 / 2);
        let t = time_span(&tr.t);
        let bound = info
            .prescribed_time_bound
            .filter(|b| b.is_finite() && *b > 0.0)
            .map(|b| {
                mark(
                    format!("Lemma 1 bound on the reaching time: {b:.3}"),
                    b,
                    PURPLE,
                )
            });
        let mut p = Panel::new("s2", "s2");
        p.curves.push(Curve::new("s2", &tr.t, &tr.s2, BLUE));
        p.hmarks.push(mark("", 0.0, GRAY));
        p.vmarks.extend(bound);
        linear(&top, &p, t.clone(), span(tr.s2.iter()))?;

        let band = info.sliding_band;
        let caption = match info.sliding_time {
            Some(at) => format!("|s2|, log scale: within the sliding band from t = {at:.3} on"),
            None => "|s2|, log scale: not within the sliding band at the end".to_string(),
        };
        let mut p = Panel::new(caption, "|s2|");
        p.curves
            .push(Curve::new("|s2|", &tr.t, &tr.s2, BLUE).width(1).abs());
        p.hmarks
            .push(mark(format!("sliding band {band:e}"), band, GREEN));
        if let Some(at) = info.sliding_time {
            p.vmarks
                .push(mark(format!("in the band from {at:.3}"), at, GREEN));
        }
        if let Some(b) = info
            .prescribed_time_bound
            .filter(|b| b.is_finite() && *b > 0.0)
        {
            p.vmarks.push(mark("", b, PURPLE));
        }
        log_y(&bottom, &p, t, log_span(tr.s2.iter(), band / 1e4))?;
        Ok(())
    })
}

/// Fig. 6: the EKF's estimates `x̂1`, `x̂2` and `K̂1` against the truth
/// (and `y`, the noisy output the filter sees).
pub fn plot_estimates(tr: &Trajectory, info: &FigureInfo, path: &Path) -> Result<(), ReportError> {
    render(path, |root| {
        let area = titled(root, &format!("{}: EKF estimates", info.label))?;
        let panels = area.split_evenly((3, 1));
        let t = time_span(&tr.t);

        let mut p = Panel::new("x1: estimate against truth", "x1");
        p.curves
            .push(Curve::new("y = x1 + v, measured", &tr.t, &tr.y, GRAY).width(1));
        p.curves
            .push(Curve::new("x1, true", &tr.t, &tr.x1, BLUE).width(3));
        p.curves
            .push(Curve::new("x1 estimated by the EKF", &tr.t, &tr.x1_hat, ORANGE).width(1));
        let values: Vec<f64> = tr.x1.iter().chain(&tr.x1_hat).copied().collect();
        linear(&panels[0], &p, t.clone(), span(values.iter()))?;

        let mut p = Panel::new("x2: estimate against truth", "x2");
        p.curves
            .push(Curve::new("x2, true", &tr.t, &tr.x2, BLUE).width(3));
        p.curves
            .push(Curve::new("x2 estimated by the EKF", &tr.t, &tr.x2_hat, ORANGE).width(1));
        let values: Vec<f64> = tr.x2.iter().chain(&tr.x2_hat).copied().collect();
        linear(&panels[1], &p, t.clone(), span(values.iter()))?;

        let mut p = Panel::new(
            "K1: estimate against the true stiffness (time on a log scale: it converges within 0.1)",
            "K1",
        );
        p.x_desc = format!("{T_AXIS}, log scale");
        p.legend = SeriesLabelPosition::LowerRight;
        p.headroom = false;
        p.curves.push(Curve::new(
            "K1 estimated by the EKF",
            &tr.t,
            &tr.k1_hat,
            ORANGE,
        ));
        let mut values = tr.k1_hat.clone();
        if let Some(k1) = info.k1_true {
            p.hmarks.push(mark(format!("K1 = {k1}, true"), k1, BLUE));
            values.push(k1);
        }
        let t_first =
            tr.t.iter()
                .copied()
                .find(|v| v.is_finite() && *v > 0.0)
                .unwrap_or(1e-3);
        let log_t = t_first..t.end.max(t_first * 10.0);
        draw_panel(
            &panels[2],
            &p,
            log_t.log_scale(),
            RangedCoordf64::from(span(values.iter())),
            true,
            false,
        )?;
        Ok(())
    })
}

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
    chart
        .configure_mesh()
        .x_desc("µs, log scale")
        .y_desc("periods, log scale")
        .x_label_formatter(&|v| fmt_log_tick(*v))
        .y_label_formatter(&|v| fmt_log_tick(*v))
        .label_style((FONT, LABEL_FONT))
        .axis_desc_style((FONT, DESC_FONT))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()?;
    chart.draw_series(bins.iter().filter(|b| b.2 > 0).map(|&(lo, hi, c)| {
        Rectangle::new([(lo, 0.8), (hi, c as f64)], color.mix(0.8).filled())
    }))?;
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
                .draw_series(DashedLineSeries::new(
                    vec![(v, 0.8), (v, top)],
                    8,
                    5,
                    c.stroke_width(2),
                ))?
                .label(format!("{name} {}", fmt_us(v)))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(2))
                });
        }
    }
    let mut label = format!("{} periods", values.len());
    if skipped > 0 {
        label.push_str(&format!(", {skipped} ≤ 0 not shown"));
    }
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
        .label(label)
        .legend(|(x, y)| Circle::new((x + 4, y), 0, WHITE.filled()));
    if !note.is_empty() {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(note)
            .legend(|(x, y)| Circle::new((x + 4, y), 0, WHITE.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, LEGEND_FONT))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()?;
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

/// The tuner's progress: best and mean cost per generation, as
/// `(generation, best, mean)`. The cost axis is logarithmic when every cost
/// is positive and they span more than two decades.
pub fn plot_cost_history(generations: &[(u32, f64, f64)], path: &Path) -> Result<(), ReportError> {
    let g: Vec<f64> = generations.iter().map(|r| f64::from(r.0)).collect();
    let best: Vec<f64> = generations.iter().map(|r| r.1).collect();
    let mean: Vec<f64> = generations.iter().map(|r| r.2).collect();
    let all: Vec<f64> = best
        .iter()
        .chain(&mean)
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let use_log = lo > 0.0 && hi / lo > 100.0;
    render(path, |root| {
        let area = titled(root, "Tuning: cost per generation")?;
        let mut p = Panel::new(
            format!("{} generations", generations.len()),
            if use_log { "cost, log scale" } else { "cost" },
        );
        p.x_desc = "generation".to_string();
        p.curves
            .push(Curve::new("mean cost of the swarm", &g, &mean, ORANGE));
        p.curves
            .push(Curve::new("best cost so far", &g, &best, BLUE).width(3));
        let x = span(g.iter());
        if use_log {
            log_y(&area, &p, x, (lo / 2.0)..(hi * 2.0))
        } else {
            linear(&area, &p, x, span(all.iter()))
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("nbeam-fig-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    /// Width and height from a PNG's IHDR chunk.
    fn png_size(path: &Path) -> (u32, u32) {
        let bytes = std::fs::read(path).expect("figure written");
        assert!(
            bytes.len() > 10_000,
            "{} is only {} bytes",
            path.display(),
            bytes.len()
        );
        assert_eq!(
            &bytes[..8],
            b"\x89PNG\r\n\x1a\n",
            "{} is not a PNG",
            path.display()
        );
        let be =
            |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        (be(16), be(20))
    }

    /// A decaying oscillation like a stabilised beam, with noise-free truth.
    fn synthetic() -> Trajectory {
        let mut tr = Trajectory::default();
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            let x1 = (-3.0 * t).exp() * (5.0 * t).cos();
            tr.t.push(t);
            tr.x1.push(x1);
            tr.x2
                .push(-3.0 * x1 - 5.0 * (-3.0 * t).exp() * (5.0 * t).sin());
            tr.d.push(0.1 * t.sin());
            tr.y.push(x1 + 0.01 * ((k * 7919) % 13) as f64 / 13.0);
            tr.x1_hat.push(x1 * 1.01);
            tr.x2_hat.push(tr.x2[k] * 0.99);
            tr.k1_hat.push(97.4 - 77.4 * (-50.0 * t).exp());
            tr.u_c.push(40.0 * (-2.0 * t).exp() * (7.0 * t).sin());
            tr.u.push(tr.u_c[k].clamp(-30.0, 10.0));
            tr.d_hat.push(0.0);
            tr.s.push(0.0);
            tr.s2.push(12.0 * (-4.0 * t).exp() - 1e-3);
        }
        tr
    }

    fn info() -> FigureInfo {
        FigureInfo {
            label: "synthetic".to_string(),
            settling_band: 1e-2,
            settling_time: Some(1.5),
            sliding_band: 1e-2,
            prescribed_time_bound: Some(2.0),
            sliding_time: Some(1.2),
            saturation: Some((-30.0, 10.0)),
            k1_true: Some(97.4),
        }
    }

    #[test]
    fn every_figure_writes_a_png_of_the_right_size() {
        let dir = scratch("all");
        let tr = synthetic();
        let info = info();
        type Draw = fn(&Trajectory, &FigureInfo, &Path) -> Result<(), ReportError>;
        let figures: [(&str, Draw); 6] = [
            ("states", plot_states),
            ("phase", plot_phase),
            ("control", plot_control),
            ("deflection", plot_deflection),
            ("sliding", plot_sliding),
            ("estimates", plot_estimates),
        ];
        for (name, draw) in figures {
            let path = dir.join(format!("{name}.png"));
            draw(&tr, &info, &path).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(png_size(&path), SIZE, "{name}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn timing_histograms_write_a_png_of_the_right_size() {
        let dir = scratch("timing");
        let timing = Timing {
            loop_latency_us: (0..2000).map(|k| 80.0 + (k % 97) as f64 * 3.0).collect(),
            tick_lateness_us: (0..2000).map(|k| (k % 50) as f64 * 20.0).collect(),
        };
        let path = dir.join("timing.png");
        plot_timing(&timing, &info(), ["plant: p50 90 µs", ""], &path).expect("draws");
        assert_eq!(png_size(&path), SIZE);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn cost_history_writes_a_png_of_the_right_size() {
        let dir = scratch("cost");
        let generations: Vec<(u32, f64, f64)> = (0..40)
            .map(|g| {
                (
                    g,
                    1000.0 / (1.0 + f64::from(g)),
                    5000.0 / (1.0 + 0.5 * f64::from(g)),
                )
            })
            .collect();
        for (name, data) in [("log", generations.clone()), ("flat", vec![(0, 1.0, 1.0)])] {
            let path = dir.join(format!("{name}.png"));
            plot_cost_history(&data, &path).expect("draws");
            assert_eq!(png_size(&path), SIZE, "{name}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn figures_survive_empty_and_non_finite_data() {
        let dir = scratch("degenerate");
        let mut tr = Trajectory::default();
        let info = FigureInfo {
            settling_band: 1e-3,
            sliding_band: 1e-3,
            ..FigureInfo::default()
        };
        plot_states(&tr, &info, &dir.join("empty.png")).expect("empty");
        tr.t = vec![0.0, 1e-3];
        for v in [
            &mut tr.x1,
            &mut tr.x2,
            &mut tr.y,
            &mut tr.x1_hat,
            &mut tr.x2_hat,
            &mut tr.k1_hat,
            &mut tr.u_c,
            &mut tr.u,
            &mut tr.s2,
        ] {
            *v = vec![f64::NAN, 0.0];
        }
        plot_states(&tr, &info, &dir.join("nan.png")).expect("nan");
        plot_deflection(&tr, &info, &dir.join("nan-w.png")).expect("nan");
        plot_sliding(&tr, &info, &dir.join("nan-s.png")).expect("nan");
        let _ = std::fs::remove_dir_all(&dir);
    }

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
