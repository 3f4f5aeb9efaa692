//! Fig. 6: the EKF's estimates against the truth.

use std::path::Path;

use plotters::prelude::SeriesLabelPosition;

use super::panel::{linear, log_x, mark, Curve, Panel};
use super::scales::{span, time_span};
use super::style::{BLUE, GRAY, ORANGE, T_AXIS};
use super::{render, titled, FigureInfo};
use crate::data::Trajectory;
use crate::ReportError;

/// Fig. 6: the EKF's estimates `x̂1`, `x̂2` and `K̂1` against the truth
/// (and `y`, the noisy output the filter sees).
pub fn plot_estimates(tr: &Trajectory, info: &FigureInfo, path: &Path) -> Result<(), ReportError> {
    render(path, |root| {
        let area = titled(root, &format!("{}: EKF estimates", info.label))?;
        let panels = area.split_evenly((3, 1));
        let t = time_span(&tr.t);

        let measured = Curve::new("y = x1 + v, measured", &tr.t, &tr.y, GRAY).width(1);
        let (p, values) = state_panel("x1", &tr.t, &tr.x1, &tr.x1_hat, Some(measured));
        linear(&panels[0], &p, t.clone(), span(values.iter()))?;
        let (p, values) = state_panel("x2", &tr.t, &tr.x2, &tr.x2_hat, None);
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
        log_x(&panels[2], &p, log_t, span(values.iter()))?;
        Ok(())
    })
}

/// A state's panel: the EKF's estimate over the truth (and over `under`,
/// drawn first), and the values its y axis must cover.
fn state_panel<'a>(
    name: &str,
    t: &'a [f64],
    truth: &'a [f64],
    estimate: &'a [f64],
    under: Option<Curve<'a>>,
) -> (Panel<'a>, Vec<f64>) {
    let mut p = Panel::new(format!("{name}: estimate against truth"), name);
    p.curves.extend(under);
    p.curves
        .push(Curve::new(format!("{name}, true"), t, truth, BLUE).width(3));
    p.curves
        .push(Curve::new(format!("{name} estimated by the EKF"), t, estimate, ORANGE).width(1));
    let values = truth.iter().chain(estimate).copied().collect();
    (p, values)
}
