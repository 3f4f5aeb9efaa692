//! [`McapLog`]: the file's header records, one message per sample, chunks
//! closed on flush, and the summary at the end.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};

use super::schema::{Channel, CHANNELS};
use super::{cdr, McapLogError, CHUNK_SIZE, FILE_NAME};

/// The chunks' zstd level.
pub const ZSTD_LEVEL: u32 = 1;

/// `mcap` library string in the file header.
const LIBRARY: &str = concat!("nbeam-logger ", env!("CARGO_PKG_VERSION"));

/// What the file records about the run, as an MCAP metadata record `nbeam.run`.
#[derive(Debug, Clone, Default)]
pub struct RunInfo {
    pub scenario: String,
    pub mode: String,
    pub ts: f64,
    pub prefix: String,
    /// The scenario file's text, attached as `scenario.toml`.
    pub scenario_toml: Option<String>,
}

/// The MCAP writer of a run.
pub struct McapLog {
    writer: Writer<File>,
    channels: [u16; CHANNELS.len()],
    path: PathBuf,
    buf: Vec<u8>,
}

/// The error of a write to `path`; the path is copied only when there is one.
fn writing(path: &Path) -> impl FnOnce(mcap::McapError) -> McapLogError + '_ {
    move |source| McapLogError::Write {
        path: path.to_path_buf(),
        source,
    }
}

impl McapLog {
    /// Create `dir/run.mcap` with its schemas, channels, metadata and the
    /// scenario as an attachment.
    pub fn create(dir: &Path, info: &RunInfo) -> Result<McapLog, McapLogError> {
        let path = dir.join(FILE_NAME);
        let mut writer = open_writer(&path)?;
        write_run_info(&mut writer, info).map_err(writing(&path))?;
        let channels = add_channels(&mut writer, &info.prefix).map_err(writing(&path))?;
        Ok(McapLog {
            writer,
            channels,
            path,
            buf: Vec::with_capacity(512),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write `sample` as a message of its channel, timed by its `stamp_ns`.
    pub fn log<T: Channel>(&mut self, sample: &T) -> Result<(), McapLogError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        cdr::encode(sample, &mut buf);
        let written = self.log_encoded(sample, &buf);
        self.buf = buf;
        written
    }

    /// Write `message`, the CDR message of `sample` (see [`cdr::encode`]),
    /// for a caller that sends the same bytes elsewhere too.
    pub fn log_encoded<T: Channel>(
        &mut self,
        sample: &T,
        message: &[u8],
    ) -> Result<(), McapLogError> {
        let header = MessageHeader {
            channel_id: self.channels[T::INDEX],
            // The record's sequence is 32 bits; `seq` itself is in the message.
            sequence: sample.seq() as u32,
            log_time: sample.stamp_ns(),
            publish_time: sample.stamp_ns(),
        };
        self.writer
            .write_to_known_channel(&header, message)
            .map_err(writing(&self.path))
    }

    /// Close the current chunk and write it out: everything logged so far
    /// survives a crash of this process from here on.
    pub fn flush(&mut self) -> Result<(), McapLogError> {
        self.writer.flush().map_err(writing(&self.path))
    }

    /// Write the last chunk, the summary and the footer, and sync the file.
    pub fn finish(mut self) -> Result<mcap::Summary, McapLogError> {
        let summary = self.writer.finish().map_err(writing(&self.path))?;
        let path = self.path;
        let file = self.writer.into_inner();
        file.sync_data()
            .map_err(|source| McapLogError::Io { path, source })?;
        Ok(summary)
    }
}

fn open_writer(path: &Path) -> Result<Writer<File>, McapLogError> {
    let file = File::create(path).map_err(|source| McapLogError::Create {
        path: path.to_path_buf(),
        source,
    })?;
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        // zstd's fastest level: at its default (3) compression was half of
        // the logger's CPU in lockstep; level 1 costs about as much as LZ4
        // and keeps the file 15 % smaller (2.4 MB for 10 000 periods).
        .compression_level(ZSTD_LEVEL)
        .chunk_size(Some(CHUNK_SIZE))
        // Chunks are built in memory and written whole, so the file
        // never holds half a chunk (see the module comment).
        .disable_seeking(true)
        // Compress in the logger's own thread: the pipeline shares the
        // machine's cores with the plant's clock.
        .compression_threads(0)
        .library(LIBRARY)
        .create(file)
        .map_err(writing(path))
}

/// The `nbeam.run` metadata record and the scenario attachment.
fn write_run_info(writer: &mut Writer<File>, info: &RunInfo) -> Result<(), mcap::McapError> {
    let metadata = BTreeMap::from([
        ("scenario".to_string(), info.scenario.clone()),
        ("mode".to_string(), info.mode.clone()),
        ("ts".to_string(), format!("{:?}", info.ts)),
        ("prefix".to_string(), info.prefix.clone()),
        ("time".to_string(), "CLOCK_MONOTONIC ns".to_string()),
    ]);
    writer.write_metadata(&Metadata {
        name: "nbeam.run".to_string(),
        metadata,
    })?;
    if let Some(text) = &info.scenario_toml {
        writer.attach(&Attachment {
            log_time: 0,
            create_time: 0,
            name: "scenario.toml".to_string(),
            media_type: "application/toml".to_string(),
            data: Cow::Borrowed(text.as_bytes()),
        })?;
    }
    Ok(())
}

/// One schema and channel per topic; the ids in [`CHANNELS`] order.
fn add_channels(
    writer: &mut Writer<File>,
    prefix: &str,
) -> Result<[u16; CHANNELS.len()], mcap::McapError> {
    let mut ids = [0u16; CHANNELS.len()];
    for (id, channel) in ids.iter_mut().zip(&CHANNELS) {
        let schema_id = writer.add_schema(
            &cdr::type_name(channel),
            cdr::SCHEMA_ENCODING,
            cdr::definition(channel).as_bytes(),
        )?;
        let meta = BTreeMap::from([(
            "iceoryx2_service".to_string(),
            format!("{prefix}/{}", channel.topic),
        )]);
        *id = writer.add_channel(schema_id, channel.topic, cdr::MESSAGE_ENCODING, &meta)?;
    }
    Ok(ids)
}
