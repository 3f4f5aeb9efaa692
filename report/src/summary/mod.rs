//! The run's summary, `summary.json`: what `supervisor simulate` (an
//! in-process run) and `supervisor run` (a pipeline run) report, typed, read
//! back from a run directory, and as text for a terminal.
//!
//! Both kinds of run share the first fields; the sections only a pipeline run
//! has are `None` for an in-process run and then not written, so each kind's
//! JSON has the keys it always had.
//!
//! Non-finite floats: serde_json writes NaN and ±inf as `null`. Reading goes
//! through [`Lenient`], which reads such a `null` back as NaN
//! wherever a plain `f64` stands (in [`Metrics`], [`FinalState`] and the
//! fields here alike), so a diverging run's summary reads and writes back
//! the same. Metrics or a final state this version cannot read at all (a
//! field missing) read as `None` rather than losing the rest of the summary.

mod text;
mod types;

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;

use nbeam_logger::metrics::Metrics;
use nbeam_logger::process::FinalState;

use nbeam_shared::json::Lenient;

use crate::ReportError;

pub use text::{settling_line, text};
pub use types::{
    Counters, CpuSummary, EndingSummary, PipelineStats, ProcessSummary, RestartSummary,
};

/// The name of the summary inside a run directory.
pub const FILE_NAME: &str = "summary.json";

/// One run's summary. `None` in the first fields where a pipeline run's
/// logger left no report; the later ones are `None` for an in-process run.
/// Read it with [`RunSummary::from_json`] or [`RunSummary::read`], which
/// take `null` for NaN; write it with [`RunSummary::to_json`] or
/// [`RunSummary::to_json_pretty`], which keep the keys in the order the file
/// always had.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub scenario: String,
    /// `inproc`, `lockstep` or `realtime`.
    pub mode: String,
    pub ts: f64,
    pub duration: f64,
    /// Control periods logged.
    pub steps: Option<u64>,
    #[serde(default, deserialize_with = "readable_or_none")]
    pub metrics: Option<Metrics>,
    #[serde(rename = "final", default, deserialize_with = "readable_or_none")]
    pub final_state: Option<FinalState>,
    pub trajectory_digest: Option<String>,
    pub counters: Counters,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<PipelineStats>,
    /// By role: `controller`, `estimator`, `logger`, `plant`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub processes: Option<BTreeMap<String, ProcessSummary>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<CpuSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ending: Option<EndingSummary>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_dir: Option<String>,
    /// The iceoryx2 service prefix of the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prefix: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stale_nodes_cleaned: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restarts: Option<Vec<RestartSummary>>,
    /// Across hosts: what each side of the link counted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<nbeam_shared::link_report::LinkSummary>,
}

/// A section read as `None` when it is `null` or this version cannot read it.
fn readable_or_none<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let value = Value::deserialize(d)?;
    Ok(Option::<T>::deserialize(Lenient(value)).ok().flatten())
}

impl RunSummary {
    /// Read a summary from a JSON value, `null` floats as NaN.
    pub fn from_value(value: Value) -> Result<RunSummary, serde_json::Error> {
        RunSummary::deserialize(Lenient(value))
    }

    /// Read a summary from JSON text, `null` floats as NaN.
    pub fn from_json(text: &str) -> Result<RunSummary, serde_json::Error> {
        RunSummary::from_value(serde_json::from_str(text)?)
    }

    /// The summary on one line, as `--json` prints it: keys in alphabetical
    /// order at every level.
    pub fn to_json(&self) -> Result<String, serde_json::Error> {
        serde_json::to_value(self).map(|v| v.to_string())
    }

    /// The summary as `summary.json` holds it: pretty-printed, keys in
    /// alphabetical order at every level.
    pub fn to_json_pretty(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(&serde_json::to_value(self)?)
    }

    /// `run_dir/summary.json`, or `None` when the run left none.
    pub fn read(run_dir: &Path) -> Result<Option<RunSummary>, ReportError> {
        let path = run_dir.join(FILE_NAME);
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(ReportError::reading(&path))?;
        let json_error = |message: String| ReportError::Json {
            path: path.clone(),
            message: format!("{message}; delete it to report without it"),
        };
        let value: Value =
            serde_json::from_str(&text).map_err(|e| json_error(format!("not valid JSON ({e})")))?;
        RunSummary::from_value(value)
            .map(Some)
            .map_err(|e| json_error(format!("not a run summary ({e})")))
    }
}

#[cfg(test)]
pub(crate) mod tests;
