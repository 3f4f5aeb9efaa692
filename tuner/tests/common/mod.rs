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

/// A scratch directory of this test process, removed when dropped.
pub struct Scratch(pub std::path::PathBuf);

impl Scratch {
    pub fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("nbeam-tuner-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        Scratch(dir)
    }

    pub fn file(&self, name: &str, text: &str) -> std::path::PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).expect("write");
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A command's stdout as the one JSON object it prints.
pub fn json_of(out: &std::process::Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}); status {:?}; stderr {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    })
}
