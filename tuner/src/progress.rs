//! The progress bar on a terminal: one line per generation, replaced as the
//! tuning goes, and the notes printed above it.

use indicatif::{ProgressBar, ProgressStyle};

use nbeam_tuner::space::OnBound;
use nbeam_tuner::tune::TrialRow;

/// The bar, or nothing when stderr is not a terminal or the summary is JSON.
pub struct Progress {
    bar: Option<ProgressBar>,
    stop_noted: bool,
}

impl Progress {
    pub fn new(show: bool, generations: u32) -> Progress {
        Progress {
            bar: show.then(|| bar(generations)),
            stop_noted: false,
        }
    }

    pub fn note(&self, text: &str) {
        if let Some(bar) = &self.bar {
            bar.println(text);
        }
    }

    pub fn baseline(&self, row: &TrialRow) {
        self.note(&format!(
            "scenario's own gains: cost {:.4} ({})",
            row.evaluation.cost,
            row.evaluation.status.as_str()
        ));
    }

    /// Show a completed generation; `stopping` says a stop was asked for.
    pub fn generation(&mut self, done: &Generation<'_>, stopping: bool) {
        let Some(bar) = &self.bar else {
            return;
        };
        let rows = done.rows;
        let mean = rows.iter().map(|r| r.evaluation.cost).sum::<f64>() / rows.len().max(1) as f64;
        let rate = done.trials as f64 / done.elapsed_s.max(1e-9);
        let runs = match done.cases {
            0 | 1 => String::new(),
            n => format!(" ({:.0} runs/s)", rate * n as f64),
        };
        bar.set_position(u64::from(done.index) + 1);
        bar.set_message(format!(
            "best {:.4}  mean {:.4}  {rate:.1} trials/s{runs}{}",
            done.best.evaluation.cost,
            mean,
            on_bounds_note(done.on_bounds)
        ));
        if stopping && !self.stop_noted {
            self.stop_noted = true;
            bar.println("stopping after this generation (Ctrl-C again to abandon it)");
        }
    }

    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// What the bar shows of a generation.
pub struct Generation<'a> {
    pub index: u32,
    pub rows: &'a [TrialRow],
    pub best: &'a TrialRow,
    /// The best's parameters on a bound of the box.
    pub on_bounds: &'a [OnBound],
    pub trials: u64,
    /// Trials per candidate.
    pub cases: usize,
    pub elapsed_s: f64,
}

/// The best's parameters on a bound, named with their bound, and the advice.
fn on_bounds_note(found: &[OnBound]) -> String {
    if found.is_empty() {
        return String::new();
    }
    let names: Vec<String> = found
        .iter()
        .map(|b| format!("{} {}", b.parameter, b.bound.as_str()))
        .collect();
    let them = if names.len() == 1 { "it" } else { "them" };
    format!(
        "  best on a bound: {} (widen {them} in [tuning.parameters])",
        names.join(", ")
    )
}

fn bar(generations: u32) -> ProgressBar {
    let bar = ProgressBar::new(u64::from(generations));
    bar.set_style(
        ProgressStyle::with_template("{bar:30} generation {pos}/{len}  {msg}  [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}
