//! What a tuning leaves behind: `history.csv`, `best.toml`, `summary.json`.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::{json, Value as Json};

use nbeam_shared::Scenario;

use crate::config::{Plan, TuningFile};
use crate::space::{Dimension, Space, Value};
use crate::tune::{Report, TrialMode, TrialRow};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("the best scenario does not parse back ({0}); this is a bug in the tuner")]
    BestInvalid(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:?}"))
}

/// The header of `history.csv`.
pub fn history_header(space: &Space) -> String {
    let mut cols = vec!["generation".to_string(), "particle".to_string()];
    cols.extend(space.names().iter().map(|n| n.to_string()));
    cols.extend(
        [
            "cost",
            "status",
            "settling_time",
            "uc_inf",
            "constraint_broken",
            "digest",
        ]
        .map(String::from),
    );
    cols.join(",")
}

/// The generation of a row, or `baseline` for the scenario's own gains.
fn generation_label(row: &TrialRow) -> String {
    row.generation
        .map_or("baseline".to_string(), |g| g.to_string())
}

/// One row of `history.csv`; floats print so that they parse back exactly.
pub fn history_line(row: &TrialRow) -> String {
    let e = &row.evaluation;
    let mut cols = vec![generation_label(row), row.particle.to_string()];
    cols.extend(row.values.iter().map(Value::text));
    cols.push(format!("{:?}", e.cost));
    cols.push(e.status.as_str().to_string());
    cols.push(opt(e.settling_time));
    cols.push(opt(e.uc_inf));
    cols.push(e.constraint_broken.to_string());
    cols.push(e.digest.clone().unwrap_or_default());
    cols.join(",")
}

/// `history.csv`, appended one generation at a time and flushed, so an
/// abrupt end loses at most the generation in flight.
pub struct HistoryWriter {
    path: PathBuf,
    out: BufWriter<File>,
}

impl HistoryWriter {
    pub fn create(path: &Path, space: &Space) -> Result<HistoryWriter, OutputError> {
        let file = File::create(path).map_err(io(path))?;
        let mut w = HistoryWriter {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
        };
        writeln!(w.out, "{}", history_header(space)).map_err(io(path))?;
        Ok(w)
    }

    pub fn append(&mut self, rows: &[TrialRow]) -> Result<(), OutputError> {
        for r in rows {
            writeln!(self.out, "{}", history_line(r)).map_err(io(&self.path))?;
        }
        self.out.flush().map_err(io(&self.path))
    }
}

/// The scenario with a trial's gains.
pub fn scenario_of(file: &TuningFile, plan: &Plan, row: &TrialRow) -> Scenario {
    plan.space.apply(&file.scenario, &row.position)
}

/// `best.toml`: the complete scenario with the best gains, no `[tuning]`,
/// checked to parse and validate as a scenario.
pub fn best_toml(file: &TuningFile, plan: &Plan, row: &TrialRow) -> Result<String, OutputError> {
    let scenario = scenario_of(file, plan, row);
    let e = &row.evaluation;
    let mut text = format!(
        "# Tuned from {} by particle swarm optimisation: cost {:?} ({}), generation {}, particle {}.\n",
        file.origin,
        e.cost,
        match e.settling_time {
            Some(t) => format!("t_s = {t:?} s"),
            None => "did not settle".to_string(),
        },
        generation_label(row),
        row.particle
    );
    for (d, v) in plan.space.dimensions.iter().zip(&row.values) {
        text.push_str(&format!("# {} = {}\n", d.name(), v.text()));
    }
    text.push('\n');
    text.push_str(&scenario.to_toml_string());
    match Scenario::from_toml_str(&text, "best.toml") {
        Ok(back) if back == scenario => Ok(text),
        Ok(_) => Err(OutputError::BestInvalid(
            "it parses to a different scenario".to_string(),
        )),
        Err(e) => Err(OutputError::BestInvalid(e.to_string())),
    }
}

/// Write a file whole or not at all (a reader never sees half of it).
pub fn write_atomic(path: &Path, text: &str) -> Result<(), OutputError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

fn params_json(plan: &Plan, values: &[Value]) -> Json {
    let mut m = serde_json::Map::new();
    for (d, v) in plan.space.dimensions.iter().zip(values) {
        m.insert(d.name().to_string(), v.json());
    }
    Json::Object(m)
}

fn row_json(plan: &Plan, row: &TrialRow) -> Json {
    let e = &row.evaluation;
    json!({
        "cost": e.cost,
        "status": e.status,
        "settling_time": e.settling_time,
        "uc_inf": e.uc_inf,
        "constraint_broken": e.constraint_broken,
        "params": params_json(plan, &row.values),
        "generation": row.generation,
        "particle": row.particle,
        "digest": e.digest,
        "detail": e.detail,
    })
}

/// Facts about the run that the report does not hold.
pub struct RunInfo<'a> {
    pub mode: &'a TrialMode,
    pub threads: usize,
    pub out_dir: &'a Path,
}

/// `summary.json`, also what `--json` prints.
pub fn summary(file: &TuningFile, plan: &Plan, report: &Report, info: &RunInfo<'_>) -> Json {
    let s = &plan.settings;
    let m = &report.cost_model;
    json!({
        "config": file.origin,
        "scenario": file.scenario.name,
        "mode": info.mode.as_str(),
        "jobs": match info.mode { TrialMode::Pipeline { jobs } => Some(*jobs), TrialMode::Inproc => None },
        "threads": match info.mode { TrialMode::Inproc => Some(info.threads), TrialMode::Pipeline { .. } => None },
        "seed": s.seed,
        "particles": s.particles,
        "generations_planned": s.generations,
        "generations": report.generations,
        "stop": report.stop,
        "interrupted": report.interrupted(),
        "trials": report.trials,
        "failed_trials": report.failed_trials(),
        "wall_s": report.wall_s,
        "trials_per_second": report.trials_per_second(),
        "swarm": {
            "inertia": format!("{:?}", s.inertia),
            "c1": s.c1,
            "c2": s.c2,
            "vmax_fraction": s.vmax_fraction,
            "stall_generations": s.stall_generations,
            "include_scenario": plan.include_scenario,
        },
        "parameters": parameters_json(&plan.space),
        "scenario_in_bounds": report.scenario_inside,
        "cost_model": {
            "duration": m.duration,
            "settling_band": m.settling_band,
            "uc_inf_max": m.uc_inf_max,
            "failure_cost": m.failure(),
        },
        "baseline": report.baseline.as_ref().map(|r| row_json(plan, r)),
        "best": report.best.as_ref().map(|r| row_json(plan, r)),
        "improvement": match (&report.baseline, &report.best) {
            (Some(b), Some(t)) => Some(b.evaluation.cost - t.evaluation.cost),
            _ => None,
        },
        "failures": failures_json(report),
        "out_dir": info.out_dir.display().to_string(),
    })
}

/// The searched dimensions and their bounds or choices.
fn parameters_json(space: &Space) -> Json {
    space
        .dimensions
        .iter()
        .map(|d| match d {
            Dimension::Continuous { gain, lower, upper } => {
                json!({"name": gain.name(), "lower": lower, "upper": upper})
            }
            Dimension::Discrete { exponent, choices } => {
                json!({"name": exponent.name(), "choices": choices})
            }
        })
        .collect()
}

/// The first 20 trials that say why they failed.
fn failures_json(report: &Report) -> Json {
    report
        .history
        .iter()
        .filter(|r| r.evaluation.detail.is_some())
        .take(20)
        .map(|r| {
            json!({
                "generation": r.generation,
                "particle": r.particle,
                "status": r.evaluation.status,
                "detail": r.evaluation.detail,
            })
        })
        .collect()
}

/// The summary as text for a terminal.
pub fn summary_text(summary: &Json) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "tuned {} ({} trials, {}): {} generations of {} particles, {} trials in {} s = {} trials/s; stop: {}",
        text(&summary["scenario"]),
        text(&summary["mode"]),
        match summary["mode"].as_str() {
            Some("pipeline") => format!("jobs {}", summary["jobs"]),
            _ => format!("threads {}", summary["threads"]),
        },
        summary["generations"],
        summary["particles"],
        summary["trials"],
        fixed(&summary["wall_s"]),
        fixed(&summary["trials_per_second"]),
        text(&summary["stop"]),
    );
    for (label, key) in [("scenario's gains", "baseline"), ("best", "best")] {
        let r = &summary[key];
        if r.is_null() {
            continue;
        }
        let _ = writeln!(
            out,
            "  {label:<16} cost {}  t_s {}  ‖u_c‖∞ {}  {}  {}",
            fixed(&r["cost"]),
            fixed(&r["settling_time"]),
            fixed(&r["uc_inf"]),
            text(&r["status"]),
            r["params"]
        );
    }
    if summary["failed_trials"].as_u64().unwrap_or(0) > 0 {
        let _ = writeln!(
            out,
            "  failed trials: {} (see failures in summary.json)",
            summary["failed_trials"]
        );
    }
    let _ = writeln!(
        out,
        "  written to {}: history.csv, best.toml, summary.json, cost.png",
        text(&summary["out_dir"])
    );
    out
}

/// A string of the summary, or `?` where there is none.
fn text(v: &Json) -> &str {
    v.as_str().unwrap_or("?")
}

/// A number to four decimals, or a dash where there is none.
fn fixed(v: &Json) -> String {
    match v.as_f64() {
        Some(x) => format!("{x:.4}"),
        None => "–".to_string(),
    }
}

/// `(generation, best cost so far, mean cost of the generation)` for each
/// completed generation, the data of the tuning's cost figure.
pub fn cost_per_generation(report: &Report) -> Vec<(u32, f64, f64)> {
    let mut out: Vec<(u32, f64, f64)> = Vec::new();
    let mut best = f64::INFINITY;
    let mut i = 0;
    let rows = &report.history;
    while i < rows.len() {
        let Some(g) = rows[i].generation else {
            i += 1;
            continue;
        };
        let mut sum = 0.0;
        let mut n = 0usize;
        while i < rows.len() && rows[i].generation == Some(g) {
            let c = rows[i].evaluation.cost;
            best = best.min(c);
            sum += c;
            n += 1;
            i += 1;
        }
        out.push((g, best, sum / n as f64));
    }
    out
}
