//! The run's record. [`metrics::MetricsAccumulator`] turns the stream of
//! [`StepRecord`](nbeam_shared::record::StepRecord)s into the summary; the
//! in-process simulator and the pipeline's logger process feed it the same
//! records, so both report the same numbers.

pub mod csv;
mod fields;
pub mod live;
pub mod mcap_log;
pub mod metrics;
pub mod process;

pub use metrics::{Metrics, MetricsAccumulator, MetricsSpec};
