//! What every pipeline process shares: its command line, start-up, the
//! report it leaves in the run directory, the checks on every input sample,
//! and the loop of a stage that turns one topic into another.

mod args;
mod report;
mod sequenced;
mod transform;

pub use args::{exit_with, load_scenario, NodeArgs, NodeCli};
pub use report::{ns_histogram, report_path, write_report, Percentiles, ProcessReport};
pub use sequenced::{judge, Sequenced, Verdict};
pub use transform::{patience, run_transform, Transform};
