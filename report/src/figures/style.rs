//! The look every figure shares: fonts, colours, the grid, dashed reference
//! lines and the legend box.

use plotters::chart::MeshStyle;
use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::CoordTranslate;
use plotters::prelude::*;

use super::scales::{fmt_log_tick, fmt_tick};
use super::DynResult;

pub const FONT: &str = "sans-serif";
pub const TITLE_FONT: u32 = 26;
pub const CAPTION_FONT: u32 = 19;
const LABEL_FONT: u32 = 15;
const DESC_FONT: u32 = 17;
const LEGEND_FONT: u32 = 15;

pub const BLUE: RGBColor = RGBColor(31, 119, 180);
pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
pub const GREEN: RGBColor = RGBColor(44, 160, 44);
pub const RED: RGBColor = RGBColor(214, 39, 40);
pub const PURPLE: RGBColor = RGBColor(148, 103, 189);
pub const GRAY: RGBColor = RGBColor(150, 150, 150);
pub const DARK: RGBColor = RGBColor(60, 60, 60);

pub const T_AXIS: &str = "t (dimensionless)";

/// The axes' fonts and the grid's lines.
pub fn axes<'m, 'a, 'b, X, Y, DB>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB>
where
    X: Ranged,
    Y: Ranged,
    DB: DrawingBackend,
{
    mesh.label_style((FONT, LABEL_FONT))
        .axis_desc_style((FONT, DESC_FONT))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
}

/// How an axis is scaled, and so how its ticks are labelled.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    Linear,
    Log,
}

impl Scale {
    fn tick_label(self) -> &'static dyn Fn(&f64) -> String {
        match self {
            Scale::Linear => &|v| fmt_tick(*v),
            Scale::Log => &|v| fmt_log_tick(*v),
        }
    }
}

/// Draw the axes, each with its description and tick labels, in the fonts
/// and with the grid of [`axes`].
pub fn draw_axes<X, Y>(
    mesh: &mut MeshStyle<'_, '_, X, Y, BitMapBackend<'_>>,
    (x_desc, x_scale): (&str, Scale),
    (y_desc, y_scale): (&str, Scale),
) -> DynResult
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(x_scale.tick_label())
        .y_label_formatter(y_scale.tick_label());
    axes(mesh).draw()?;
    Ok(())
}

/// The legend box of the labelled series.
pub fn legend<'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, CT>,
    position: SeriesLabelPosition,
) -> DynResult {
    chart
        .configure_series_labels()
        .position(position)
        .label_font((FONT, LEGEND_FONT))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .draw()?;
    Ok(())
}

/// A dashed reference line from `a` to `b`.
pub fn dashed(
    a: (f64, f64),
    b: (f64, f64),
    color: RGBColor,
) -> DashedLineSeries<std::vec::IntoIter<(f64, f64)>, i32> {
    DashedLineSeries::new(vec![a, b], 8, 5, color.stroke_width(2))
}

/// The legend's sample of a dashed reference line.
pub fn dashed_key(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], color.stroke_width(2))
}

/// The legend's sample of a curve.
pub fn line_key(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
}

/// A legend line with no sample, for a note.
pub fn no_key((x, y): (i32, i32)) -> Circle<(i32, i32), i32> {
    Circle::new((x + 4, y), 0, WHITE.filled())
}
