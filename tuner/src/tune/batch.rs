//! Running a generation's trials: on the rayon pool in-process (in lanes,
//! see [`trial::inproc_trials`]), or as whole pipelines a few at a time.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use nbeam_shared::config::ClockMode;
use nbeam_shared::Scenario;

use super::{Launcher, Options, TrialMode};
use crate::cost::Trial;
use crate::{slurm, trial};

/// A batch's trials in order, and how many times each was started.
pub(super) struct Batch {
    pub trials: Vec<Trial>,
    pub attempts: Vec<u32>,
}

/// Run a batch of trials in order of `labels`; results come back in order.
pub(super) fn run_batch(options: &Options<'_>, labels: &[String], scenarios: &[Scenario]) -> Batch {
    match &options.mode {
        TrialMode::Inproc => {
            let trials = trial::inproc_trials(scenarios);
            let attempts = vec![1; trials.len()];
            Batch { trials, attempts }
        }
        TrialMode::Pipeline {
            jobs,
            clock,
            launcher,
        } => run_pipelines(
            (*jobs, *clock, launcher, options.stop),
            &options.dir.join("trials"),
            options.keep_trials,
            labels,
            scenarios,
        ),
    }
}

/// `jobs` threads, each running the next pipeline trial not yet started.
fn run_pipelines(
    (jobs, clock, launcher, stop): (usize, ClockMode, &Launcher, Option<&AtomicBool>),
    trials_dir: &Path,
    keep: bool,
    labels: &[String],
    scenarios: &[Scenario],
) -> Batch {
    let n = scenarios.len();
    let next = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<(Trial, u32)>>> = (0..n).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(n) {
            scope.spawn(|| {
                while let Some(i) = claim(&next, n) {
                    let dir = trials_dir.join(&labels[i]);
                    let done = match launcher {
                        Launcher::Local => (pipeline_trial(&scenarios[i], &dir, clock, keep), 1),
                        Launcher::Slurm { exe, retries, cpus } => {
                            let spec = slurm::StepSpec {
                                exe,
                                retries: *retries,
                                cpus: *cpus,
                                stop,
                            };
                            slurm::step_trial(spec, &scenarios[i], &dir, clock, keep)
                        }
                    };
                    *results[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(done);
                }
            });
        }
    });
    let (trials, attempts) = results
        .into_iter()
        .map(|m| {
            m.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .unwrap_or_else(|| (Trial::Failed("the trial never ran".to_string()), 0))
        })
        .unzip();
    Batch { trials, attempts }
}

/// The index of the next trial to run, if any is left.
fn claim(next: &AtomicUsize, n: usize) -> Option<usize> {
    let i = next.fetch_add(1, Ordering::Relaxed);
    (i < n).then_some(i)
}

fn pipeline_trial(scenario: &Scenario, dir: &Path, clock: ClockMode, keep: bool) -> Trial {
    let (trial, _) = trial::pipeline_trial(scenario, dir, clock);
    if matches!(trial, Trial::Ran(_) | Trial::Interrupted) && !keep {
        // A trial's logs are megabytes and its numbers are in the history;
        // only a failure's are evidence.
        let _ = std::fs::remove_dir_all(dir);
    }
    trial
}
