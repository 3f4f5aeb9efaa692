//! Fig. 3b/4b/7b: the trajectory in the phase plane.

use std::path::Path;

use plotters::prelude::*;

use super::scales::{fmt_tick, path_points, span};
use super::style::{self, Scale, BLUE, GREEN, RED};
use super::{render, titled, FigureInfo};
use crate::data::Trajectory;
use crate::ReportError;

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
        style::draw_axes(
            &mut chart.configure_mesh(),
            ("x1 (dimensionless)", Scale::Linear),
            ("x2 (dimensionless)", Scale::Linear),
        )?;
        chart
            .draw_series(LineSeries::new(
                path_points(x1, x2, 20_000),
                BLUE.stroke_width(1),
            ))?
            .label("trajectory (x1(t), x2(t))")
            .legend(style::line_key(BLUE));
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
        style::legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}
