//! The run as one MCAP file, `run.mcap`, beside the per-topic CSV files:
//! what Foxglove, PlotJuggler and rerun open directly.
//!
//! One channel per topic (`measurement`, `truth`, `estimate`, `command`),
//! each with a JSON Schema (`jsonschema`) and JSON messages (`json`) holding
//! every field of the sample except its padding, both made from the
//! sample's description ([`schema`], [`codec`]). Log time and publish time
//! are the sample's `stamp_ns` (CLOCK_MONOTONIC ns, so comparable only
//! within one boot of one machine); the message sequence is `seq` modulo
//! 2³². Non-finite floats are written as `null` (JSON has no NaN).
//!
//! Messages go into zstd-compressed chunks that are built in memory and
//! written whole: a chunk is closed when it reaches [`CHUNK_SIZE`]
//! uncompressed bytes or at every [`McapLog::flush`] (the logger flushes
//! every `pipeline.flush_interval`), whichever comes first. So the file on
//! disk always ends at a chunk (and its message indexes); a killed logger
//! loses only the chunk it was filling. [`McapLog::finish`] adds the summary
//! (schemas, channels, chunk indexes, statistics), the footer and the
//! closing magic.

pub mod codec;
mod schema;
mod writer;

#[cfg(test)]
mod codec_tests;
#[cfg(test)]
mod tests;

use std::path::PathBuf;

pub use codec::{decode, encode, DecodeError, Problem};
pub use schema::{schema, schema_of, Channel, CHANNELS, TOPICS};
pub use writer::{McapLog, RunInfo};

pub const FILE_NAME: &str = "run.mcap";

/// Target uncompressed size of a chunk. At 1 kHz one period is four
/// messages of about 1 KiB together, so a chunk holds about 250 periods when
/// the flush interval does not close it first (as in lockstep runs, which
/// are far faster than real time).
pub const CHUNK_SIZE: u64 = 256 * 1024;

#[derive(Debug, thiserror::Error)]
pub enum McapLogError {
    #[error("creating {path}: {source}")]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing {path}: {source}")]
    Write {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}
