//! Running one candidate: in-process, or as a whole pipeline, in lockstep
//! or in real time.
//!
//! All give a [`RunRecord`] of the same numbers, so the cost of a candidate
//! does not depend on the mode: a lockstep pipeline is bit-identical to the
//! in-process loop, and its summary's floats parse back to the same bits.
//! A real-time trial adds its timing, and its trajectory is its own.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use nbeam_report::RunSummary;
use nbeam_shared::config::ClockMode;
use nbeam_shared::exit::Exit;
use nbeam_shared::Scenario;
use nbeam_supervisor::inproc::lanes::{self, LANES};
use nbeam_supervisor::inproc::{self, RunOutcome};
use nbeam_supervisor::pipeline::handshake::HandshakeError;
use nbeam_supervisor::pipeline::{self, PipelineOutcome, RunOptions};

use crate::cost::{RunRecord, Trial, TrialTiming};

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
        timing: None,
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

/// In-process runs on the rayon pool, [`LANES`] at a time side by side
/// where they share their timing and disturbance (as the candidates of one
/// campaign do); results in order. A lane run gives each trial its scalar
/// result bit for bit, so this only changes how fast the trials come.
pub fn inproc_trials(scenarios: &[Scenario]) -> Vec<Trial> {
    scenarios
        .par_chunks(LANES)
        .flat_map_iter(lane_group_trials)
        .collect()
}

/// A compatible group of at least half the lanes runs in lanes (a short
/// group filled with copies of its last trial, whose results are dropped:
/// eight lanes cost about three scalar trials, however many carry work);
/// a smaller group, or one in which something failed or panicked, runs one
/// by one, so that every trial gets its own verdict.
fn lane_group_trials(group: &[Scenario]) -> Vec<Trial> {
    let one_by_one = || group.iter().map(inproc_trial).collect();
    if group.len() < LANES / 2 || !lanes::compatible(group) {
        return one_by_one();
    }
    let last = group.len() - 1;
    let filled: [Scenario; LANES] = std::array::from_fn(|i| group[i.min(last)].clone());
    match catch_unwind(AssertUnwindSafe(|| lanes::run(&filled))) {
        Ok(Ok(outcomes)) => outcomes[..group.len()]
            .iter()
            .map(|o| Trial::Ran(record_of(o)))
            .collect(),
        Ok(Err(_)) | Err(_) => one_by_one(),
    }
}

/// The record of a completed pipeline run, from its summary. JSON has no
/// NaN or infinity, so a non-finite output reads back as NaN, as does a
/// final state the summary lacks.
pub fn record_of_summary(s: &RunSummary) -> Result<RunRecord, String> {
    let m = s
        .metrics
        .as_ref()
        .ok_or("summary.json has no metrics (the logger left no report)")?;
    let digest = s
        .trajectory_digest
        .clone()
        .ok_or("summary.json lacks trajectory_digest")?;
    let (x1_final, x2_final) = s
        .final_state
        .as_ref()
        .map_or((f64::NAN, f64::NAN), |f| (f.x1, f.x2));
    Ok(RunRecord {
        settling_time: m.settling_time,
        x1_final,
        x2_final,
        u_l2: m.u_l2,
        uc_l2: m.uc_l2,
        uc_inf: m.uc_inf,
        ey_l2: m.ey_l2,
        ey_inf: m.ey_inf,
        non_finite_replaced: plant_replaced(s)? + controller_replaced(s)?,
        digest,
        timing: timing_of_summary(s)?,
    })
}

/// A real-time run's timing; `None` for lockstep, which keeps no time.
fn timing_of_summary(s: &RunSummary) -> Result<Option<TrialTiming>, String> {
    if s.mode != "realtime" {
        return Ok(None);
    }
    let p = s
        .pipeline
        .as_ref()
        .ok_or("summary.json of a real-time run has no pipeline section")?;
    let latency = p
        .loop_latency_us
        .as_ref()
        .ok_or_else(|| lacks_count("pipeline.loop_latency_us"))?;
    let lateness = p
        .tick_lateness_us
        .as_ref()
        .ok_or_else(|| lacks_count("pipeline.tick_lateness_us"))?;
    Ok(Some(TrialTiming {
        loop_latency_p50_us: latency.p50,
        loop_latency_p99_us: latency.p99,
        tick_lateness_p99_us: lateness.p99,
        deadline_misses: p
            .deadline_misses
            .ok_or_else(|| lacks_count("pipeline.deadline_misses"))?,
        safe_command_periods: p
            .safe_command_periods
            .ok_or_else(|| lacks_count("pipeline.safe_command_periods"))?,
        cpu_s: s
            .cpu
            .as_ref()
            .map(|c| c.total_s)
            .ok_or_else(|| lacks_count("cpu.total_s"))?,
    }))
}

fn plant_replaced(s: &RunSummary) -> Result<u64, String> {
    s.counters
        .plant_non_finite_replaced
        .ok_or_else(|| lacks_count("counters.plant_non_finite_replaced"))
}

fn controller_replaced(s: &RunSummary) -> Result<u64, String> {
    s.processes
        .as_ref()
        .and_then(|p| p.get("controller"))
        .and_then(|c| c.counters.as_ref())
        .and_then(|c| c.get("non_finite_replaced").copied())
        .ok_or_else(|| lacks_count("processes.controller.counters.non_finite_replaced"))
}

fn lacks_count(path: &str) -> String {
    format!("summary.json lacks the count {path}")
}

/// One pipeline run under `dir` with the clock `clock`. The roles are started as
/// `<this executable> node <role>` unless the scenario's `[processes]`
/// says otherwise, so the executable must dispatch that subcommand (the
/// `tuner` and `supervisor` binaries do). Returns the trial and the run
/// directory, if one was made.
pub fn pipeline_trial(
    scenario: &Scenario,
    dir: &Path,
    clock: ClockMode,
) -> (Trial, Option<PathBuf>) {
    let options = RunOptions {
        mode: Some(clock),
        duration: None,
        out: dir.to_path_buf(),
        progress: false,
        live: None,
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
            run_dir = outcome.summary.run_dir.as_ref().map(PathBuf::from);
            let where_ = run_dir.as_deref().unwrap_or(dir);
            trial_of_outcome(&outcome, where_)
        }
    });
    (trial, run_dir)
}

/// How a pipeline that ran ended; `where_` is its run directory.
fn trial_of_outcome(outcome: &PipelineOutcome, where_: &Path) -> Trial {
    let where_ = where_.display();
    match outcome.exit_code() {
        Exit::Success => match record_of_summary(&outcome.summary) {
            Ok(r) => Trial::Ran(r),
            Err(why) => Trial::Failed(format!("{why}; see {where_}")),
        },
        Exit::Interrupted => Trial::Interrupted,
        code => Trial::Failed(format!(
            "pipeline ended with status {} ({}); see {where_}",
            code.code(),
            serde_json::to_value(&outcome.summary.ending).unwrap_or_default()
        )),
    }
}
