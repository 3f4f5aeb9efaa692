//! Fig. 5: the sliding variable `s2`, the sliding band and Lemma 1's bound.

use std::path::Path;

use super::panel::{linear, log_y, mark, Curve, Panel};
use super::scales::{log_span, span, time_span};
use super::style::{BLUE, GRAY, GREEN, PURPLE};
use super::{render, titled, FigureInfo};
use crate::data::Trajectory;
use crate::ReportError;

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
