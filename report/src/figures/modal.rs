//! The energy of each mode of an N-mode beam over time.

use std::path::Path;

use super::panel::{log_y, Curve, Panel};
use super::scales::{log_span, time_span};
use super::style::{BLUE, DARK, GRAY, GREEN, ORANGE, PURPLE, RED};
use super::{render, titled};
use crate::ReportError;

const COLOURS: [plotters::style::RGBColor; 8] =
    [BLUE, ORANGE, GREEN, RED, PURPLE, DARK, GRAY, BLUE];

/// `E_n(t) = (Q̇_n² + K1_n Q_n²) / 2` of each of the first `modes` modes,
/// on a log scale, from samples `energy[k][n]` at `t[k]`.
pub fn plot_modal_energy(
    t: &[f64],
    energy: &[[f64; 8]],
    modes: usize,
    label: &str,
    path: &Path,
) -> Result<(), ReportError> {
    let modes = modes.min(8);
    let columns: Vec<Vec<f64>> = (0..modes)
        .map(|n| energy.iter().map(|e| e[n]).collect())
        .collect();
    render(path, |root| {
        let area = titled(root, &format!("{label}: modal energies, {modes} modes"))?;
        let mut p = Panel::new(
            "E_n = (Q̇_n² + K1_n Q_n²)/2, log scale",
            "E_n (dimensionless)",
        );
        for (n, ys) in columns.iter().enumerate() {
            p.curves
                .push(Curve::new(format!("mode {}", n + 1), t, ys, COLOURS[n]).width(1));
        }
        let all = columns.iter().flatten();
        let floor = 1e-12
            * columns
                .first()
                .and_then(|c| c.first())
                .copied()
                .unwrap_or(1.0)
                .max(1e-300);
        log_y(&area, &p, time_span(t), log_span(all, floor))?;
        Ok(())
    })
}
