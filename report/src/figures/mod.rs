//! The run's figures as PNG files, equivalents of the paper's Figs. 3-7:
//! states, phase plane, control input, deflection of the beam, sliding
//! variable, the EKF's estimates, and the timing of real-time runs.
//!
//! Every function draws from plain data, so the tests (and the tuner's cost
//! history) can call them without a run directory. Time is labelled
//! dimensionless, as in the paper's model (47).

mod control;
mod cost;
mod deflection;
mod estimates;
mod modal;
mod panel;
mod phase;
mod scales;
mod sliding;
mod states;
mod style;
mod timing;

use std::error::Error;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::ReportError;

pub use control::plot_control;
pub use cost::plot_cost_history;
pub use deflection::{plot_deflection, plot_modal_deflection};
pub use estimates::plot_estimates;
pub use modal::plot_modal_energy;
pub use phase::plot_phase;
pub use sliding::plot_sliding;
pub use states::plot_states;
pub use timing::plot_timing;

/// Size of every figure, pixels.
pub const SIZE: (u32, u32) = (1200, 800);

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

/// Draw into a white PNG of [`SIZE`] at `path`.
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

/// The figure's area below its title.
fn titled<'a>(root: &Area<'a>, title: &str) -> DynResult<Area<'a>> {
    Ok(root.titled(
        title,
        (style::FONT, style::TITLE_FONT)
            .into_font()
            .style(FontStyle::Bold),
    )?)
}

#[cfg(test)]
mod tests;
