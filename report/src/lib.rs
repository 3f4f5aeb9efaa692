//! Run reports: the typed run summary and its text, the figures of a run
//! directory (PNG), an `index.html` that shows them beside the summary, and
//! the export of `run.mcap` back to CSV.
//!
//! Everything here reads only the run directory (`scenario.toml`,
//! `trajectory.csv`, `summary.json`, the per-topic CSVs or `run.mcap`), so a
//! report can be regenerated at any time with `supervisor report RUN_DIR`.

pub mod data;
mod error;
pub mod export;
pub mod figures;
mod generate;
pub mod html;
pub mod summary;

use std::path::PathBuf;

use nbeam_shared::config::{ControllerKind, EstimatorKind};
use nbeam_shared::Scenario;

pub use error::ReportError;
pub use figures::{plot_cost_history, FigureInfo};
pub use generate::generate;
pub use summary::RunSummary;

/// Where the figures go inside a run directory.
pub const FIGURES_DIR: &str = "figures";

/// One figure of a report.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name inside `figures/`.
    pub file: String,
    pub title: String,
    /// What the figure shows, for the page.
    pub caption: String,
}

/// What [`generate`] wrote.
#[derive(Debug, Clone)]
pub struct Report {
    pub index: PathBuf,
    pub figures: Vec<Figure>,
    /// Things the report could not show, one sentence each.
    pub notes: Vec<String>,
}

/// The run's mode: the summary's (`inproc` for `simulate`), else the scenario's.
fn mode_of<'a>(scenario: &'a Scenario, summary: Option<&'a RunSummary>) -> &'a str {
    summary.map_or(scenario.pipeline.mode.as_str(), |s| s.mode.as_str())
}

/// The scenario's name, laws and mode, for headings.
fn describe(s: &Scenario, mode: &str) -> String {
    let law = match (s.controller.kind, s.estimator.kind) {
        (ControllerKind::Tsmc, EstimatorKind::Measured) => "observer + TSMC",
        (ControllerKind::TsmcSaturated, EstimatorKind::Measured) => "observer + saturated TSMC",
        (ControllerKind::TsmcSaturated, EstimatorKind::Ekf) => "EKF + saturated TSMC",
        (ControllerKind::Tsmc, EstimatorKind::Ekf) => "EKF + TSMC",
        (ControllerKind::Smc, EstimatorKind::Measured) => "SMC",
        (ControllerKind::Smc, EstimatorKind::Ekf) => "EKF + SMC",
    };
    format!("{} ({law}, {mode})", s.name)
}

/// The figures' annotations from the scenario, the summary (where the run
/// left one) and the trajectory.
pub fn figure_info(
    scenario: &Scenario,
    summary: Option<&RunSummary>,
    tr: &data::Trajectory,
) -> FigureInfo {
    let band = scenario.metrics.settling_band;
    let bound = summary
        .and_then(|s| s.metrics.as_ref()?.prescribed_time_bound)
        .or_else(|| {
            let surface = scenario.controller.surface.as_ref()?;
            if scenario.controller.kind == ControllerKind::Smc {
                return None;
            }
            let s2_0 = tr.s2.first().copied().filter(|v| v.is_finite())?;
            Some(nbeam_shared::Lemma1::for_surface(surface).bound(0.0, 0.5 * s2_0 * s2_0))
        });
    FigureInfo {
        label: describe(scenario, mode_of(scenario, summary)),
        settling_band: band,
        settling_time: tr.settling_time(band),
        sliding_band: scenario.metrics.sliding_band,
        prescribed_time_bound: bound,
        sliding_time: tr.entry_time(&tr.s2, scenario.metrics.sliding_band),
        saturation: scenario.plant.saturation.map(|s| (s.u_min, s.u_max)),
        k1_true: Some(scenario.model.coefficients().k1),
    }
}
