//! The tuning loop: the swarm proposes gains, trials cost them.

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;

use nbeam_shared::Scenario;

use crate::config::{Plan, TuningFile};
use crate::cost::{CostModel, Evaluation, Status, Trial};
use crate::pso::{self, StopReason};
use crate::space::{Dimension, Value};
use crate::trial;

/// Where trials run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TrialMode {
    /// `inproc::run` on the current rayon pool, one trial per task.
    Inproc,
    /// Whole lockstep pipelines, `jobs` at a time.
    Pipeline { jobs: usize },
}

impl TrialMode {
    pub fn as_str(&self) -> &'static str {
        match self {
            TrialMode::Inproc => "inproc",
            TrialMode::Pipeline { .. } => "pipeline",
        }
    }
}

pub struct Options<'a> {
    pub mode: TrialMode,
    /// Pipeline trials make their run directories under `<dir>/trials/`.
    pub dir: PathBuf,
    /// Keep the run directories of pipeline trials that succeeded (those
    /// that failed are always kept).
    pub keep_trials: bool,
    /// Set it to stop after the current generation.
    pub stop: Option<&'a AtomicBool>,
}

/// One costed trial.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialRow {
    /// `None` for the baseline, the scenario's own gains.
    pub generation: Option<u32>,
    pub particle: usize,
    pub position: Vec<f64>,
    pub values: Vec<Value>,
    pub evaluation: Evaluation,
}

/// What the observer is told as the tuning goes.
pub enum Event<'a> {
    Baseline(&'a TrialRow),
    Generation {
        index: u32,
        rows: &'a [TrialRow],
        best: &'a TrialRow,
        improved: bool,
        trials: u64,
        elapsed_s: f64,
    },
}

/// Why the tuning could not go on.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    #[error(transparent)]
    Pso(#[from] pso::PsoError),
    #[error("every trial of generation {generation} failed to run, so the pipeline itself is broken; the first said: {first}")]
    AllFailed { generation: String, first: String },
}

/// Everything a tuning found.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    pub baseline: Option<TrialRow>,
    pub history: Vec<TrialRow>,
    pub best: Option<TrialRow>,
    pub generations: u32,
    /// Trials of the swarm (the baseline not included).
    pub trials: u64,
    pub stop: StopReason,
    /// The scenario's own gains lie inside the search space.
    pub scenario_inside: bool,
    pub cost_model: CostModel,
    pub wall_s: f64,
}

impl Report {
    /// Every trial run, the baseline included, per second of the whole tuning.
    pub fn trials_per_second(&self) -> f64 {
        let n = self.trials + u64::from(self.baseline.is_some());
        n as f64 / self.wall_s.max(1e-9)
    }

    pub fn failed_trials(&self) -> usize {
        self.history
            .iter()
            .filter(|r| {
                matches!(
                    r.evaluation.status,
                    Status::Failed | Status::Panicked | Status::NonFinite
                )
            })
            .count()
    }

    /// Whether the tuning ended before its planned generations because it
    /// was interrupted.
    pub fn interrupted(&self) -> bool {
        matches!(self.stop, StopReason::Requested | StopReason::Aborted)
    }
}

/// The scenario's own values of the searched parameters.
pub fn values_of(plan: &Plan, s: &Scenario) -> Vec<Value> {
    plan.space
        .dimensions
        .iter()
        .map(|d| match d {
            Dimension::Continuous { gain, .. } => Value::Real(gain.get(s).unwrap_or(f64::NAN)),
            Dimension::Discrete { exponent, .. } => {
                let (p, q) = exponent.get(s).unwrap_or((0, 0));
                Value::Ratio(p, q)
            }
        })
        .collect()
}

/// Run a batch of trials in order of `labels`; results come back in order.
fn run_batch(
    mode: &TrialMode,
    dir: &Path,
    keep: bool,
    labels: &[String],
    scenarios: &[Scenario],
) -> Vec<Trial> {
    match mode {
        TrialMode::Inproc => scenarios.par_iter().map(trial::inproc_trial).collect(),
        TrialMode::Pipeline { jobs } => {
            let n = scenarios.len();
            let next = AtomicUsize::new(0);
            let results: Vec<Mutex<Option<Trial>>> = (0..n).map(|_| Mutex::new(None)).collect();
            std::thread::scope(|scope| {
                for _ in 0..(*jobs).clamp(1, n.max(1)) {
                    scope.spawn(|| loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break;
                        }
                        let trial_dir = dir.join("trials").join(&labels[i]);
                        let (trial, _) = trial::pipeline_trial(&scenarios[i], &trial_dir);
                        if matches!(trial, Trial::Ran(_) | Trial::Interrupted) && !keep {
                            // A trial's logs are megabytes and its numbers are
                            // in the history; only a failure's are evidence.
                            let _ = std::fs::remove_dir_all(&trial_dir);
                        }
                        *results[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(trial);
                    });
                }
            });
            results
                .into_iter()
                .map(|m| {
                    m.into_inner()
                        .unwrap_or_else(|e| e.into_inner())
                        .unwrap_or_else(|| Trial::Failed("the trial never ran".to_string()))
                })
                .collect()
        }
    }
}

struct State {
    history: Vec<TrialRow>,
    pending: Vec<TrialRow>,
    best: Option<TrialRow>,
    error: Option<TuneError>,
}

/// Tune the file's scenario by the plan.
pub fn tune(
    file: &TuningFile,
    plan: &Plan,
    options: &Options<'_>,
    observer: &mut dyn FnMut(Event<'_>),
) -> Result<Report, TuneError> {
    let started = Instant::now();
    let base = &file.scenario;
    let mut model = CostModel::new(base, &plan.constraints);
    let space = &plan.space;
    let (scenario_point, scenario_inside) = space.point_of(base);

    let all_failed = |trials: &[Trial]| {
        matches!(options.mode, TrialMode::Pipeline { .. })
            && !trials.is_empty()
            && trials.iter().all(|t| matches!(t, Trial::Failed(_)))
    };
    let first_failure = |trials: &[Trial]| match trials.first() {
        Some(Trial::Failed(why)) => why.clone(),
        _ => String::new(),
    };

    let baseline_trials = run_batch(
        &options.mode,
        &options.dir,
        options.keep_trials,
        &["baseline".to_string()],
        std::slice::from_ref(base),
    );
    if all_failed(&baseline_trials) {
        return Err(TuneError::AllFailed {
            generation: "baseline".to_string(),
            first: first_failure(&baseline_trials),
        });
    }
    if plan.constraints.uc_inf_max_from_scenario {
        // The baseline sets the limit, which it meets by construction; a
        // baseline without a finite peak leaves the search unconstrained.
        if let Some(Trial::Ran(r)) = baseline_trials.first() {
            model.uc_inf_max = Some(r.uc_inf).filter(|u| u.is_finite() && *u > 0.0);
        }
    }
    let model = model;
    let costed = |trial: &Trial| model.evaluate(trial);
    let baseline = baseline_trials
        .first()
        .and_then(costed)
        .map(|evaluation| TrialRow {
            generation: None,
            particle: 0,
            position: scenario_point.clone(),
            values: values_of(plan, base),
            evaluation,
        });
    let Some(baseline) = baseline else {
        return Ok(Report {
            baseline: None,
            history: Vec::new(),
            best: None,
            generations: 0,
            trials: 0,
            stop: StopReason::Aborted,
            scenario_inside,
            cost_model: model,
            wall_s: started.elapsed().as_secs_f64(),
        });
    };
    observer(Event::Baseline(&baseline));

    let initial = if plan.include_scenario {
        vec![scenario_point]
    } else {
        Vec::new()
    };
    let state = RefCell::new(State {
        history: Vec::new(),
        pending: Vec::new(),
        best: None,
        error: None,
    });
    let mut trials_so_far = 0u64;

    let outcome = pso::minimise(
        &plan.settings,
        &space.lower(),
        &space.upper(),
        &initial,
        |g, xs| {
            let labels: Vec<String> = (0..xs.len()).map(|i| format!("g{g:04}-p{i:04}")).collect();
            let scenarios: Vec<Scenario> = xs.iter().map(|x| space.apply(base, x)).collect();
            let trials = run_batch(
                &options.mode,
                &options.dir,
                options.keep_trials,
                &labels,
                &scenarios,
            );
            let mut st = state.borrow_mut();
            if all_failed(&trials) {
                st.error = Some(TuneError::AllFailed {
                    generation: g.to_string(),
                    first: first_failure(&trials),
                });
                return None;
            }
            let mut rows = Vec::with_capacity(xs.len());
            for (i, (x, t)) in xs.iter().zip(&trials).enumerate() {
                let evaluation = costed(t)?;
                rows.push(TrialRow {
                    generation: Some(g),
                    particle: i,
                    position: x.clone(),
                    values: space.values(x),
                    evaluation,
                });
            }
            let costs = rows.iter().map(|r| r.evaluation.cost).collect();
            st.pending = rows;
            Some(costs)
        },
        |generation| {
            let mut st = state.borrow_mut();
            let rows = std::mem::take(&mut st.pending);
            if generation.improved {
                let same = |r: &&TrialRow| {
                    r.position
                        .iter()
                        .zip(generation.best_position)
                        .all(|(a, b)| a.to_bits() == b.to_bits())
                };
                st.best = rows.iter().find(same).cloned();
            }
            trials_so_far += rows.len() as u64;
            let start = st.history.len();
            st.history.extend(rows);
            let st = &*st;
            if let Some(best) = &st.best {
                observer(Event::Generation {
                    index: generation.index,
                    rows: &st.history[start..],
                    best,
                    improved: generation.improved,
                    trials: trials_so_far,
                    elapsed_s: started.elapsed().as_secs_f64(),
                });
            }
            if options.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        },
    )?;
    let st = state.into_inner();
    if let Some(e) = st.error {
        return Err(e);
    }
    Ok(Report {
        baseline: Some(baseline),
        history: st.history,
        best: st.best,
        generations: outcome.generations,
        trials: outcome.trials,
        stop: outcome.stop,
        scenario_inside,
        cost_model: model,
        wall_s: started.elapsed().as_secs_f64(),
    })
}
