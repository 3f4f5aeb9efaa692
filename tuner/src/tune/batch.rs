//! Running a generation's trials: on the rayon pool in-process (in lanes,
//! see [`trial::inproc_trials`]), or as whole pipelines a few at a time.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use nbeam_shared::config::ClockMode;
use nbeam_shared::Scenario;

use super::{Options, TrialMode};
use crate::cost::Trial;
use crate::trial;

/// Run a batch of trials in order of `labels`; results come back in order.
pub(super) fn run_batch(
    options: &Options<'_>,
    labels: &[String],
    scenarios: &[Scenario],
) -> Vec<Trial> {
    match options.mode {
        TrialMode::Inproc => trial::inproc_trials(scenarios),
        TrialMode::Pipeline { jobs, clock } => run_pipelines(
            (jobs, clock),
            &options.dir.join("trials"),
            options.keep_trials,
            labels,
            scenarios,
        ),
    }
}

/// `jobs` threads, each running the next pipeline trial not yet started.
fn run_pipelines(
    (jobs, clock): (usize, ClockMode),
    trials_dir: &Path,
    keep: bool,
    labels: &[String],
    scenarios: &[Scenario],
) -> Vec<Trial> {
    let n = scenarios.len();
    let next = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<Trial>>> = (0..n).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, n.max(1)) {
            scope.spawn(|| {
                while let Some(i) = claim(&next, n) {
                    let dir = trials_dir.join(&labels[i]);
                    let trial = pipeline_trial(&scenarios[i], &dir, clock, keep);
                    *results[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(trial);
                }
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
