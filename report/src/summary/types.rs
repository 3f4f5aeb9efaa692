//! The parts of a [`RunSummary`](super::RunSummary): counters, the pipeline's
//! statistics, each process, the CPU, how the run ended and what was restarted.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use nbeam_logger::process::TopicCounts;
use nbeam_shared::node::Percentiles;
use nbeam_shared::rt::RtReport;

/// What the plant and the controller corrected. A pipeline run has the
/// plant's counts only (`None` when the plant left no report); the
/// controller's are in its process's `counters` there, so these two are
/// written for in-process runs only.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub plant_saturated: Option<u64>,
    pub plant_non_finite_replaced: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_singularity_floored: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_non_finite_replaced: Option<u64>,
}

/// The transport and the plant's clock in a pipeline run. `None` where the
/// process that knows it (the logger or the plant) left no report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PipelineStats {
    /// Gaps in `seq`, summed over the topics the logger records.
    pub samples_lost: u64,
    pub duplicates: u64,
    pub incomplete_periods: Option<u64>,
    /// The log holds every period up to and including this one.
    pub log_complete_through: Option<u64>,
    pub ticks: Option<u64>,
    /// Seconds from tick 0 to the end of the last period.
    pub loop_s: Option<f64>,
    pub periods_per_second: Option<f64>,
    pub deadline_misses: Option<u64>,
    pub late_commands: Option<u64>,
    pub safe_command_periods: Option<u64>,
    /// Command `k` received minus measurement `k` sent, as the plant saw it.
    pub loop_latency_us: Option<Percentiles>,
    /// Actual minus scheduled tick time (real time only).
    pub tick_lateness_us: Option<Percentiles>,
    /// The logger's sequence check, by topic.
    pub topics: Option<BTreeMap<String, TopicCounts>>,
}

/// One process of a pipeline run: how it exited, as the supervisor saw it,
/// and what its report says (`None` throughout when it left none).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessSummary {
    pub pid: Option<u32>,
    /// The exit as a phrase, e.g. "exit status 0".
    pub exit: Option<String>,
    /// It ended by itself with status 0.
    pub clean: bool,
    /// It left a report.
    pub report: bool,
    pub ended_by: Option<String>,
    pub handled: Option<u64>,
    pub handling_us: Option<Percentiles>,
    pub cpu_user_s: Option<f64>,
    pub cpu_system_s: Option<f64>,
    pub rejected: Option<u64>,
    pub counters: Option<BTreeMap<String, u64>>,
    pub wait: Option<String>,
    pub realtime: Option<RtReport>,
    pub peak_rss_kib: Option<u64>,
}

/// The CPU time of the four processes against the run's wall time.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CpuSummary {
    pub total_s: f64,
    pub wall_s: f64,
    pub share_of_one_core: f64,
    pub share_of_machine: f64,
    /// Written as a float (`2.0`), as the division it feeds.
    pub cores: f64,
}

/// How a pipeline run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum EndingSummary {
    Completed,
    Interrupted,
    ProcessFailed {
        /// The role of the process that failed.
        process: String,
        /// How it ended, e.g. "killed by signal 9 (SIGKILL)".
        how: String,
        /// The plant's last reported period when the failure was seen.
        tick: Option<u64>,
    },
}

/// A process the supervisor started again after it failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RestartSummary {
    pub role: String,
    /// How the failed instance ended.
    pub how: String,
    /// The plant's last reported period when the failure was seen.
    pub tick: Option<u64>,
    /// Seconds into the watch when it was started again.
    pub at_s: f64,
    pub old_pid: u32,
    pub new_pid: u32,
}
