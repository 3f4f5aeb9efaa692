//! A panel: curves of signals over time, dashed reference lines, linear or
//! logarithmic axes, and a legend that does not cover the data.

use std::ops::Range;

use plotters::chart::SeriesAnno;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::scales::points;
use super::style::{self, Scale, CAPTION_FONT, FONT, T_AXIS};
use super::{Area, DynResult};

type Chart<'a, X, Y> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>;

/// One curve of a panel.
pub struct Curve<'a> {
    label: String,
    xs: &'a [f64],
    ys: &'a [f64],
    color: RGBColor,
    width: u32,
    /// Plot `|y|` (for log axes).
    abs: bool,
}

impl<'a> Curve<'a> {
    pub fn new(label: impl Into<String>, xs: &'a [f64], ys: &'a [f64], color: RGBColor) -> Self {
        Curve {
            label: label.into(),
            xs,
            ys,
            color,
            width: 2,
            abs: false,
        }
    }
    pub fn width(mut self, w: u32) -> Self {
        self.width = w;
        self
    }
    pub fn abs(mut self) -> Self {
        self.abs = true;
        self
    }
}

/// A horizontal or vertical reference line.
pub struct Mark {
    pub label: String,
    pub at: f64,
    pub color: RGBColor,
}

pub fn mark(label: impl Into<String>, at: f64, color: RGBColor) -> Mark {
    Mark {
        label: label.into(),
        at,
        color,
    }
}

/// One chart: curves, reference lines, axes.
pub struct Panel<'a> {
    pub caption: String,
    pub x_desc: String,
    pub y_desc: String,
    pub curves: Vec<Curve<'a>>,
    pub hmarks: Vec<Mark>,
    pub vmarks: Vec<Mark>,
    pub legend: SeriesLabelPosition,
    /// Extend the y axis upwards so an upper legend does not cover the data.
    pub headroom: bool,
}

impl<'a> Panel<'a> {
    pub fn new(caption: impl Into<String>, y_desc: impl Into<String>) -> Self {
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

fn draw_panel<X, Y>(area: &Area, p: &Panel, x: X, y: Y, scales: (Scale, Scale)) -> DynResult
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
    style::draw_axes(
        &mut chart.configure_mesh(),
        (&p.x_desc, scales.0),
        (&p.y_desc, scales.1),
    )?;
    let curves_labelled = draw_curves(&mut chart, &p.curves, scales.1)?;
    let marks_labelled = draw_marks(&mut chart, &p.hmarks, &p.vmarks)?;
    if curves_labelled || marks_labelled {
        style::legend(&mut chart, p.legend.clone())?;
    }
    Ok(())
}

/// Draw the curves; whether any has a label.
fn draw_curves<X, Y>(chart: &mut Chart<'_, X, Y>, curves: &[Curve], y: Scale) -> DynResult<bool>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let floor = chart.y_range().start;
    let mut labelled = false;
    for c in curves {
        let ys: Vec<f64> = if c.abs {
            c.ys.iter().map(|v| v.abs()).collect()
        } else {
            c.ys.to_vec()
        };
        let pts: Vec<(f64, f64)> = points(c.xs, &ys, 4000)
            .into_iter()
            .map(|(px, py)| {
                // Keep log axes finite: zeros sit on the floor.
                (px, if y == Scale::Log { py.max(floor) } else { py })
            })
            .collect();
        let series = chart.draw_series(LineSeries::new(pts, c.color.stroke_width(c.width)))?;
        labelled |= legend_entry(series, &c.label, style::line_key(c.color));
    }
    Ok(labelled)
}

/// Draw the horizontal, then the vertical reference lines across the
/// chart; whether any has a label.
fn draw_marks<X, Y>(
    chart: &mut Chart<'_, X, Y>,
    hmarks: &[Mark],
    vmarks: &[Mark],
) -> DynResult<bool>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let horizontal = hmarks
        .iter()
        .map(|m| (((xr.start, m.at), (xr.end, m.at)), m));
    let vertical = vmarks
        .iter()
        .map(|m| (((m.at, yr.start), (m.at, yr.end)), m));
    let mut labelled = false;
    for ((a, b), m) in horizontal.chain(vertical) {
        let series = chart.draw_series(style::dashed(a, b, m.color))?;
        labelled |= legend_entry(series, &m.label, style::dashed_key(m.color));
    }
    Ok(labelled)
}

/// Give a series its entry in the legend where it has a label; whether it
/// has one.
fn legend_entry<'a>(
    series: &mut SeriesAnno<'a, BitMapBackend<'_>>,
    label: &str,
    key: impl Fn((i32, i32)) -> PathElement<(i32, i32)> + 'a,
) -> bool {
    if label.is_empty() {
        return false;
    }
    series.label(label).legend(key);
    true
}

/// A panel on linear axes.
pub fn linear(area: &Area, p: &Panel, x: Range<f64>, y: Range<f64>) -> DynResult {
    let y = y.start..y.end + p.headroom() * (y.end - y.start);
    let (x, y): (RangedCoordf64, RangedCoordf64) = (x.into(), y.into());
    draw_panel(area, p, x, y, (Scale::Linear, Scale::Linear))
}

/// A panel with a logarithmic y axis.
pub fn log_y(area: &Area, p: &Panel, x: Range<f64>, y: Range<f64>) -> DynResult {
    let y = y.start..y.end * (y.end / y.start).powf(p.headroom());
    draw_panel(area, p, x, y.log_scale(), (Scale::Linear, Scale::Log))
}

/// A panel with a logarithmic time axis, without headroom.
pub fn log_x(area: &Area, p: &Panel, x: Range<f64>, y: Range<f64>) -> DynResult {
    draw_panel(
        area,
        p,
        x.log_scale(),
        RangedCoordf64::from(y),
        (Scale::Log, Scale::Linear),
    )
}
