//! What a tuning leaves behind: `history.csv`, `best.toml`, `summary.json`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::{json, Value as Json};

use nbeam_shared::Scenario;

use crate::config::TuningFile;
use crate::plan::Plan;
use crate::pso::StopReason;
use crate::robust::{CaseSet, Spread};
use crate::space::{Dimension, OnBound, Space, Value, ON_BOUND_FRACTION};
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

mod history;

use history::generation_label;
pub use history::{
    history_header, history_header_of, history_line, history_line_of, Extra, HistoryWriter,
    ROBUST_COLUMNS, TIMING_COLUMNS,
};

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:?}"))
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
    if let Some(robust) = plan.cases.robust() {
        text.push_str(&format!("# The cost is the {robust}.\n"));
    }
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
    let mut j = json!({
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
    });
    if let Some(spread) = &row.robust {
        j["robust"] = spread_json(&plan.cases, spread);
    }
    j
}

/// A candidate's figures over its cases, with its worst case named.
fn spread_json(cases: &CaseSet, spread: &Spread) -> Json {
    let mut j = serde_json::to_value(spread).unwrap_or(Json::Null);
    let worst = cases.cases().get(spread.worst_case);
    j["worst_case_noise_seed"] = json!(worst.map(|c| c.noise_seed));
    j["worst_case_k1"] = json!(worst.and_then(|c| c.k1));
    j
}

/// The best candidate's parameters on (or near) a bound of the box.
pub fn on_bounds_of(plan: &Plan, best: &TrialRow) -> Vec<OnBound> {
    plan.space.on_bounds(&best.position, ON_BOUND_FRACTION)
}

fn on_bounds_json(found: &[OnBound]) -> Json {
    found
        .iter()
        .map(|b| json!({"parameter": b.parameter, "bound": b.bound.as_str(), "value": b.value}))
        .collect()
}

/// The best row, with the parameters it has on a bound.
fn best_json(plan: &Plan, best: &TrialRow) -> Json {
    let mut j = row_json(plan, best);
    j["on_bounds"] = on_bounds_json(&on_bounds_of(plan, best));
    j
}

/// The case set of `[tuning.robust]`, or `null`.
fn robust_json(cases: &CaseSet) -> Json {
    match cases.robust() {
        None => Json::Null,
        Some(r) => json!({
            "aggregate": r.aggregate.as_str(),
            "cases": cases.len(),
            "seeds": r.seeds,
            "first_seed": r.first_seed,
            "k1": r.k1,
            "nominal_k1": r.nominal_k1,
        }),
    }
}

/// How the stall rule ended the search, or `null` if it did not.
fn stall_json(plan: &Plan, report: &Report) -> Json {
    if report.stop != StopReason::Stalled {
        return Json::Null;
    }
    json!({
        "rule": "stall_generations",
        "stall_generations": plan.settings.stall_generations,
        "generations_run": report.generations,
        "last_generation": report.generations.checked_sub(1),
        "generations_planned": plan.settings.generations,
        "best_generation": report.best.as_ref().and_then(|b| b.generation),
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
        "clock": info.mode.clock(),
        "launcher": info.mode.launcher(),
        "jobs": match info.mode { TrialMode::Pipeline { jobs, .. } => Some(*jobs), TrialMode::Inproc => None },
        "threads": match info.mode { TrialMode::Inproc => Some(info.threads), TrialMode::Pipeline { .. } => None },
        "seed": s.seed,
        "particles": s.particles,
        "generations_planned": s.generations,
        "generations": report.generations,
        "stop": report.stop,
        "interrupted": report.interrupted(),
        "stall": stall_json(plan, report),
        "trials": report.trials,
        "resumed_trials": report.resumed,
        "failed_trials": report.failed_trials(),
        "wall_s": report.wall_s,
        "trials_per_second": report.trials_per_second(),
        "cases_per_trial": report.cases,
        "runs": report.runs(),
        "runs_per_second": report.runs_per_second(),
        "robust": robust_json(&plan.cases),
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
        "best": report.best.as_ref().map(|r| best_json(plan, r)),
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
        "tuned {} ({} trials, {}): {} generations of {} particles, {} trials{} in {} s = {} trials/s; stop: {}",
        text(&summary["scenario"]),
        text(&summary["mode"]),
        match summary["mode"].as_str() {
            Some("pipeline") => format!("{}, jobs {}", text(&summary["clock"]), summary["jobs"]),
            _ => format!("threads {}", summary["threads"]),
        },
        summary["generations"],
        summary["particles"],
        summary["trials"],
        match summary["robust"].is_null() {
            true => String::new(),
            false => format!(
                " (and the baseline), each over {} cases: {} runs, {} runs/s,",
                summary["cases_per_trial"],
                summary["runs"],
                fixed(&summary["runs_per_second"])
            ),
        },
        fixed(&summary["wall_s"]),
        fixed(&summary["trials_per_second"]),
        stop_text(summary),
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
    out.push_str(&robust_text(summary));
    for b in on_bounds_in(summary) {
        let _ = writeln!(out, "  warning: best {}", b.advice());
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

/// Why the search stopped; for the stall rule, when and after what.
fn stop_text(summary: &Json) -> String {
    let stall = &summary["stall"];
    if stall.is_null() {
        return text(&summary["stop"]).to_string();
    }
    format!(
        "the stall rule (tuning.stall_generations = {}): the best, from generation {}, did not improve for {} generations, so the search stopped after generation {} ({} of {} generations run)",
        stall["stall_generations"],
        stall["best_generation"],
        stall["stall_generations"],
        stall["last_generation"],
        stall["generations_run"],
        stall["generations_planned"],
    )
}

/// The robust figures of the scenario's gains and of the best, or nothing.
fn robust_text(summary: &Json) -> String {
    let r = &summary["robust"];
    if r.is_null() {
        return String::new();
    }
    let k1 = match r["k1"].as_array() {
        Some(values) => values
            .iter()
            .map(Json::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        None => format!("{} (the model's)", r["nominal_k1"]),
    };
    let mut out = format!(
        "  robust cost: the {} of {} cases = {} noise seeds from {} x plant K1 {{{k1}}} (the controller assumes K1 = {}):\n",
        text(&r["aggregate"]),
        r["cases"],
        r["seeds"],
        r["first_seed"],
        r["nominal_k1"],
    );
    for (label, key) in [("scenario's gains", "baseline"), ("best", "best")] {
        let s = &summary[key]["robust"];
        if s.is_null() {
            continue;
        }
        let _ = writeln!(
            out,
            "    {label:<16} worst t_s {}  mean t_s {}  (settled {}/{})  worst ‖e_y‖∞ {}  worst ‖u_c‖∞ {}  case costs {} .. {}, mean {}",
            fixed(&s["ts_worst"]),
            fixed(&s["ts_mean"]),
            s["settled_cases"],
            s["n_cases"],
            fixed(&s["ey_inf_worst"]),
            fixed(&s["uc_inf_worst"]),
            fixed(&s["cost_min"]),
            fixed(&s["cost_max"]),
            fixed(&s["cost_mean"]),
        );
    }
    out
}

/// The best's parameters on a bound, read back from the summary with the
/// bounds of its `parameters`.
fn on_bounds_in(summary: &Json) -> Vec<OnBound> {
    let Some(found) = summary["best"]["on_bounds"].as_array() else {
        return Vec::new();
    };
    let params = summary["parameters"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    found
        .iter()
        .filter_map(|b| {
            let name = b["parameter"].as_str()?;
            let parameter = crate::space::Gain::from_name(name)?.name();
            let p = params.iter().find(|p| p["name"] == name)?;
            let (bound, limit) = match b["bound"].as_str()? {
                "lower" => (crate::space::Bound::Lower, p["lower"].as_f64()?),
                _ => (crate::space::Bound::Upper, p["upper"].as_f64()?),
            };
            Some(OnBound {
                parameter,
                bound,
                value: b["value"].as_f64()?,
                limit,
            })
        })
        .collect()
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
