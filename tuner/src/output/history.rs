//! `history.csv`: one row per costed trial, its columns those of the
//! search, the cost, and what the trial mode adds (timing, attempts).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::{io, opt, OutputError};
use crate::plan::Plan;
use crate::robust::Spread;
use crate::space::Value;
use crate::tune::{TrialMode, TrialRow};

/// The columns `history.csv` adds with `[tuning.robust]`: the spread of
/// each candidate over its cases.
pub const ROBUST_COLUMNS: [&str; 10] = [
    "n_cases",
    "cost_min",
    "cost_max",
    "cost_mean",
    "settled_cases",
    "ts_worst",
    "ts_mean",
    "ey_inf_worst",
    "uc_inf_worst",
    "worst_case",
];

/// The columns `history.csv` adds for real-time trials: each trial's timing.
pub const TIMING_COLUMNS: [&str; 6] = [
    "loop_latency_p50_us",
    "loop_latency_p99_us",
    "tick_lateness_p99_us",
    "deadline_misses",
    "safe_command_periods",
    "cpu_s",
];

/// Which columns `history.csv` has beyond the search's own.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Extra {
    /// Real-time trials: [`TIMING_COLUMNS`].
    pub timing: bool,
    /// Slurm steps: `attempts`, how many steps a trial took.
    pub attempts: bool,
}

impl Extra {
    pub fn of(mode: &TrialMode) -> Extra {
        Extra {
            timing: mode.timed(),
            attempts: mode.launcher() == "slurm",
        }
    }
}

/// The header of `history.csv` with the columns `extra` adds.
pub fn history_header_of(plan: &Plan, extra: Extra) -> String {
    let mut header = history_header(plan);
    if extra.timing {
        for c in TIMING_COLUMNS {
            header.push(',');
            header.push_str(c);
        }
    }
    if extra.attempts {
        header.push_str(",attempts");
    }
    header
}

/// One row of `history.csv` under [`history_header_of`]: a trial without
/// timing (one that failed) leaves its timing columns empty.
pub fn history_line_of(row: &TrialRow, extra: Extra) -> String {
    let mut line = history_line(row);
    if extra.timing {
        let cols = match &row.evaluation.timing {
            Some(t) => [
                format!("{:?}", t.loop_latency_p50_us),
                format!("{:?}", t.loop_latency_p99_us),
                format!("{:?}", t.tick_lateness_p99_us),
                t.deadline_misses.to_string(),
                t.safe_command_periods.to_string(),
                format!("{:?}", t.cpu_s),
            ],
            None => Default::default(),
        };
        for c in cols {
            line.push(',');
            line.push_str(&c);
        }
    }
    if extra.attempts {
        line.push(',');
        line.push_str(&row.attempts.to_string());
    }
    line
}

/// The header of `history.csv`.
pub fn history_header(plan: &Plan) -> String {
    let mut cols = vec!["generation".to_string(), "particle".to_string()];
    cols.extend(plan.space.names().iter().map(|n| n.to_string()));
    cols.extend(
        [
            "cost",
            "status",
            "settling_time",
            "uc_inf",
            "constraint_broken",
            "digest",
        ]
        .map(String::from),
    );
    if plan.cases.robust().is_some() {
        cols.extend(ROBUST_COLUMNS.map(String::from));
    }
    cols.join(",")
}

/// The generation of a row, or `baseline` for the scenario's own gains.
pub(super) fn generation_label(row: &TrialRow) -> String {
    row.generation
        .map_or("baseline".to_string(), |g| g.to_string())
}

/// One row of `history.csv`; floats print so that they parse back exactly.
pub fn history_line(row: &TrialRow) -> String {
    let e = &row.evaluation;
    let mut cols = vec![generation_label(row), row.particle.to_string()];
    cols.extend(row.values.iter().map(Value::text));
    cols.push(format!("{:?}", e.cost));
    cols.push(e.status.as_str().to_string());
    cols.push(opt(e.settling_time));
    cols.push(opt(e.uc_inf));
    cols.push(e.constraint_broken.to_string());
    cols.push(e.digest.clone().unwrap_or_default());
    if let Some(spread) = &row.robust {
        cols.extend(spread_columns(spread));
    }
    cols.join(",")
}

fn spread_columns(s: &Spread) -> [String; 10] {
    [
        s.n_cases.to_string(),
        format!("{:?}", s.cost_min),
        format!("{:?}", s.cost_max),
        format!("{:?}", s.cost_mean),
        s.settled_cases.to_string(),
        opt(s.ts_worst),
        opt(s.ts_mean),
        opt(s.ey_inf_worst),
        opt(s.uc_inf_worst),
        s.worst_case.to_string(),
    ]
}

/// `history.csv`, appended one generation at a time and flushed, so an
/// abrupt end loses at most the generation in flight.
pub struct HistoryWriter {
    path: PathBuf,
    out: BufWriter<File>,
    extra: Extra,
}

impl HistoryWriter {
    pub fn create(path: &Path, plan: &Plan, extra: Extra) -> Result<HistoryWriter, OutputError> {
        let file = File::create(path).map_err(io(path))?;
        let mut w = HistoryWriter {
            path: path.to_path_buf(),
            out: BufWriter::new(file),
            extra,
        };
        writeln!(w.out, "{}", history_header_of(plan, extra)).map_err(io(path))?;
        Ok(w)
    }

    pub fn append(&mut self, rows: &[TrialRow]) -> Result<(), OutputError> {
        for r in rows {
            writeln!(self.out, "{}", history_line_of(r, self.extra)).map_err(io(&self.path))?;
        }
        self.out.flush().map_err(io(&self.path))
    }
}
