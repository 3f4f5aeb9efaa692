//! Fig. 3a/4a/7a: the states, and `|x1|` against the settling band.

use std::path::Path;

use super::panel::{linear, log_y, mark, Curve, Mark, Panel};
use super::scales::{log_span, span, time_span};
use super::style::{BLUE, GRAY, GREEN, ORANGE, RED};
use super::{render, titled, FigureInfo};
use crate::data::Trajectory;
use crate::ReportError;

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
