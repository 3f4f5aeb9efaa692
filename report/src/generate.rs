//! [`generate`]: a run directory's figures and its page.

use std::path::Path;

use nbeam_logger::mcap_log as logger_mcap;
use nbeam_shared::config::EstimatorKind;
use nbeam_shared::node::Percentiles;
use nbeam_shared::Scenario;

use crate::data::{self, Trajectory};
use crate::summary::{PipelineStats, RunSummary};
use crate::{export, figure_info, figures, html, mode_of};
use crate::{Figure, FigureInfo, Report, ReportError, FIGURES_DIR};

/// What a report is made from.
struct Run {
    scenario: Scenario,
    summary: Option<RunSummary>,
    trajectory: Trajectory,
    /// The samples of `run.mcap`, when the figures come from it.
    log: Option<export::McapContents>,
    info: FigureInfo,
    /// Things the report cannot show, so far.
    notes: Vec<String>,
}

impl Run {
    fn load(dir: &Path) -> Result<Run, ReportError> {
        let scenario_path = dir.join("scenario.toml");
        if !scenario_path.exists() {
            return Err(ReportError::NotARun {
                dir: dir.to_path_buf(),
                missing: "scenario.toml",
                hint: "give the directory `supervisor run` printed",
            });
        }
        let scenario = Scenario::load(&scenario_path)?;
        let summary = RunSummary::read(dir)?;
        let mut notes = Vec::new();
        let (trajectory, log) = read_trajectory(dir, &mut notes)?;
        if trajectory.is_empty() {
            notes.push("the trajectory has no periods: the figures are empty".to_string());
        }
        let info = figure_info(&scenario, summary.as_ref(), &trajectory);
        Ok(Run {
            scenario,
            summary,
            trajectory,
            log,
            info,
            notes,
        })
    }
}

/// Regenerate the figures into `dir/figures/` and write `dir/index.html`.
pub fn generate(dir: &Path) -> Result<Report, ReportError> {
    let mut run = Run::load(dir)?;
    let fig_dir = dir.join(FIGURES_DIR);
    std::fs::create_dir_all(&fig_dir).map_err(ReportError::writing(&fig_dir))?;
    let mut figures = Vec::new();
    for planned in plan(&run.scenario, &run.info) {
        (planned.draw)(&run.trajectory, &run.info, &fig_dir.join(planned.file))?;
        figures.push(planned.figure);
    }
    if mode_of(&run.scenario, run.summary.as_ref()) == "realtime" {
        match draw_timing(dir, &run, &fig_dir)? {
            Some(f) => figures.push(f),
            None => run.notes.push(
                "no measurements and commands (run.mcap, or measurement.csv and command.csv): no timing histograms".to_string(),
            ),
        }
    }
    let index = dir.join("index.html");
    let page = html::page(
        &run.scenario,
        run.summary.as_ref(),
        &figures,
        &run.notes,
        dir,
    );
    std::fs::write(&index, page).map_err(ReportError::writing(&index))?;
    Ok(Report {
        index,
        figures,
        notes: run.notes,
    })
}

/// The trajectory from `trajectory.csv` where the run wrote one (an
/// in-process run, or `pipeline.csv = true`), else joined from `run.mcap`,
/// whose samples are returned too.
fn read_trajectory(
    dir: &Path,
    notes: &mut Vec<String>,
) -> Result<(Trajectory, Option<export::McapContents>), ReportError> {
    let csv = dir.join("trajectory.csv");
    if csv.exists() {
        return Ok((data::read_trajectory(&csv)?, None));
    }
    let mcap = dir.join(logger_mcap::FILE_NAME);
    if mcap.exists() {
        let contents = export::read_mcap(&mcap)?;
        if let Some(why) = &contents.truncated {
            notes.push(format!("run.mcap is incomplete: {why}"));
        }
        let mut tr = Trajectory::default();
        for r in export::join(&contents) {
            tr.push(&r);
        }
        return Ok((tr, Some(contents)));
    }
    Err(ReportError::NotARun {
        dir: dir.to_path_buf(),
        missing: "trajectory.csv",
        hint: "`supervisor run` and `supervisor simulate --report DIR` write one",
    })
}

type Draw = fn(&Trajectory, &FigureInfo, &Path) -> Result<(), ReportError>;

/// A figure of the trajectory to draw.
struct Planned {
    file: &'static str,
    draw: Draw,
    figure: Figure,
}

fn planned(file: &'static str, title: &str, caption: String, draw: Draw) -> Planned {
    Planned {
        file,
        draw,
        figure: Figure {
            file: file.to_string(),
            title: title.to_string(),
            caption,
        },
    }
}

/// The figures of the trajectory, in page order: the paper's Figs. 3-5, and
/// Fig. 6 where an EKF estimates the states.
fn plan(scenario: &Scenario, info: &FigureInfo) -> Vec<Planned> {
    let mut plan = vec![
        planned(
            "states.png",
            "States (Figs. 3a, 4a, 7a)",
            states_caption(info),
            figures::plot_states,
        ),
        planned(
            "phase.png",
            "Phase plane (Figs. 3b, 4b, 7b)",
            "The trajectory (x1, x2) from the initial state (green) to the end (red cross).".to_string(),
            figures::plot_phase,
        ),
        planned(
            "control.png",
            "Control input (Figs. 3c, 4c, 7c)",
            control_caption(info),
            figures::plot_control,
        ),
        planned(
            "deflection.png",
            "Deflection of the beam (Figs. 3d, 4d, 7d)",
            "w(x, t) = Q(t) sin(πx) with Q = x1: one Galerkin mode of the beam, as a heat map over the beam's length and time.".to_string(),
            figures::plot_deflection,
        ),
        planned(
            "sliding.png",
            "Sliding variable s2 (Fig. 5)",
            sliding_caption(info),
            figures::plot_sliding,
        ),
    ];
    if scenario.estimator.kind == EstimatorKind::Ekf {
        plan.push(planned(
            "estimates.png",
            "EKF estimates (Fig. 6)",
            format!(
                "x̂1 and x̂2 against the true states (and the noisy output y), and K̂1 against the true K1 = {}.",
                info.k1_true.unwrap_or(f64::NAN)
            ),
            figures::plot_estimates,
        ));
    }
    plan
}

fn states_caption(info: &FigureInfo) -> String {
    let band = info.settling_band;
    let ts_text = match info.settling_time {
        Some(ts) => format!(
            "|x1| enters the settling band {band:e} for good at t_s = {ts:.3} (dashed red line)"
        ),
        None => format!(
            "|x1| is outside the settling band {band:e} at the end of the run, so there is no t_s"
        ),
    };
    format!("x1 and x2 over time; the bottom panel shows |x1| on a log scale, where {ts_text}.")
}

fn control_caption(info: &FigureInfo) -> String {
    match info.saturation {
        Some((lo, hi)) => format!("The requested u_c and the applied u, clipped to [{lo}, {hi}] by the plant's saturation (dashed lines); the lower panel zooms on the first tenth of the run."),
        None => "The requested u_c and the applied u (equal without saturation); the lower panel zooms on the first tenth of the run.".to_string(),
    }
}

fn sliding_caption(info: &FigureInfo) -> String {
    format!(
        "s2 over time, and |s2| on a log scale with the sliding band {:e}{}.",
        info.sliding_band,
        if info.prescribed_time_bound.is_some() {
            " and Lemma 1's bound on the reaching time (dashed purple)"
        } else {
            ""
        }
    )
}

const TIMING_CAPTION: &str = "Histograms (log scales) from the logged stamps. Loop latency = command k's stamp − measurement k's stamp, for every period: it leaves out the plant's wake-up for the command, and it includes the commands that missed their deadline, which the plant's own histogram (its percentiles are in the legend) does not count. Tick lateness = stamp_k − k·Ts, measured from the earliest tick, so the least late tick is 0 and the timer slack of that tick is not seen.";

/// The timing histograms of a real-time run, or `None` when the topics'
/// stamps are missing.
/// Loop latency and tick lateness from the measurements and commands of
/// the per-topic CSV files, else of `run.mcap`; `None` without either.
fn read_timing(dir: &Path, run: &Run) -> Result<Option<data::Timing>, ReportError> {
    let ts = run.scenario.timing.ts;
    let (m, c) = (dir.join("measurement.csv"), dir.join("command.csv"));
    if m.exists() && c.exists() {
        return data::read_timing(&m, &c, ts).map(Some);
    }
    let Some(log) = &run.log else {
        return Ok(None);
    };
    if log.measurements.is_empty() || log.commands.is_empty() {
        return Ok(None);
    }
    let (m_seq, m_stamp): (Vec<u64>, Vec<u64>) =
        log.measurements.iter().map(|m| (m.seq, m.stamp_ns)).unzip();
    let (c_seq, c_stamp): (Vec<u64>, Vec<u64>) =
        log.commands.iter().map(|c| (c.seq, c.stamp_ns)).unzip();
    Ok(Some(data::timing_from_stamps(
        &m_seq, &m_stamp, &c_seq, &c_stamp, ts,
    )))
}

fn draw_timing(dir: &Path, run: &Run, fig_dir: &Path) -> Result<Option<Figure>, ReportError> {
    let Some(timing) = read_timing(dir, run)? else {
        return Ok(None);
    };
    let summary = run.summary.as_ref();
    let notes = [
        percentiles_note(
            summary,
            |p| p.loop_latency_us.as_ref(),
            "plant's own (command received)",
        ),
        percentiles_note(
            summary,
            |p| p.tick_lateness_us.as_ref(),
            "plant's own (from the schedule)",
        ),
    ];
    let file = "timing.png";
    figures::plot_timing(
        &timing,
        &run.info,
        [notes[0].as_str(), notes[1].as_str()],
        &fig_dir.join(file),
    )?;
    Ok(Some(Figure {
        file: file.to_string(),
        title: "Real-time timing".to_string(),
        caption: TIMING_CAPTION.to_string(),
    }))
}

/// Percentiles from the summary as one line, e.g. for the timing figure;
/// empty where the summary has none.
fn percentiles_note(
    summary: Option<&RunSummary>,
    pick: fn(&PipelineStats) -> Option<&Percentiles>,
    what: &str,
) -> String {
    let Some(p) = summary
        .and_then(|s| s.pipeline.as_ref())
        .and_then(pick)
        .filter(|p| p.count > 0)
    else {
        return String::new();
    };
    let f = |v: f64| {
        if v.is_finite() {
            format!("{v:.0}")
        } else {
            "–".to_string()
        }
    };
    format!(
        "{what}: p50 {} p99 {} max {} µs",
        f(p.p50),
        f(p.p99),
        f(p.max)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_latency(p: Percentiles) -> RunSummary {
        let mut s = crate::summary::tests::pipeline_summary();
        s.pipeline.as_mut().expect("pipeline").loop_latency_us = Some(p);
        s
    }

    #[test]
    fn the_plants_percentiles_note_is_empty_without_samples() {
        let empty = with_latency(Percentiles::default());
        let pick: fn(&PipelineStats) -> Option<&Percentiles> = |p| p.loop_latency_us.as_ref();
        assert_eq!(percentiles_note(Some(&empty), pick, "plant"), "");
        assert_eq!(percentiles_note(None, pick, "plant"), "");
        let seen = with_latency(Percentiles {
            count: 10,
            p50: 12.4,
            p99: 80.6,
            p999: 90.0,
            max: 101.0,
        });
        assert_eq!(
            percentiles_note(Some(&seen), pick, "plant"),
            "plant: p50 12 p99 81 max 101 µs"
        );
    }
}
