//! The actuator's report (`plant.report.json`): the loop's timing and what
//! the library corrected, and how the run ended.

use serde::{Deserialize, Serialize};

use nbeam_shared::node::{Percentiles, ProcessReport};

/// The report of the process on the actuator side of the loop.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ActuatorReport {
    #[serde(flatten)]
    pub process: ProcessReport,
    /// The hardware's name.
    #[serde(default)]
    pub hardware: String,
    pub mode: String,
    pub ticks: u64,
    /// Seconds from tick 0 to the end of the last period.
    #[serde(default)]
    pub loop_s: f64,
    /// Command `k` received minus measurement `k` sent.
    pub loop_latency_us: Percentiles,
    /// Actual minus scheduled tick time (real time only).
    pub tick_lateness_us: Percentiles,
    pub deadline_misses: u64,
    /// Commands that arrived after their deadline (discarded).
    pub late_commands: u64,
    /// Periods in which the safe command was applied after missed
    /// commands or a hardware fault.
    pub safe_command_periods: u64,
    /// Periods in which the hardware's limits changed the command.
    pub saturated: u64,
    /// Non-finite commands, answered with the safe command.
    pub non_finite_replaced: u64,
    /// Readings that failed or were not finite.
    #[serde(default)]
    pub read_faults: u64,
    /// Writes (or safe commands) the hardware refused.
    #[serde(default)]
    pub write_faults: u64,
    /// The last hardware fault, with its period.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub last_fault: String,
}

/// How a run of the loop ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ending {
    EndOfRun,
    Stopped,
    Terminated,
    /// The hardware faulted for too many periods in a row, or would not start.
    HardwareFailed(String),
}

impl Ending {
    pub fn as_str(&self) -> &str {
        match self {
            Ending::EndOfRun => "end of run",
            Ending::Stopped => "stopped",
            Ending::Terminated => "terminated",
            Ending::HardwareFailed(why) => why,
        }
    }
}
