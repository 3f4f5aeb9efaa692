//! What the tuner's test binaries share.

#![allow(dead_code)]

use nbeam_tuner::output;
use nbeam_tuner::tune::{Options, Report, TrialMode};
use nbeam_tuner::{Plan, TuningFile};

/// A whole campaign in-process, with no Ctrl-C and no progress.
pub fn run(file: &TuningFile, plan: &Plan) -> Report {
    let options = Options {
        mode: TrialMode::Inproc,
        dir: std::env::temp_dir(),
        keep_trials: false,
        stop: None,
        resume: None,
    };
    nbeam_tuner::tune(file, plan, &options, &mut |_| {}).expect("tunes")
}

/// [`run`] on a rayon pool of `threads`.
pub fn in_pool(threads: usize, file: &TuningFile, plan: &Plan) -> Report {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool")
        .install(|| run(file, plan))
}

/// The campaign's `history.csv` lines.
pub fn history_lines(r: &Report) -> Vec<String> {
    r.history.iter().map(output::history_line).collect()
}
