//! Run reports: the figures of a run directory (PNG), an `index.html` that
//! shows them beside the summary, and the export of `run.mcap` back to CSV.
//!
//! Everything here reads only the run directory (`scenario.toml`,
//! `trajectory.csv`, `summary.json`, the per-topic CSVs or `run.mcap`), so a
//! report can be regenerated at any time with `supervisor report RUN_DIR`.

pub mod data;
pub mod export;
pub mod figures;
pub mod html;

use std::path::{Path, PathBuf};

use nbeam_logger::mcap_log as logger_mcap;
use nbeam_shared::config::{ControllerKind, EstimatorKind};
use nbeam_shared::{ConfigError, Scenario};

pub use figures::{plot_cost_history, FigureInfo};

/// Where the figures go inside a run directory.
pub const FIGURES_DIR: &str = "figures";

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("reading {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {message}")]
    Csv {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    Json { path: PathBuf, message: String },
    #[error(transparent)]
    Scenario(#[from] ConfigError),
    #[error("drawing {path}: {message} (are fonts installed? the figures need fontconfig and a sans-serif font such as fonts-dejavu-core)")]
    Plot { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error("{dir} is not a run directory: {missing} is missing ({hint})")]
    NotARun {
        dir: PathBuf,
        missing: &'static str,
        hint: &'static str,
    },
}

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
fn mode_of<'a>(scenario: &'a Scenario, summary: Option<&'a serde_json::Value>) -> &'a str {
    summary
        .and_then(|s| s["mode"].as_str())
        .unwrap_or(scenario.pipeline.mode.as_str())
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
    summary: Option<&serde_json::Value>,
    tr: &data::Trajectory,
) -> FigureInfo {
    let band = scenario.metrics.settling_band;
    let bound = summary
        .and_then(|s| s["metrics"]["prescribed_time_bound"].as_f64())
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
        k1_true: Some(crate::coefficients(scenario).k1),
    }
}

fn read_summary(dir: &Path) -> Result<Option<serde_json::Value>, ReportError> {
    let path = dir.join("summary.json");
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|source| ReportError::Read {
        path: path.clone(),
        source,
    })?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| ReportError::Json {
            path,
            message: format!("not valid JSON ({e}); delete it to report without it"),
        })
}

/// The trajectory from `trajectory.csv`, or joined from `run.mcap` when the
/// CSV is missing.
fn read_trajectory(dir: &Path, notes: &mut Vec<String>) -> Result<data::Trajectory, ReportError> {
    let csv = dir.join("trajectory.csv");
    if csv.exists() {
        return data::read_trajectory(&csv);
    }
    let mcap = dir.join(logger_mcap::FILE_NAME);
    if mcap.exists() {
        let contents = export::read_mcap(&mcap)?;
        if let Some(why) = &contents.truncated {
            notes.push(format!("run.mcap is incomplete: {why}"));
        }
        notes.push("trajectory.csv is missing; the figures are from run.mcap".to_string());
        let mut tr = data::Trajectory::default();
        for r in export::join(&contents) {
            tr.push(&r);
        }
        return Ok(tr);
    }
    Err(ReportError::NotARun {
        dir: dir.to_path_buf(),
        missing: "trajectory.csv",
        hint: "`supervisor run` and `supervisor simulate --report DIR` write one",
    })
}

/// Percentiles from the summary as one line, e.g. for the timing figure.
fn percentiles_note(summary: Option<&serde_json::Value>, key: &str, what: &str) -> String {
    let Some(p) = summary.map(|s| &s["pipeline"][key]) else {
        return String::new();
    };
    if p["count"].as_u64().unwrap_or(0) == 0 {
        return String::new();
    }
    let f = |k: &str| p[k].as_f64().map_or("–".to_string(), |v| format!("{v:.0}"));
    format!(
        "{what}: p50 {} p99 {} max {} µs",
        f("p50"),
        f("p99"),
        f("max")
    )
}

/// Regenerate the figures into `dir/figures/` and write `dir/index.html`.
pub fn generate(dir: &Path) -> Result<Report, ReportError> {
    let scenario_path = dir.join("scenario.toml");
    if !scenario_path.exists() {
        return Err(ReportError::NotARun {
            dir: dir.to_path_buf(),
            missing: "scenario.toml",
            hint: "give the directory `supervisor run` printed",
        });
    }
    let scenario = Scenario::load(&scenario_path)?;
    let summary = read_summary(dir)?;
    let mut notes = Vec::new();
    let tr = read_trajectory(dir, &mut notes)?;
    if tr.is_empty() {
        notes.push("the trajectory has no periods: the figures are empty".to_string());
    }
    let info = figure_info(&scenario, summary.as_ref(), &tr);
    let fig_dir = dir.join(FIGURES_DIR);
    std::fs::create_dir_all(&fig_dir).map_err(|source| ReportError::Write {
        path: fig_dir.clone(),
        source,
    })?;

    let band = info.settling_band;
    let ts_text = match info.settling_time {
        Some(ts) => format!(
            "|x1| enters the settling band {band:e} for good at t_s = {ts:.3} (dashed red line)"
        ),
        None => format!(
            "|x1| is outside the settling band {band:e} at the end of the run, so there is no t_s"
        ),
    };
    let mut figures = Vec::new();
    type Draw = fn(&data::Trajectory, &FigureInfo, &Path) -> Result<(), ReportError>;
    let mut plan: Vec<(&str, &str, String, Draw)> = vec![
        (
            "states.png",
            "States (Figs. 3a, 4a, 7a)",
            format!("x1 and x2 over time; the bottom panel shows |x1| on a log scale, where {ts_text}."),
            figures::plot_states,
        ),
        (
            "phase.png",
            "Phase plane (Figs. 3b, 4b, 7b)",
            "The trajectory (x1, x2) from the initial state (green) to the end (red cross).".to_string(),
            figures::plot_phase,
        ),
        (
            "control.png",
            "Control input (Figs. 3c, 4c, 7c)",
            match info.saturation {
                Some((lo, hi)) => format!("The requested u_c and the applied u, clipped to [{lo}, {hi}] by the plant's saturation (dashed lines); the lower panel zooms on the first tenth of the run."),
                None => "The requested u_c and the applied u (equal without saturation); the lower panel zooms on the first tenth of the run.".to_string(),
            },
            figures::plot_control,
        ),
        (
            "deflection.png",
            "Deflection of the beam (Figs. 3d, 4d, 7d)",
            "w(x, t) = Q(t) sin(πx) with Q = x1: one Galerkin mode of the beam, as a heat map over the beam's length and time.".to_string(),
            figures::plot_deflection,
        ),
        (
            "sliding.png",
            "Sliding variable s2 (Fig. 5)",
            format!(
                "s2 over time, and |s2| on a log scale with the sliding band {:e}{}.",
                info.sliding_band,
                if info.prescribed_time_bound.is_some() { " and Lemma 1's bound on the reaching time (dashed purple)" } else { "" }
            ),
            figures::plot_sliding,
        ),
    ];
    if scenario.estimator.kind == EstimatorKind::Ekf {
        plan.push((
            "estimates.png",
            "EKF estimates (Fig. 6)",
            format!(
                "x̂1 and x̂2 against the true states (and the noisy output y), and K̂1 against the true K1 = {}.",
                info.k1_true.unwrap_or(f64::NAN)
            ),
            figures::plot_estimates,
        ));
    }
    for (file, title, caption, draw) in plan {
        draw(&tr, &info, &fig_dir.join(file))?;
        figures.push(Figure {
            file: file.to_string(),
            title: title.to_string(),
            caption,
        });
    }

    if mode_of(&scenario, summary.as_ref()) == "realtime" {
        let (m, c) = (dir.join("measurement.csv"), dir.join("command.csv"));
        if m.exists() && c.exists() {
            let timing = data::read_timing(&m, &c, scenario.timing.ts)?;
            let notes_lines = [
                percentiles_note(
                    summary.as_ref(),
                    "loop_latency_us",
                    "plant's own (command received)",
                ),
                percentiles_note(
                    summary.as_ref(),
                    "tick_lateness_us",
                    "plant's own (from the schedule)",
                ),
            ];
            let file = "timing.png";
            figures::plot_timing(
                &timing,
                &info,
                [notes_lines[0].as_str(), notes_lines[1].as_str()],
                &fig_dir.join(file),
            )?;
            figures.push(Figure {
                file: file.to_string(),
                title: "Real-time timing".to_string(),
                caption: "Histograms (log scales) from the logged stamps. Loop latency = command k's stamp − measurement k's stamp, for every period: it leaves out the plant's wake-up for the command, and it includes the commands that missed their deadline, which the plant's own histogram (its percentiles are in the legend) does not count. Tick lateness = stamp_k − k·Ts, measured from the earliest tick, so the least late tick is 0 and the timer slack of that tick is not seen.".to_string(),
            });
        } else {
            notes.push(
                "measurement.csv or command.csv is missing: no timing histograms".to_string(),
            );
        }
    }

    let index = dir.join("index.html");
    let page = html::page(&scenario, summary.as_ref(), &figures, &notes, dir);
    std::fs::write(&index, page).map_err(|source| ReportError::Write {
        path: index.clone(),
        source,
    })?;
    Ok(Report {
        index,
        figures,
        notes,
    })
}
