//! The run as one MCAP file, `run.mcap`, beside the per-topic CSV files:
//! what Foxglove, PlotJuggler and rerun open directly.
//!
//! One channel per topic (`measurement`, `truth`, `estimate`, `command`),
//! each with a ROS 2 message definition (`ros2msg`) and CDR messages
//! (`cdr`) holding every field of the sample except its padding, both made
//! from the sample's description ([`cdr`]; why CDR is said there). Log time
//! and publish time are the sample's `stamp_ns` (CLOCK_MONOTONIC ns, so
//! comparable only within one boot of one machine); the message sequence is
//! `seq` modulo 2³². Files written before CDR hold JSON messages with JSON
//! Schemas ([`codec`], [`schema`]); [`decode_message`] reads both.
//!
//! Messages go into zstd-compressed chunks that are built in memory and
//! written whole: a chunk is closed when it reaches [`CHUNK_SIZE`]
//! uncompressed bytes or at every [`McapLog::flush`] (the logger flushes
//! every `pipeline.flush_interval`), whichever comes first. So the file on
//! disk always ends at a chunk (and its message indexes); a killed logger
//! loses only the chunk it was filling. [`McapLog::finish`] adds the summary
//! (schemas, channels, chunk indexes, statistics), the footer and the
//! closing magic.

pub mod cdr;
pub mod codec;
mod schema;
mod writer;

#[cfg(test)]
mod codec_tests;
#[cfg(test)]
mod tests;

use std::path::PathBuf;

pub use codec::{DecodeError, Problem};
pub use schema::{schema, schema_of, Channel, CHANNELS, TOPICS};
pub use writer::{McapLog, RunInfo};

pub const FILE_NAME: &str = "run.mcap";

/// The sample of type `T` in a message of `message_encoding` (the channel's):
/// `cdr`, or `json` for files written before CDR.
pub fn decode_message<T: Channel>(
    message_encoding: &str,
    data: &[u8],
    index: u64,
) -> Result<T, DecodeError> {
    match message_encoding {
        cdr::MESSAGE_ENCODING => cdr::decode(data, index),
        "json" => codec::decode(data, index),
        other => Err(DecodeError::of::<T>(
            index,
            None,
            Problem::Encoding(other.to_string()),
        )),
    }
}

/// Target uncompressed size of a chunk. One period is four messages of
/// about 0.35 KiB together with their records, so a chunk holds about 700
/// periods when the flush interval does not close it first (as in lockstep
/// runs, which are far faster than real time).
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
