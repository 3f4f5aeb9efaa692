//! The run as one MCAP file, `run.mcap`, beside the per-topic CSV files:
//! what Foxglove, PlotJuggler and rerun open directly.
//!
//! One channel per topic (`measurement`, `truth`, `estimate`, `command`),
//! each with a JSON Schema (`jsonschema`) and JSON messages (`json`) holding
//! every field of the sample except its padding. Log time and publish time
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

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use nbeam_shared::ipc::topic;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

pub const FILE_NAME: &str = "run.mcap";

/// Target uncompressed size of a chunk. At 1 kHz one period is four
/// messages of about 1 KiB together, so a chunk holds about 250 periods when
/// the flush interval does not close it first (as in lockstep runs, which
/// are far faster than real time).
pub const CHUNK_SIZE: u64 = 256 * 1024;

/// `mcap` library string in the file header.
const LIBRARY: &str = concat!("nbeam-logger ", env!("CARGO_PKG_VERSION"));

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
    #[error("encoding a {topic} message for {path}: {source}")]
    Encode {
        path: PathBuf,
        topic: &'static str,
        source: serde_json::Error,
    },
}

/// A float that is `null` in JSON when it is not finite.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Real(pub f64);

impl Serialize for Real {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        // serde_json writes non-finite floats as null.
        s.serialize_f64(self.0)
    }
}

impl<'de> Deserialize<'de> for Real {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Real, D::Error> {
        Ok(Real(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
    }
}

fn reals<const N: usize>(v: [f64; N]) -> [Real; N] {
    v.map(Real)
}

/// [`Measurement`] as the JSON message of the `measurement` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasurementMsg {
    pub seq: u64,
    pub t: Real,
    pub stamp_ns: u64,
    pub y: Real,
    pub x_measured: [Real; 2],
    pub u_applied: Real,
    pub flags: u32,
}

/// [`PlantTruth`] as the JSON message of the `truth` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthMsg {
    pub seq: u64,
    pub t: Real,
    pub stamp_ns: u64,
    pub x: [Real; 2],
    pub d: Real,
    pub u_applied: Real,
    pub flags: u32,
}

/// [`Estimate`] as the JSON message of the `estimate` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimateMsg {
    pub seq: u64,
    pub stamp_ns: u64,
    pub x_hat: [Real; 2],
    pub k1_hat: Real,
    pub p_diag: [Real; 3],
    pub flags: u32,
}

/// [`Command`] as the JSON message of the `command` channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandMsg {
    pub seq: u64,
    pub stamp_ns: u64,
    pub u: Real,
    pub d_hat: Real,
    pub s: Real,
    pub s2: Real,
    pub flags: u32,
}

impl From<&Measurement> for MeasurementMsg {
    fn from(m: &Measurement) -> Self {
        MeasurementMsg {
            seq: m.seq,
            t: Real(m.t),
            stamp_ns: m.stamp_ns,
            y: Real(m.y),
            x_measured: reals(m.x_measured),
            u_applied: Real(m.u_applied),
            flags: m.flags,
        }
    }
}

impl From<&PlantTruth> for TruthMsg {
    fn from(t: &PlantTruth) -> Self {
        TruthMsg {
            seq: t.seq,
            t: Real(t.t),
            stamp_ns: t.stamp_ns,
            x: reals(t.x),
            d: Real(t.d),
            u_applied: Real(t.u_applied),
            flags: t.flags,
        }
    }
}

impl From<&Estimate> for EstimateMsg {
    fn from(e: &Estimate) -> Self {
        EstimateMsg {
            seq: e.seq,
            stamp_ns: e.stamp_ns,
            x_hat: reals(e.x_hat),
            k1_hat: Real(e.k1_hat),
            p_diag: reals(e.p_diag),
            flags: e.flags,
        }
    }
}

impl From<&Command> for CommandMsg {
    fn from(c: &Command) -> Self {
        CommandMsg {
            seq: c.seq,
            stamp_ns: c.stamp_ns,
            u: Real(c.u),
            d_hat: Real(c.d_hat),
            s: Real(c.s),
            s2: Real(c.s2),
            flags: c.flags,
        }
    }
}

/// One property of a schema: JSON type, description with unit, array length.
struct Prop {
    name: &'static str,
    ty: &'static str,
    len: usize,
    description: &'static str,
}

const fn p(name: &'static str, ty: &'static str, description: &'static str) -> Prop {
    Prop {
        name,
        ty,
        len: 0,
        description,
    }
}

const fn arr(name: &'static str, len: usize, description: &'static str) -> Prop {
    Prop {
        name,
        ty: "number",
        len,
        description,
    }
}

const SEQ: Prop = p("seq", "integer", "period k, from 0");
const STAMP: Prop = p(
    "stamp_ns",
    "integer",
    "CLOCK_MONOTONIC when published, ns (also the message's log and publish time)",
);

/// The channels: topic, schema name (the iceoryx2 type name), description, fields.
const CHANNELS: [(&str, &str, &str, &[Prop]); 4] = [
    (
        topic::MEASUREMENT,
        "nbeam::Measurement",
        "Measurement k, published by the plant at tick k",
        &[
            SEQ,
            p("t", "number", "plant time t_k = k Ts, s"),
            STAMP,
            p("y", "number", "output y = x1 + v"),
            arr("x_measured", 2, "measured [x1, x2]"),
            p(
                "u_applied",
                "number",
                "command applied over [t_{k-1}, t_k), after the plant's limits",
            ),
            p("flags", "integer", "bit 31: end of run"),
        ],
    ),
    (
        topic::TRUTH,
        "nbeam::PlantTruth",
        "Truth at tick k (simulation only), published once command k is applied",
        &[
            SEQ,
            p("t", "number", "plant time t_k, s"),
            STAMP,
            arr("x", 2, "true [x1, x2] at t_k"),
            p("d", "number", "disturbance d(t_k)"),
            p("u_applied", "number", "command applied over [t_k, t_{k+1})"),
            p(
                "flags",
                "integer",
                "1 deadline missed, 2 safe command, 4 saturated, 8 non-finite replaced; bit 31 end",
            ),
        ],
    ),
    (
        topic::ESTIMATE,
        "nbeam::Estimate",
        "Estimate k, published by the estimator",
        &[
            SEQ,
            STAMP,
            arr("x_hat", 2, "estimated [x1, x2]"),
            p("k1_hat", "number", "estimated stiffness K1"),
            arr(
                "p_diag",
                3,
                "diagonal of the covariance P (zeros for measured states)",
            ),
            p("flags", "integer", "bit 31: end of run"),
        ],
    ),
    (
        topic::COMMAND,
        "nbeam::Command",
        "Command k, published by the controller",
        &[
            SEQ,
            STAMP,
            p("u", "number", "requested input u_c for [t_k, t_{k+1})"),
            p(
                "d_hat",
                "number",
                "disturbance estimate d-hat (D-hat in the saturated law)",
            ),
            p("s", "number", "observer variable s"),
            p("s2", "number", "sliding variable s2 (SMC: s)"),
            p(
                "flags",
                "integer",
                "1 singular term floored, 2 non-finite replaced; bit 31 end",
            ),
        ],
    ),
];

/// The JSON Schema of a channel's messages.
fn json_schema(title: &str, description: &str, props: &[Prop]) -> serde_json::Value {
    use serde_json::{json, Map, Value};
    let mut properties = Map::new();
    for prop in props {
        let number_note = " (null where not finite)";
        let v = match (prop.len, prop.ty) {
            (0, "integer") => {
                json!({"type": "integer", "minimum": 0, "description": prop.description})
            }
            (0, ty) => {
                json!({"type": ty, "description": format!("{}{number_note}", prop.description)})
            }
            (n, ty) => json!({
                "type": "array",
                "items": {"type": ty},
                "minItems": n,
                "maxItems": n,
                "description": format!("{}{number_note}", prop.description),
            }),
        };
        properties.insert(prop.name.to_string(), v);
    }
    let required: Vec<Value> = props.iter().map(|p| Value::from(p.name)).collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

/// The JSON Schema of `topic`'s messages, as written into the file.
pub fn schema_of(topic: &str) -> Option<serde_json::Value> {
    CHANNELS
        .iter()
        .find(|(t, ..)| *t == topic)
        .map(|(_, name, description, props)| json_schema(name, description, props))
}

/// Names of the topics, in channel order.
pub const TOPICS: [&str; 4] = [
    topic::MEASUREMENT,
    topic::TRUTH,
    topic::ESTIMATE,
    topic::COMMAND,
];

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
    channels: [u16; 4],
    path: PathBuf,
    buf: Vec<u8>,
}

impl McapLog {
    /// Create `dir/run.mcap` with its schemas, channels, metadata and the
    /// scenario as an attachment.
    pub fn create(dir: &Path, info: &RunInfo) -> Result<McapLog, McapLogError> {
        let path = dir.join(FILE_NAME);
        let file = File::create(&path).map_err(|source| McapLogError::Create {
            path: path.clone(),
            source,
        })?;
        let werr = |path: &Path| {
            let path = path.to_path_buf();
            move |source| McapLogError::Write { path, source }
        };
        let options = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .chunk_size(Some(CHUNK_SIZE))
            // Chunks are built in memory and written whole, so the file
            // never holds half a chunk (see the module comment).
            .disable_seeking(true)
            // Compress in the logger's own thread: the pipeline shares the
            // machine's cores with the plant's clock.
            .compression_threads(0)
            .library(LIBRARY);
        let mut writer = options.create(file).map_err(werr(&path))?;

        let mut metadata = BTreeMap::new();
        metadata.insert("scenario".to_string(), info.scenario.clone());
        metadata.insert("mode".to_string(), info.mode.clone());
        metadata.insert("ts".to_string(), format!("{:?}", info.ts));
        metadata.insert("prefix".to_string(), info.prefix.clone());
        metadata.insert("time".to_string(), "CLOCK_MONOTONIC ns".to_string());
        writer
            .write_metadata(&Metadata {
                name: "nbeam.run".to_string(),
                metadata,
            })
            .map_err(werr(&path))?;
        if let Some(text) = &info.scenario_toml {
            writer
                .attach(&Attachment {
                    log_time: 0,
                    create_time: 0,
                    name: "scenario.toml".to_string(),
                    media_type: "application/toml".to_string(),
                    data: std::borrow::Cow::Borrowed(text.as_bytes()),
                })
                .map_err(werr(&path))?;
        }

        let mut channels = [0u16; 4];
        for (slot, (topic, name, description, props)) in channels.iter_mut().zip(CHANNELS) {
            let schema = json_schema(name, description, props).to_string();
            let schema_id = writer
                .add_schema(name, "jsonschema", schema.as_bytes())
                .map_err(werr(&path))?;
            let mut meta = BTreeMap::new();
            meta.insert(
                "iceoryx2_service".to_string(),
                format!("{}/{topic}", info.prefix),
            );
            *slot = writer
                .add_channel(schema_id, topic, "json", &meta)
                .map_err(werr(&path))?;
        }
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

    fn write<T: Serialize>(
        &mut self,
        index: usize,
        seq: u64,
        stamp_ns: u64,
        msg: &T,
    ) -> Result<(), McapLogError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).map_err(|source| McapLogError::Encode {
            path: self.path.clone(),
            topic: TOPICS[index],
            source,
        })?;
        let header = MessageHeader {
            channel_id: self.channels[index],
            // The record's sequence is 32 bits; `seq` itself is in the message.
            sequence: seq as u32,
            log_time: stamp_ns,
            publish_time: stamp_ns,
        };
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| McapLogError::Write {
                path: self.path.clone(),
                source,
            })
    }

    pub fn measurement(&mut self, m: &Measurement) -> Result<(), McapLogError> {
        self.write(0, m.seq, m.stamp_ns, &MeasurementMsg::from(m))
    }

    pub fn truth(&mut self, t: &PlantTruth) -> Result<(), McapLogError> {
        self.write(1, t.seq, t.stamp_ns, &TruthMsg::from(t))
    }

    pub fn estimate(&mut self, e: &Estimate) -> Result<(), McapLogError> {
        self.write(2, e.seq, e.stamp_ns, &EstimateMsg::from(e))
    }

    pub fn command(&mut self, c: &Command) -> Result<(), McapLogError> {
        self.write(3, c.seq, c.stamp_ns, &CommandMsg::from(c))
    }

    /// Close the current chunk and write it out: everything logged so far
    /// survives a crash of this process from here on.
    pub fn flush(&mut self) -> Result<(), McapLogError> {
        self.writer.flush().map_err(|source| McapLogError::Write {
            path: self.path.clone(),
            source,
        })
    }

    /// Write the last chunk, the summary and the footer, and sync the file.
    pub fn finish(mut self) -> Result<mcap::Summary, McapLogError> {
        let summary = self.writer.finish().map_err(|source| McapLogError::Write {
            path: self.path.clone(),
            source,
        })?;
        let path = self.path;
        let file = self.writer.into_inner();
        file.sync_data()
            .map_err(|source| McapLogError::Io { path, source })?;
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("nbeam-mcap-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    fn info() -> RunInfo {
        RunInfo {
            scenario: "unit".to_string(),
            mode: "lockstep".to_string(),
            ts: 1e-3,
            prefix: "nbeam/unit/1".to_string(),
            scenario_toml: Some("name = \"unit\"\n".to_string()),
        }
    }

    fn measurement(seq: u64) -> Measurement {
        Measurement {
            seq,
            t: seq as f64 * 1e-3,
            stamp_ns: 1_000_000 + seq * 1_000,
            y: 0.1 + seq as f64,
            x_measured: [seq as f64, -(seq as f64)],
            u_applied: 0.5,
            flags: 0,
            _pad: 0,
        }
    }

    #[test]
    fn schemas_are_json_schema_objects_with_every_field() {
        for topic in TOPICS {
            let s = schema_of(topic).expect("known topic");
            assert_eq!(s["type"], "object");
            let props = s["properties"].as_object().expect("properties");
            assert_eq!(
                props.len(),
                s["required"].as_array().expect("required").len()
            );
            assert!(
                props.contains_key("seq") && props.contains_key("stamp_ns"),
                "{topic}"
            );
        }
        assert!(schema_of("status").is_none());
    }

    #[test]
    fn message_json_keeps_every_bit_and_writes_non_finite_as_null() {
        let c = Command {
            seq: 3,
            stamp_ns: u64::MAX,
            u: f64::NAN,
            d_hat: 1.0 / 3.0,
            s: -0.0,
            s2: 1e-300,
            flags: 2,
            _pad: 0,
        };
        let text = serde_json::to_string(&CommandMsg::from(&c)).expect("encode");
        assert!(text.contains("\"u\":null"), "{text}");
        let back: CommandMsg = serde_json::from_str(&text).expect("decode");
        assert!(back.u.0.is_nan());
        assert_eq!(back.stamp_ns, u64::MAX);
        for (got, want) in [(back.d_hat, c.d_hat), (back.s, c.s), (back.s2, c.s2)] {
            assert_eq!(got.0.to_bits(), want.to_bits());
        }
    }

    #[test]
    fn finished_file_has_a_summary_and_every_message() {
        let dir = scratch("finished");
        let mut log = McapLog::create(&dir, &info()).expect("create");
        for k in 0..1000 {
            log.measurement(&measurement(k)).expect("write");
            if k % 300 == 299 {
                log.flush().expect("flush");
            }
        }
        let summary = log.finish().expect("finish");
        let stats = summary.stats.expect("statistics");
        assert_eq!(stats.message_count, 1000);
        assert!(stats.chunk_count >= 4, "{}", stats.chunk_count);

        let bytes = std::fs::read(dir.join(FILE_NAME)).expect("read back");
        let read = mcap::Summary::read(&bytes)
            .expect("summary parses")
            .expect("summary present");
        assert_eq!(read.stats.expect("stats").message_count, 1000);
        let mut n = 0;
        for (k, msg) in mcap::MessageStream::new(&bytes)
            .expect("stream")
            .enumerate()
        {
            let msg = msg.expect("message");
            assert_eq!(msg.channel.topic, "measurement");
            assert_eq!(msg.log_time, 1_000_000 + k as u64 * 1_000);
            let m: MeasurementMsg = serde_json::from_slice(&msg.data).expect("json");
            assert_eq!(m, MeasurementMsg::from(&measurement(k as u64)));
            n += 1;
        }
        assert_eq!(n, 1000);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_unfinished_file_keeps_its_flushed_chunks() {
        let dir = scratch("unfinished");
        let mut log = McapLog::create(&dir, &info()).expect("create");
        for k in 0..500 {
            log.measurement(&measurement(k)).expect("write");
        }
        log.flush().expect("flush");
        for k in 500..700 {
            log.measurement(&measurement(k)).expect("write");
        }
        // What a SIGKILL leaves: the process ends without finishing the file.
        std::mem::forget(log);

        let bytes = std::fs::read(dir.join(FILE_NAME)).expect("read back");
        assert!(
            mcap::Summary::read(&bytes).is_err() || matches!(mcap::Summary::read(&bytes), Ok(None))
        );
        let stream = mcap::MessageStream::new_with_options(
            &bytes,
            mcap::read::Options::IgnoreEndMagic.into(),
        )
        .expect("stream");
        let mut n = 0u64;
        for msg in stream {
            let msg = msg.expect("the file ends at a chunk boundary");
            let m: MeasurementMsg = serde_json::from_slice(&msg.data).expect("json");
            assert_eq!(m.seq, n);
            n += 1;
        }
        assert_eq!(
            n, 500,
            "the flushed chunk is readable, the open one is lost"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
