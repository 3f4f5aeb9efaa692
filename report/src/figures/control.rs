//! Fig. 3c/4c/7c: the requested and the applied control input.

use std::path::Path;

use super::panel::{linear, mark, Curve, Panel};
use super::scales::{fmt_tick, span, time_span};
use super::style::{BLUE, ORANGE, PURPLE, RED};
use super::{render, titled, FigureInfo};
use crate::data::Trajectory;
use crate::ReportError;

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
