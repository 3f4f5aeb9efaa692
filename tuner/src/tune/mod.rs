//! The tuning loop: the swarm proposes gains, trials cost them.

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use nbeam_shared::config::ClockMode;
use nbeam_shared::Scenario;

use crate::config::TuningFile;
use crate::cost::{CostModel, Evaluation, Status, Trial};
use crate::plan::Plan;
use crate::pso::{self, StopReason};
use crate::resume::Resumed;
use crate::robust::Spread;
use crate::space::{Dimension, Value};

mod batch;

use batch::run_batch;

/// Where trials run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TrialMode {
    /// `inproc::run` on the current rayon pool, one trial per task.
    Inproc,
    /// Whole pipelines with the clock `clock`, `jobs` at a time, started
    /// by `launcher`.
    Pipeline {
        jobs: usize,
        clock: ClockMode,
        launcher: Launcher,
    },
}

/// Who starts a pipeline trial.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Launcher {
    /// This process, one thread per trial at a time.
    Local,
    /// A Slurm job step each (`srun --exclusive -N1 -n1 <exe> trial DIR`),
    /// its input and result in the trial's directory; a step that fails is
    /// run again up to `retries` times.
    Slurm {
        exe: PathBuf,
        retries: u32,
        cpus: u32,
    },
}

impl Launcher {
    pub fn as_str(&self) -> &'static str {
        match self {
            Launcher::Local => "local",
            Launcher::Slurm { .. } => "slurm",
        }
    }
}

impl TrialMode {
    pub fn as_str(&self) -> &'static str {
        match self {
            TrialMode::Inproc => "inproc",
            TrialMode::Pipeline { .. } => "pipeline",
        }
    }

    /// The clock of the trials: in process and lockstep keep no time.
    pub fn clock(&self) -> &'static str {
        match self {
            TrialMode::Inproc => "inproc",
            TrialMode::Pipeline { clock, .. } => clock.as_str(),
        }
    }

    /// `local` or `slurm`; in process is local.
    pub fn launcher(&self) -> &'static str {
        match self {
            TrialMode::Inproc => "local",
            TrialMode::Pipeline { launcher, .. } => launcher.as_str(),
        }
    }

    /// Whether the trials report timing (real-time pipelines).
    pub fn timed(&self) -> bool {
        matches!(
            self,
            TrialMode::Pipeline {
                clock: ClockMode::Realtime,
                ..
            }
        )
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
    /// An earlier run of this campaign: its finished trials are not run
    /// again.
    pub resume: Option<&'a Resumed>,
}

/// One costed trial.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialRow {
    /// `None` for the baseline, the scenario's own gains.
    pub generation: Option<u32>,
    pub particle: usize,
    pub position: Vec<f64>,
    pub values: Vec<Value>,
    /// Over its cases with `[tuning.robust]`: the law's cost, the worst
    /// case's status (see [`crate::robust::aggregate`]).
    pub evaluation: Evaluation,
    /// The spread over the cases, with `[tuning.robust]`.
    pub robust: Option<Spread>,
    /// How many times its trials were started (the most over its cases):
    /// more than 1 where a Slurm step failed and was run again.
    pub attempts: u32,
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
    /// Candidates taken from the resumed campaign's history, not run.
    pub resumed: u64,
    pub generations: u32,
    /// Candidates the swarm costed (the baseline not included); each ran
    /// one trial per case.
    pub trials: u64,
    /// Trials per candidate: the cases of `[tuning.robust]`, or 1.
    pub cases: usize,
    pub stop: StopReason,
    /// The scenario's own gains lie inside the search space.
    pub scenario_inside: bool,
    pub cost_model: CostModel,
    pub wall_s: f64,
}

impl Report {
    /// Every candidate costed, the baseline included, per second of the
    /// whole tuning.
    pub fn trials_per_second(&self) -> f64 {
        let n = self.trials + u64::from(self.baseline.is_some());
        n as f64 / self.wall_s.max(1e-9)
    }

    /// Closed-loop runs: every case of every candidate, the baseline included.
    pub fn runs(&self) -> u64 {
        (self.trials + u64::from(self.baseline.is_some())) * self.cases as u64
    }

    pub fn runs_per_second(&self) -> f64 {
        self.runs() as f64 / self.wall_s.max(1e-9)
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

/// Tune the file's scenario by the plan.
pub fn tune(
    file: &TuningFile,
    plan: &Plan,
    options: &Options<'_>,
    observer: &mut dyn FnMut(Event<'_>),
) -> Result<Report, TuneError> {
    let started = Instant::now();
    let base = &file.scenario;
    let (scenario_point, scenario_inside) = plan.space.point_of(base);
    let (baseline, model) = run_baseline(base, plan, options, &scenario_point)?;
    let Some(baseline) = baseline else {
        return Ok(Report {
            baseline: None,
            history: Vec::new(),
            best: None,
            resumed: 0,
            generations: 0,
            trials: 0,
            cases: plan.cases.len(),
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
    let search = Search {
        base,
        plan,
        options,
        model: &model,
        started,
    };
    let (outcome, found) = search.run(&initial, observer)?;
    Ok(Report {
        baseline: Some(baseline),
        history: found.history,
        best: found.best,
        resumed: found.resumed,
        generations: outcome.generations,
        trials: outcome.trials,
        cases: plan.cases.len(),
        stop: outcome.stop,
        scenario_inside,
        cost_model: model,
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// The trials of the scenario's own gains, costed (`None` if interrupted),
/// and the cost model of the search, which they complete.
fn run_baseline(
    base: &Scenario,
    plan: &Plan,
    options: &Options<'_>,
    point: &[f64],
) -> Result<(Option<TrialRow>, CostModel), TuneError> {
    let batch = run_batch(
        options,
        &plan.cases.labels("baseline"),
        &plan.cases.scenarios(base),
    );
    let attempts = batch.attempts.iter().copied().max().unwrap_or(1);
    let trials = batch.trials;
    check_pipeline_runs(&options.mode, "baseline", &trials)?;
    let mut model = CostModel::new(base, &plan.constraints);
    if plan.constraints.uc_inf_max_from_scenario {
        // The baseline sets the limit, which it meets by construction (in
        // every case: the limit is its largest peak); a baseline without a
        // finite peak in every case leaves the search unconstrained.
        model.uc_inf_max = largest_peak(&trials);
    }
    let row = plan
        .cases
        .cost(&model, &trials)
        .map(|(evaluation, robust)| TrialRow {
            generation: None,
            particle: 0,
            position: point.to_vec(),
            values: values_of(plan, base),
            evaluation,
            robust,
            attempts,
        });
    Ok((row, model))
}

/// The largest `‖u_c‖∞` of the trials, if every one ran to a finite,
/// positive peak.
fn largest_peak(trials: &[Trial]) -> Option<f64> {
    let peaks = trials
        .iter()
        .map(|t| match t {
            Trial::Ran(r) => Some(r.uc_inf).filter(|u| u.is_finite() && *u > 0.0),
            _ => None,
        })
        .collect::<Option<Vec<f64>>>()?;
    peaks.into_iter().reduce(f64::max)
}

/// A batch of pipeline trials that all failed to run means the pipeline
/// itself is broken, and no search can go on.
fn check_pipeline_runs(
    mode: &TrialMode,
    generation: &str,
    trials: &[Trial],
) -> Result<(), TuneError> {
    let all_failed = matches!(mode, TrialMode::Pipeline { .. })
        && !trials.is_empty()
        && trials.iter().all(|t| matches!(t, Trial::Failed(_)));
    match trials.first() {
        Some(Trial::Failed(first)) if all_failed => Err(TuneError::AllFailed {
            generation: generation.to_string(),
            first: first.clone(),
        }),
        _ => Ok(()),
    }
}

/// What the swarm's generations have found so far.
#[derive(Default)]
struct Found {
    /// Rows taken from the resumed campaign instead of run.
    resumed: u64,
    history: Vec<TrialRow>,
    /// The rows of the generation just evaluated, until it is recorded.
    pending: Vec<TrialRow>,
    best: Option<TrialRow>,
    trials: u64,
    error: Option<TuneError>,
}

impl Found {
    /// Take the evaluated generation into the history; where its rows start.
    fn record(&mut self, generation: &pso::Generation<'_>) -> usize {
        let rows = std::mem::take(&mut self.pending);
        if generation.improved {
            self.best = rows
                .iter()
                .find(|r| same_bits(&r.position, generation.best_position))
                .cloned();
        }
        self.trials += rows.len() as u64;
        let start = self.history.len();
        self.history.extend(rows);
        start
    }
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The swarm's search, each generation a batch of trials.
struct Search<'a> {
    base: &'a Scenario,
    plan: &'a Plan,
    options: &'a Options<'a>,
    model: &'a CostModel,
    started: Instant,
}

impl Search<'_> {
    fn run(
        &self,
        initial: &[Vec<f64>],
        observer: &mut dyn FnMut(Event<'_>),
    ) -> Result<(pso::Outcome, Found), TuneError> {
        let found = RefCell::new(Found::default());
        let space = &self.plan.space;
        let outcome = pso::minimise(
            &self.plan.settings,
            &space.lower(),
            &space.upper(),
            initial,
            |g, xs| self.evaluate(&mut found.borrow_mut(), g, xs),
            |generation| {
                let mut found = found.borrow_mut();
                let start = found.record(generation);
                self.notify(&found, start, generation, observer);
                self.flow()
            },
        )?;
        let mut found = found.into_inner();
        match found.error.take() {
            Some(e) => Err(e),
            None => Ok((outcome, found)),
        }
    }

    /// Cost one generation's positions; `None` abandons the search (a trial
    /// was interrupted, or the pipeline cannot run).
    fn evaluate(&self, found: &mut Found, g: u32, xs: &[Vec<f64>]) -> Option<Vec<f64>> {
        let cases = &self.plan.cases;
        let resumed: Vec<Option<TrialRow>> = xs
            .iter()
            .enumerate()
            .map(|(i, x)| self.resumed_row(g, i, x))
            .collect();
        let todo: Vec<usize> = (0..xs.len()).filter(|&i| resumed[i].is_none()).collect();
        // Every case of every particle in one batch, so that all the
        // workers stay busy until the generation's last trial.
        let labels: Vec<String> = todo
            .iter()
            .flat_map(|i| cases.labels(&format!("g{g:04}-p{i:04}")))
            .collect();
        let scenarios: Vec<Scenario> = todo
            .iter()
            .flat_map(|&i| cases.scenarios(&self.plan.space.apply(self.base, &xs[i])))
            .collect();
        let batch = run_batch(self.options, &labels, &scenarios);
        if let Err(e) = check_pipeline_runs(&self.options.mode, &g.to_string(), &batch.trials) {
            found.error = Some(e);
            return None;
        }
        let ran = self.rows(g, (&todo, xs), &batch.trials, &batch.attempts)?;
        found.resumed += (xs.len() - todo.len()) as u64;
        let mut ran = ran.into_iter();
        let rows: Vec<TrialRow> = resumed
            .into_iter()
            .map(|r| r.or_else(|| ran.next()))
            .collect::<Option<_>>()?;
        let costs = rows.iter().map(|r| r.evaluation.cost).collect();
        found.pending = rows;
        Some(costs)
    }

    /// Particle `i`'s row of generation `g` from the resumed campaign, if
    /// it costed this very candidate.
    fn resumed_row(&self, g: u32, i: usize, x: &[f64]) -> Option<TrialRow> {
        let values = self.plan.space.values(x);
        let text: Vec<String> = values.iter().map(Value::text).collect();
        let done = self.options.resume?.get(g, i, &text)?;
        Some(TrialRow {
            generation: Some(g),
            particle: i,
            position: x.to_vec(),
            values,
            evaluation: done.evaluation.clone(),
            robust: None,
            attempts: done.attempts,
        })
    }

    /// The costed rows of the particles `indices` of a generation, from
    /// their trials in particle then case order; `None` if a trial was
    /// interrupted.
    fn rows(
        &self,
        g: u32,
        (indices, xs): (&[usize], &[Vec<f64>]),
        trials: &[Trial],
        attempts: &[u32],
    ) -> Option<Vec<TrialRow>> {
        let per_candidate = self.plan.cases.len().max(1);
        indices
            .iter()
            .zip(
                trials
                    .chunks(per_candidate)
                    .zip(attempts.chunks(per_candidate)),
            )
            .map(|(&i, (t, a))| {
                let x = &xs[i];
                let (evaluation, robust) = self.plan.cases.cost(self.model, t)?;
                Some(TrialRow {
                    generation: Some(g),
                    particle: i,
                    position: x.clone(),
                    values: self.plan.space.values(x),
                    evaluation,
                    robust,
                    attempts: a.iter().copied().max().unwrap_or(1),
                })
            })
            .collect()
    }

    fn notify(
        &self,
        found: &Found,
        start: usize,
        generation: &pso::Generation<'_>,
        observer: &mut dyn FnMut(Event<'_>),
    ) {
        if let Some(best) = &found.best {
            observer(Event::Generation {
                index: generation.index,
                rows: &found.history[start..],
                best,
                improved: generation.improved,
                trials: found.trials,
                elapsed_s: self.started.elapsed().as_secs_f64(),
            });
        }
    }

    /// Whether the caller has asked the search to stop.
    fn flow(&self) -> ControlFlow<()> {
        if self.options.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }
}
