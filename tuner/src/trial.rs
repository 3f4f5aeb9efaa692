//! Running one candidate: in-process, or as a whole lockstep pipeline.
//!
//! Both give a [`RunRecord`] of the same numbers, so the cost of a candidate
//! does not depend on the mode: a lockstep pipeline is bit-identical to the
//! in-process loop, and its summary's floats parse back to the same bits.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use serde_json::Value;

use nbeam_shared::config::ClockMode;
use nbeam_shared::Scenario;
use nbeam_supervisor::inproc::{self, RunOutcome};
use nbeam_supervisor::pipeline::launch::HandshakeError;
use nbeam_supervisor::pipeline::{self, exit, RunOptions};

use crate::cost::{RunRecord, Trial};

fn panic_text(payload: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

pub fn record_of(o: &RunOutcome) -> RunRecord {
    let m = &o.metrics;
    RunRecord {
        settling_time: m.settling_time,
        x1_final: o.final_state.x1,
        x2_final: o.final_state.x2,
        u_l2: m.u_l2,
        uc_l2: m.uc_l2,
        uc_inf: m.uc_inf,
        ey_l2: m.ey_l2,
        ey_inf: m.ey_inf,
        non_finite_replaced: o.plant.non_finite_replaced + o.controller.non_finite_replaced,
        digest: o.digest.hex(),
    }
}

/// Run `f`, turning a panic into [`Trial::Panicked`] so that it never
/// reaches the tuning loop.
pub fn guarded(f: impl FnOnce() -> Trial) -> Trial {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|payload| Trial::Panicked(panic_text(payload)))
}

/// One in-process run.
pub fn inproc_trial(scenario: &Scenario) -> Trial {
    guarded(|| match inproc::run(scenario) {
        Ok(outcome) => Trial::Ran(record_of(&outcome)),
        Err(e) => Trial::Failed(format!("building the closed loop: {e}")),
    })
}

/// A float of the summary; JSON has no NaN or infinity, so serde_json
/// writes them as `null`, read back here as NaN (a non-finite output).
fn float(v: &Value, path: &str) -> Result<f64, String> {
    match v {
        Value::Null => Ok(f64::NAN),
        v => v
            .as_f64()
            .ok_or_else(|| format!("summary.json: {path} is not a number ({v})")),
    }
}

fn count(v: &Value, path: &str) -> Result<u64, String> {
    v.as_u64()
        .ok_or_else(|| format!("summary.json lacks the count {path}"))
}

/// The record of a completed pipeline run, from its summary.
pub fn record_of_summary(s: &Value) -> Result<RunRecord, String> {
    let m = &s["metrics"];
    if !m.is_object() {
        return Err("summary.json has no metrics (the logger left no report)".to_string());
    }
    let settling_time = match &m["settling_time"] {
        Value::Null => None,
        v => Some(float(v, "metrics.settling_time")?),
    };
    let digest = s["trajectory_digest"]
        .as_str()
        .ok_or("summary.json lacks trajectory_digest")?
        .to_string();
    Ok(RunRecord {
        settling_time,
        x1_final: float(&s["final"]["x1"], "final.x1")?,
        x2_final: float(&s["final"]["x2"], "final.x2")?,
        u_l2: float(&m["u_l2"], "metrics.u_l2")?,
        uc_l2: float(&m["uc_l2"], "metrics.uc_l2")?,
        uc_inf: float(&m["uc_inf"], "metrics.uc_inf")?,
        ey_l2: float(&m["ey_l2"], "metrics.ey_l2")?,
        ey_inf: float(&m["ey_inf"], "metrics.ey_inf")?,
        non_finite_replaced: count(
            &s["counters"]["plant_non_finite_replaced"],
            "counters.plant_non_finite_replaced",
        )? + count(
            &s["processes"]["controller"]["counters"]["non_finite_replaced"],
            "processes.controller.counters.non_finite_replaced",
        )?,
        digest,
    })
}

/// One lockstep pipeline run under `dir`. The roles are started as
/// `<this executable> node <role>` unless the scenario's `[processes]`
/// says otherwise, so the executable must dispatch that subcommand (the
/// `tuner` and `supervisor` binaries do). Returns the trial and the run
/// directory, if one was made.
pub fn pipeline_trial(scenario: &Scenario, dir: &Path) -> (Trial, Option<PathBuf>) {
    let options = RunOptions {
        mode: Some(ClockMode::Lockstep),
        duration: None,
        out: dir.to_path_buf(),
        progress: false,
    };
    let mut run_dir = None;
    let trial = guarded(|| match pipeline::run(scenario, &options) {
        // A second Ctrl-C reaches the pipelines through iceoryx2; one that
        // was still starting reports it as an error of its start-up.
        Err(e) if matches!(e.downcast_ref(), Some(HandshakeError::Interrupted)) => {
            Trial::Interrupted
        }
        Err(e) => Trial::Failed(format!("pipeline under {}: {e:#}", dir.display())),
        Ok(outcome) => {
            run_dir = outcome.summary["run_dir"].as_str().map(PathBuf::from);
            let where_ = run_dir
                .as_ref()
                .map_or_else(|| dir.display().to_string(), |d| d.display().to_string());
            match outcome.exit_code() {
                exit::OK => match record_of_summary(&outcome.summary) {
                    Ok(r) => Trial::Ran(r),
                    Err(why) => Trial::Failed(format!("{why}; see {where_}")),
                },
                exit::INTERRUPTED => Trial::Interrupted,
                code => Trial::Failed(format!(
                    "pipeline ended with status {code} ({}); see {where_}",
                    outcome.summary["ending"]
                )),
            }
        }
    });
    (trial, run_dir)
}
