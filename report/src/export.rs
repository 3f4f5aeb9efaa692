//! `run.mcap` back to CSV: the per-topic files the logger writes, with the
//! same columns and number formatting, and the joined `trajectory.csv`.
//!
//! The file is read as a stream of records, so a file whose writer was
//! killed (no summary, no footer) still yields every complete chunk; what
//! was lost is reported, not an error.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nbeam_logger::csv::{CsvFile, CsvRow};
use nbeam_logger::mcap_log::{decode_message, Channel, DecodeError};
use nbeam_shared::record::StepRecord;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

use super::ReportError;

/// The samples of a run's MCAP file, by topic, in file order.
#[derive(Debug, Clone, Default)]
pub struct McapContents {
    pub measurements: Vec<Measurement>,
    pub truths: Vec<PlantTruth>,
    pub estimates: Vec<Estimate>,
    pub commands: Vec<Command>,
    /// Messages on topics this build does not know.
    pub other: u64,
    /// The file has its summary and footer (the logger finished it).
    pub finished: bool,
    /// Why the file ends early, where it does.
    pub truncated: Option<String>,
}

impl McapContents {
    pub fn messages(&self) -> usize {
        self.measurements.len() + self.truths.len() + self.estimates.len() + self.commands.len()
    }

    /// File message `index` (its position in the file) under its topic.
    fn add(&mut self, channel: &mcap::Channel, data: &[u8], index: u64) -> Result<(), DecodeError> {
        let m = Message {
            topic: &channel.topic,
            encoding: &channel.message_encoding,
            data,
            index,
        };
        let filed = file(&mut self.measurements, &m)?
            || file(&mut self.truths, &m)?
            || file(&mut self.estimates, &m)?
            || file(&mut self.commands, &m)?;
        if !filed {
            self.other += 1;
        }
        Ok(())
    }
}

/// One message of the file, with what its channel says of it.
struct Message<'a> {
    topic: &'a str,
    encoding: &'a str,
    data: &'a [u8],
    index: u64,
}

/// Decode the message into `to` if it is on `T`'s channel; whether it was.
fn file<T: Channel>(to: &mut Vec<T>, m: &Message) -> Result<bool, DecodeError> {
    if m.topic != T::DESC.topic {
        return Ok(false);
    }
    to.push(decode_message(m.encoding, m.data, m.index)?);
    Ok(true)
}

/// Read every message of `path` that is complete on disk.
pub fn read_mcap(path: &Path) -> Result<McapContents, ReportError> {
    let bytes = std::fs::read(path).map_err(ReportError::reading(path))?;
    let mcap_err = |message: String| ReportError::Mcap {
        path: path.to_path_buf(),
        message,
    };
    let finished = matches!(mcap::Summary::read(&bytes), Ok(Some(_)));
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|e| mcap_err(format!("not an MCAP file ({e})")))?;
    let mut out = McapContents {
        finished,
        ..McapContents::default()
    };
    for (index, msg) in (0u64..).zip(stream) {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                out.truncated = Some(format!(
                    "reading stopped after {} messages at an incomplete record ({e})",
                    out.messages()
                ));
                break;
            }
        };
        out.add(&msg.channel, &msg.data, index)
            .map_err(|source| ReportError::Decode {
                path: path.to_path_buf(),
                source,
            })?;
    }
    if !finished && out.truncated.is_none() {
        out.truncated = Some(format!(
            "no summary or footer (the logger did not finish the file, e.g. it was killed); the {} messages of its complete chunks were read",
            out.messages()
        ));
    }
    Ok(out)
}

/// Join the topics by `seq` into the records of `trajectory.csv`, as the
/// logger does: a period is kept when its measurement, estimate and command
/// (and truth, where the file has any) are all present.
pub fn join(c: &McapContents) -> Vec<StepRecord> {
    let truth: HashMap<u64, &PlantTruth> = c.truths.iter().map(|t| (t.seq, t)).collect();
    let est: HashMap<u64, &Estimate> = c.estimates.iter().map(|e| (e.seq, e)).collect();
    let cmd: HashMap<u64, &Command> = c.commands.iter().map(|m| (m.seq, m)).collect();
    let with_truth = !c.truths.is_empty();
    let mut ms: Vec<&Measurement> = c.measurements.iter().collect();
    ms.sort_by_key(|m| m.seq);
    ms.dedup_by_key(|m| m.seq);
    ms.into_iter()
        .filter_map(|m| {
            let e = est.get(&m.seq)?;
            let k = cmd.get(&m.seq)?;
            let t = truth.get(&m.seq);
            if with_truth && t.is_none() {
                return None;
            }
            let (x, d, u) = match t {
                Some(t) => (t.x, t.d, t.u_applied),
                None => ([f64::NAN; 2], f64::NAN, f64::NAN),
            };
            Some(StepRecord {
                seq: m.seq,
                t: m.t,
                x,
                d,
                y: m.y,
                x_hat: e.x_hat,
                k1_hat: e.k1_hat,
                u_c: k.u,
                u,
                d_hat: k.d_hat,
                s: k.s,
                s2: k.s2,
            })
        })
        .collect()
}

/// What [`export_csv`] wrote.
#[derive(Debug, Clone)]
pub struct Export {
    pub out_dir: PathBuf,
    /// Each file with its number of data rows.
    pub files: Vec<(PathBuf, usize)>,
    pub truncated: Option<String>,
}

/// Write `rows` to `out_dir/name` through the logger's own CSV writer;
/// the path and the number of rows written.
fn write_csv<T: CsvRow>(
    out_dir: &Path,
    name: &str,
    rows: &[T],
) -> Result<(PathBuf, usize), ReportError> {
    let path = out_dir.join(name);
    let werr = ReportError::writing(&path);
    let mut out = CsvFile::for_rows::<T>(&path).map_err(&werr)?;
    for r in rows {
        out.write(r).map_err(&werr)?;
    }
    out.flush().map_err(&werr)?;
    Ok((path, rows.len()))
}

/// Write the samples of `T`'s topic to `out_dir/<topic>.csv`, as the
/// logger does.
fn write_topic<T: Channel>(out_dir: &Path, rows: &[T]) -> Result<(PathBuf, usize), ReportError> {
    write_csv(out_dir, &format!("{}.csv", T::DESC.topic), rows)
}

/// Regenerate the per-topic CSVs and `trajectory.csv` of `run_dir` from its
/// `run.mcap`, into `out` (default `run_dir/export/`).
pub fn export_csv(run_dir: &Path, out: Option<&Path>) -> Result<Export, ReportError> {
    let mcap_path = run_dir.join(nbeam_logger::mcap_log::FILE_NAME);
    if !mcap_path.exists() {
        return Err(ReportError::NotARun {
            dir: run_dir.to_path_buf(),
            missing: "run.mcap",
            hint: "runs recorded by this version's logger have one",
        });
    }
    let c = read_mcap(&mcap_path)?;
    let out_dir = out.map_or_else(|| run_dir.join("export"), Path::to_path_buf);
    std::fs::create_dir_all(&out_dir).map_err(ReportError::writing(&out_dir))?;
    let files = vec![
        write_topic(&out_dir, &c.measurements)?,
        write_topic(&out_dir, &c.truths)?,
        write_topic(&out_dir, &c.estimates)?,
        write_topic(&out_dir, &c.commands)?,
        write_csv(&out_dir, "trajectory.csv", &join(&c))?,
    ];
    Ok(Export {
        out_dir,
        files,
        truncated: c.truncated,
    })
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use nbeam_logger::mcap_log::{McapLog, Problem, RunInfo};

    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("nbeam-export-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    /// Period `k` of a run, with values that need every digit and a NaN.
    fn period(k: u64) -> (Measurement, PlantTruth, Estimate, Command) {
        let t = k as f64 * 1e-3;
        let stamp_ns = 1_000_000 + k * 1_000;
        let m = Measurement {
            seq: k,
            t,
            stamp_ns,
            y: (t + 0.1).sin(),
            x_measured: [f64::NAN, t / 3.0],
            u_applied: -t,
            flags: 0,
            _pad: 0,
        };
        let truth = PlantTruth {
            seq: k,
            t,
            stamp_ns: stamp_ns + 10,
            x: [(t + 0.1).sin(), t / 7.0],
            d: 1e-300,
            u_applied: -0.0,
            flags: 4,
            modes: 2,
            q: [t, -t, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            q_dot: [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let e = Estimate {
            seq: k,
            stamp_ns: stamp_ns + 20,
            // An infinity would come back NaN: JSON holds null for both.
            x_hat: [t, f64::NAN],
            k1_hat: 2.0 / 3.0,
            p_diag: [0.0, 1e-9, t],
            flags: 0,
            _pad: 0,
        };
        let c = Command {
            seq: k,
            stamp_ns: stamp_ns + 30,
            u: 0.1 + 0.2,
            d_hat: t,
            s: -t,
            s2: t * t,
            flags: 1,
            _pad: 0,
        };
        (m, truth, e, c)
    }

    /// Log `n` periods as the logger's loop does: a CSV row and a message
    /// per sample.
    fn log_run(dir: &Path, n: u64) {
        let mut mcap = McapLog::create(dir, &RunInfo::default()).expect("create run.mcap");
        let mut csv: BTreeMap<&str, CsvFile> = BTreeMap::new();
        fn both<T: Channel + CsvRow>(
            dir: &Path,
            csv: &mut BTreeMap<&'static str, CsvFile>,
            mcap: &mut McapLog,
            s: &T,
        ) {
            let file = csv.entry(T::DESC.topic).or_insert_with(|| {
                CsvFile::for_rows::<T>(&dir.join(format!("{}.csv", T::DESC.topic))).expect("csv")
            });
            file.write(s).expect("row");
            mcap.log(s).expect("message");
        }
        for k in 0..n {
            let (m, t, e, c) = period(k);
            both(dir, &mut csv, &mut mcap, &m);
            both(dir, &mut csv, &mut mcap, &t);
            both(dir, &mut csv, &mut mcap, &e);
            both(dir, &mut csv, &mut mcap, &c);
        }
        for file in csv.values_mut() {
            file.finish().expect("csv on disk");
        }
        mcap.finish().expect("finish run.mcap");
    }

    #[test]
    fn export_rewrites_the_loggers_topic_files_byte_for_byte() {
        let dir = scratch("same");
        log_run(&dir, 300);
        let out = dir.join("export");
        let e = export_csv(&dir, Some(&out)).expect("export");
        assert_eq!(e.truncated, None);
        for topic in ["measurement", "truth", "estimate", "command"] {
            let name = format!("{topic}.csv");
            let logged = std::fs::read(dir.join(&name)).expect("logged");
            let exported = std::fs::read(out.join(&name)).expect("exported");
            assert!(logged == exported, "{name} differs from the logger's");
        }
        let rows: Vec<usize> = e.files.iter().map(|(_, n)| *n).collect();
        assert_eq!(rows, [300; 5], "every period joined into trajectory.csv");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_message_that_is_not_a_sample_names_its_channel_field_and_position() {
        let dir = scratch("bad");
        let path = dir.join("run.mcap");
        let file = std::fs::File::create(&path).expect("create");
        let mut w = mcap::Writer::new(file).expect("writer");
        let schema = w
            .add_schema("nbeam::Command", "jsonschema", b"{}")
            .expect("schema");
        let channel = w
            .add_channel(schema, "command", "json", &BTreeMap::new())
            .expect("channel");
        let header = |sequence| mcap::records::MessageHeader {
            channel_id: channel,
            sequence,
            log_time: 0,
            publish_time: 0,
        };
        let good = br#"{"seq":0,"stamp_ns":1,"u":null,"d_hat":0.5,"s":0,"s2":0,"flags":0}"#;
        w.write_to_known_channel(&header(0), good).expect("write");
        w.write_to_known_channel(&header(1), br#"{"seq":1,"stamp_ns":2}"#)
            .expect("write");
        w.finish().expect("finish");
        drop(w);
        match read_mcap(&path) {
            Err(ReportError::Decode { source, .. }) => {
                assert_eq!((source.channel, source.index), ("command", 1));
                assert_eq!(
                    (source.field, source.problem),
                    (Some("u"), Problem::Missing)
                );
            }
            other => panic!("expected a decode error, got {other:?}"),
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
