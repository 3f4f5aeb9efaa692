//! `--resume RUN_DIR`: the rows an interrupted campaign left in its
//! `history.csv`, so that the same campaign, run again, takes each finished
//! trial's result from them instead of running it. The swarm is seeded, so
//! it proposes the same candidates in the same order; a row is used only
//! where the candidate's every value is the row's, bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::cost::{Evaluation, Status, TrialTiming};
use crate::output::{history_header_of, Extra, TIMING_COLUMNS};
use crate::plan::Plan;

/// Why a history cannot be resumed.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    #[error("reading {path}: {source} (--resume takes the directory of an earlier campaign)")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: its columns are not this campaign's ({found:?}); resume it with the tuning file and options that made it")]
    Header { path: PathBuf, found: String },
    #[error("{path} line {line}: {what}")]
    Row {
        path: PathBuf,
        line: usize,
        what: String,
    },
    #[error("--resume of a [tuning.robust] campaign is not supported: its rows hold a spread over cases; run it again from the start")]
    Robust,
}

/// A finished trial of the earlier campaign.
#[derive(Clone, Debug, PartialEq)]
pub struct Done {
    pub values: Vec<String>,
    pub evaluation: Evaluation,
    pub attempts: u32,
}

/// The earlier campaign's rows by (generation, particle), with their text.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Resumed {
    header: String,
    rows: BTreeMap<(u32, usize), (Done, String)>,
}

impl Resumed {
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The row of particle `i` of generation `g`, if its values are `values`.
    pub fn get(&self, g: u32, i: usize, values: &[String]) -> Option<&Done> {
        self.rows
            .get(&(g, i))
            .map(|(d, _)| d)
            .filter(|d| d.values == values)
    }

    /// The rows of every file of `paths` that exists (at least one must),
    /// each a `history.csv` of this plan with the timing columns of
    /// real-time trials when `timed`; later files add to earlier ones.
    pub fn load(paths: &[PathBuf], plan: &Plan, timed: bool) -> Result<Resumed, ResumeError> {
        if plan.cases.robust().is_some() {
            return Err(ResumeError::Robust);
        }
        let mut all = Resumed::default();
        let mut read_any = None;
        for path in paths {
            match std::fs::read_to_string(path) {
                Ok(text) => {
                    all.add(path, &text, plan, timed)?;
                    read_any = Some(());
                }
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(source) => {
                    return Err(ResumeError::Read {
                        path: path.clone(),
                        source,
                    })
                }
            }
        }
        read_any.ok_or_else(|| ResumeError::Read {
            path: paths.first().cloned().unwrap_or_default(),
            source: std::io::ErrorKind::NotFound.into(),
        })?;
        Ok(all)
    }

    fn add(
        &mut self,
        path: &Path,
        text: &str,
        plan: &Plan,
        timed: bool,
    ) -> Result<(), ResumeError> {
        let mut lines: Vec<&str> = text.lines().collect();
        if !text.ends_with('\n') {
            // The last line was cut short by whatever stopped the campaign.
            lines.pop();
        }
        let header = lines.first().copied().unwrap_or_default();
        let strip = |h: &str| h.strip_suffix(",attempts").unwrap_or(h).to_string();
        let ours = history_header_of(
            plan,
            Extra {
                timing: timed,
                attempts: false,
            },
        );
        if strip(header) != ours {
            return Err(ResumeError::Header {
                path: path.to_path_buf(),
                found: header.to_string(),
            });
        }
        self.header = header.to_string();
        let columns: Vec<&str> = header.split(',').collect();
        let dims = plan.space.names().len();
        for (n, line) in lines.iter().enumerate().skip(1) {
            let row_error = |what: String| ResumeError::Row {
                path: path.to_path_buf(),
                line: n + 1,
                what,
            };
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != columns.len() {
                return Err(row_error(format!(
                    "{} fields where the header has {}",
                    fields.len(),
                    columns.len()
                )));
            }
            let Ok(g) = fields[0].parse::<u32>() else {
                continue; // the baseline runs again: it sets the cost's limits
            };
            let i = fields[1]
                .parse::<usize>()
                .map_err(|e| row_error(format!("particle {:?}: {e}", fields[1])))?;
            let done = parse_row(&columns, &fields, dims).map_err(row_error)?;
            self.rows.insert((g, i), (done, line.to_string()));
        }
        Ok(())
    }

    /// Every row known, as a history file at `path` (written whole, then
    /// renamed), so that nothing finished is lost however often a resumed
    /// campaign is stopped again.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let mut text = format!("{}\n", self.header);
        for (_, line) in self.rows.values() {
            text.push_str(line);
            text.push('\n');
        }
        let tmp = path.with_extension("csv.part");
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, path)
    }
}

fn parse_row(columns: &[&str], fields: &[&str], dims: usize) -> Result<Done, String> {
    let at = |name: &str| columns.iter().position(|c| *c == name);
    let field = |name: &str| {
        at(name)
            .map(|i| fields[i])
            .ok_or_else(|| format!("no column {name}"))
    };
    let real = |name: &str| -> Result<f64, String> {
        let f = field(name)?;
        f.parse::<f64>().map_err(|e| format!("{name} {f:?}: {e}"))
    };
    let opt_real = |name: &str| -> Result<Option<f64>, String> {
        match field(name)? {
            "" => Ok(None),
            _ => real(name).map(Some),
        }
    };
    let status = match field("status")? {
        "settled" => Status::Settled,
        "unsettled" => Status::Unsettled,
        "non_finite" => Status::NonFinite,
        "failed" => Status::Failed,
        "panicked" => Status::Panicked,
        other => return Err(format!("status {other:?}")),
    };
    let timing = if TIMING_COLUMNS.iter().all(|c| at(c).is_some())
        && !field(TIMING_COLUMNS[0])?.is_empty()
    {
        let count = |name: &str| -> Result<u64, String> {
            let f = field(name)?;
            f.parse::<u64>().map_err(|e| format!("{name} {f:?}: {e}"))
        };
        Some(TrialTiming {
            loop_latency_p50_us: real("loop_latency_p50_us")?,
            loop_latency_p99_us: real("loop_latency_p99_us")?,
            tick_lateness_p99_us: real("tick_lateness_p99_us")?,
            deadline_misses: count("deadline_misses")?,
            safe_command_periods: count("safe_command_periods")?,
            cpu_s: real("cpu_s")?,
        })
    } else {
        None
    };
    let digest = field("digest")?;
    Ok(Done {
        values: fields[2..2 + dims].iter().map(|v| v.to_string()).collect(),
        evaluation: Evaluation {
            cost: real("cost")?,
            status,
            constraint_broken: field("constraint_broken")? == "true",
            settling_time: opt_real("settling_time")?,
            uc_inf: opt_real("uc_inf")?,
            digest: (!digest.is_empty()).then(|| digest.to_string()),
            detail: None,
            timing,
        },
        attempts: match at("attempts") {
            Some(i) => fields[i]
                .parse()
                .map_err(|e| format!("attempts {:?}: {e}", fields[i]))?,
            None => 1,
        },
    })
}
