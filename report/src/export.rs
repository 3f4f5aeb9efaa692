//! `run.mcap` back to CSV: the per-topic files the logger writes, with the
//! same columns and number formatting, and the joined `trajectory.csv`.
//!
//! The file is read as a stream of records, so a file whose writer was
//! killed (no summary, no footer) still yields every complete chunk; what
//! was lost is reported, not an error.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use nbeam_logger::csv::{CsvFile, CsvRow};
use nbeam_logger::mcap_log::{CommandMsg, EstimateMsg, MeasurementMsg, TruthMsg};
use nbeam_shared::ipc::topic;
use nbeam_shared::record::StepRecord;

use super::ReportError;

/// The messages of a run's MCAP file, by topic, in file order.
#[derive(Debug, Clone, Default)]
pub struct McapContents {
    pub measurements: Vec<MeasurementMsg>,
    pub truths: Vec<TruthMsg>,
    pub estimates: Vec<EstimateMsg>,
    pub commands: Vec<CommandMsg>,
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

    /// File one message under its topic.
    fn add(&mut self, topic: &str, data: &[u8]) -> Result<(), serde_json::Error> {
        fn decoded<T: DeserializeOwned>(to: &mut Vec<T>, data: &[u8]) -> serde_json::Result<()> {
            to.push(serde_json::from_slice(data)?);
            Ok(())
        }
        match topic {
            topic::MEASUREMENT => decoded(&mut self.measurements, data),
            topic::TRUTH => decoded(&mut self.truths, data),
            topic::ESTIMATE => decoded(&mut self.estimates, data),
            topic::COMMAND => decoded(&mut self.commands, data),
            _ => {
                self.other += 1;
                Ok(())
            }
        }
    }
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
    for msg in stream {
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
        let decode_err = |e: serde_json::Error| {
            mcap_err(format!(
                "message {} on `{}` is not the JSON this build writes ({e})",
                msg.sequence, msg.channel.topic
            ))
        };
        out.add(&msg.channel.topic, &msg.data).map_err(decode_err)?;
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
    let truth: HashMap<u64, &TruthMsg> = c.truths.iter().map(|t| (t.seq, t)).collect();
    let est: HashMap<u64, &EstimateMsg> = c.estimates.iter().map(|e| (e.seq, e)).collect();
    let cmd: HashMap<u64, &CommandMsg> = c.commands.iter().map(|m| (m.seq, m)).collect();
    let with_truth = !c.truths.is_empty();
    let mut ms: Vec<&MeasurementMsg> = c.measurements.iter().collect();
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
                Some(t) => ([t.x[0].0, t.x[1].0], t.d.0, t.u_applied.0),
                None => ([f64::NAN; 2], f64::NAN, f64::NAN),
            };
            Some(StepRecord {
                seq: m.seq,
                t: m.t.0,
                x,
                d,
                y: m.y.0,
                x_hat: [e.x_hat[0].0, e.x_hat[1].0],
                k1_hat: e.k1_hat.0,
                u_c: k.u.0,
                u,
                d_hat: k.d_hat.0,
                s: k.s.0,
                s2: k.s2.0,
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

/// Write `rows` to `out_dir/name` as the logger writes them; the path and
/// the number of rows written.
fn write_csv<T: CsvRow>(
    out_dir: &Path,
    name: &str,
    rows: &[T],
) -> Result<(PathBuf, usize), ReportError> {
    let path = out_dir.join(name);
    let werr = ReportError::writing(&path);
    let mut out = CsvFile::create(&path, T::HEADER).map_err(&werr)?;
    for r in rows {
        out.write(r).map_err(&werr)?;
    }
    out.flush().map_err(&werr)?;
    Ok((path, rows.len()))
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
        write_csv(&out_dir, "measurement.csv", &c.measurements)?,
        write_csv(&out_dir, "truth.csv", &c.truths)?,
        write_csv(&out_dir, "estimate.csv", &c.estimates)?,
        write_csv(&out_dir, "command.csv", &c.commands)?,
        write_csv(&out_dir, "trajectory.csv", &join(&c))?,
    ];
    Ok(Export {
        out_dir,
        files,
        truncated: c.truncated,
    })
}
