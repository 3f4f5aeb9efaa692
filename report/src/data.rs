//! Reading a run directory's CSV files into columns.

use std::path::{Path, PathBuf};

use nbeam_logger::csv::HEADER as TRAJECTORY_HEADER;
use nbeam_shared::record::StepRecord;

use super::ReportError;

/// `trajectory.csv` as columns, one entry per control period. NaN where the
/// run has no value (truth with a real actuator).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    pub t: Vec<f64>,
    pub x1: Vec<f64>,
    pub x2: Vec<f64>,
    pub d: Vec<f64>,
    pub y: Vec<f64>,
    pub x1_hat: Vec<f64>,
    pub x2_hat: Vec<f64>,
    pub k1_hat: Vec<f64>,
    pub u_c: Vec<f64>,
    pub u: Vec<f64>,
    pub d_hat: Vec<f64>,
    pub s: Vec<f64>,
    pub s2: Vec<f64>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The columns in `trajectory.csv`'s order after `seq`, which is also
    /// that of [`StepRecord::digest_fields`].
    fn columns_mut(&mut self) -> [&mut Vec<f64>; 13] {
        [
            &mut self.t,
            &mut self.x1,
            &mut self.x2,
            &mut self.d,
            &mut self.y,
            &mut self.x1_hat,
            &mut self.x2_hat,
            &mut self.k1_hat,
            &mut self.u_c,
            &mut self.u,
            &mut self.d_hat,
            &mut self.s,
            &mut self.s2,
        ]
    }

    /// Append one period.
    pub fn push(&mut self, r: &StepRecord) {
        for (column, v) in self.columns_mut().into_iter().zip(r.digest_fields()) {
            column.push(v);
        }
    }

    /// Whether the run has the plant's true state (a simulated plant).
    pub fn has_truth(&self) -> bool {
        self.x1.iter().any(|v| v.is_finite())
    }

    /// The deflection the metrics judge: true `x1`, else the measured `y`.
    pub fn deflection(&self) -> &[f64] {
        if self.has_truth() {
            &self.x1
        } else {
            &self.y
        }
    }

    /// The first sample time after which `|v| <= band` at every later
    /// sample, as the logger defines `t_s`; `None` when the last sample is
    /// outside.
    pub fn settling_time(&self, band: f64) -> Option<f64> {
        self.entry_time(self.deflection(), band)
    }

    /// The first sample time after which `|v| <= band` at every later sample.
    pub fn entry_time(&self, v: &[f64], band: f64) -> Option<f64> {
        match v.iter().rposition(|x| x.is_nan() || x.abs() > band) {
            None => self.t.first().copied(),
            Some(i) => self.t.get(i + 1).copied(),
        }
    }
}

/// A CSV file with a header row, read whole.
pub struct Csv {
    pub path: PathBuf,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    pub fn read(path: &Path) -> Result<Csv, ReportError> {
        let text = std::fs::read_to_string(path).map_err(ReportError::reading(path))?;
        let mut lines = text.lines();
        let header = lines
            .next()
            .ok_or_else(|| ReportError::Csv {
                path: path.to_path_buf(),
                line: 1,
                message: "the file is empty; expected a header row".to_string(),
            })?
            .split(',')
            .map(|s| s.trim().to_string())
            .collect::<Vec<_>>();
        let last = text.lines().count();
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let fields: Vec<String> = line.split(',').map(|s| s.trim().to_string()).collect();
            if fields.len() != header.len() {
                // A writer that was killed leaves its last row cut short:
                // keep the rows that are whole.
                if i + 2 == last && !text.ends_with('\n') {
                    break;
                }
                return Err(ReportError::Csv {
                    path: path.to_path_buf(),
                    line: i + 2,
                    message: format!(
                        "{} fields where the header has {}",
                        fields.len(),
                        header.len()
                    ),
                });
            }
            rows.push(fields);
        }
        Ok(Csv {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// Index of a column, or an error naming the columns the file has.
    pub fn column(&self, name: &str) -> Result<usize, ReportError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| ReportError::Csv {
                path: self.path.clone(),
                line: 1,
                message: format!(
                    "no column `{name}` (the header has: {})",
                    self.header.join(", ")
                ),
            })
    }

    /// Column `name` parsed as numbers.
    pub fn floats(&self, name: &str) -> Result<Vec<f64>, ReportError> {
        self.parsed(name, "a number")
    }

    /// Column `name` parsed as unsigned integers.
    pub fn integers(&self, name: &str) -> Result<Vec<u64>, ReportError> {
        self.parsed(name, "an unsigned integer")
    }

    /// Column `name` parsed as `T`; an error names the first field that is
    /// not `what`.
    fn parsed<T: std::str::FromStr>(&self, name: &str, what: &str) -> Result<Vec<T>, ReportError> {
        let c = self.column(name)?;
        self.rows
            .iter()
            .enumerate()
            .map(|(i, row)| {
                row[c].parse::<T>().map_err(|_| ReportError::Csv {
                    path: self.path.clone(),
                    line: i + 2,
                    message: format!("`{}` in column `{name}` is not {what}", row[c]),
                })
            })
            .collect()
    }
}

/// Read `trajectory.csv` (the columns of `supervisor simulate --csv`).
pub fn read_trajectory(path: &Path) -> Result<Trajectory, ReportError> {
    let csv = Csv::read(path)?;
    let mut tr = Trajectory::default();
    let names = TRAJECTORY_HEADER
        .split(',')
        .skip_while(|&name| name == "seq");
    for (column, name) in tr.columns_mut().into_iter().zip(names) {
        *column = csv.floats(name)?;
    }
    Ok(tr)
}

/// Per-tick timing derived from the topics' stamps, in microseconds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Timing {
    /// Command `k`'s stamp minus measurement `k`'s stamp, for every `k` with both.
    pub loop_latency_us: Vec<f64>,
    /// `stamp_k - k Ts` relative to the earliest such offset: how much later
    /// than the least late tick each measurement was sent.
    pub tick_lateness_us: Vec<f64>,
}

/// Derive [`Timing`] from `measurement.csv` and `command.csv`.
pub fn read_timing(measurement: &Path, command: &Path, ts: f64) -> Result<Timing, ReportError> {
    let m = Csv::read(measurement)?;
    let c = Csv::read(command)?;
    let (m_seq, m_stamp) = (m.integers("seq")?, m.integers("stamp_ns")?);
    let (c_seq, c_stamp) = (c.integers("seq")?, c.integers("stamp_ns")?);
    Ok(timing_from_stamps(&m_seq, &m_stamp, &c_seq, &c_stamp, ts))
}

pub fn timing_from_stamps(
    m_seq: &[u64],
    m_stamp: &[u64],
    c_seq: &[u64],
    c_stamp: &[u64],
    ts: f64,
) -> Timing {
    let ts_ns = ts * 1e9;
    let mut sent = std::collections::HashMap::with_capacity(m_seq.len());
    for (&k, &stamp) in m_seq.iter().zip(m_stamp) {
        sent.insert(k, stamp);
    }
    let loop_latency_us = c_seq
        .iter()
        .zip(c_stamp)
        .filter_map(|(k, &stamp)| sent.get(k).map(|&m| (stamp as f64 - m as f64) / 1e3))
        .collect();
    let offsets: Vec<f64> = m_seq
        .iter()
        .zip(m_stamp)
        .map(|(&k, &stamp)| stamp as f64 - k as f64 * ts_ns)
        .collect();
    let earliest = offsets.iter().copied().fold(f64::INFINITY, f64::min);
    let tick_lateness_us = offsets.iter().map(|o| (o - earliest) / 1e3).collect();
    Timing {
        loop_latency_us,
        tick_lateness_us,
    }
}

#[cfg(test)]
mod tests {
    use nbeam_logger::csv::RecordWriter;

    use super::*;

    #[test]
    fn settling_time_is_the_sample_after_the_last_one_outside() {
        let tr = Trajectory {
            t: vec![0.0, 1.0, 2.0, 3.0],
            x1: vec![1.0, 0.5, 0.01, 0.001],
            ..Trajectory::default()
        };
        assert_eq!(tr.settling_time(0.1), Some(2.0));
        assert_eq!(tr.settling_time(2.0), Some(0.0));
        assert_eq!(tr.settling_time(1e-4), None);
    }

    /// Period `k`'s value in column `c` (1 for `t`, 13 for `s2`).
    fn value(c: u64, k: u64) -> f64 {
        (10 * c + k) as f64 + 0.5
    }

    fn record(k: u64) -> StepRecord {
        let v = |c| value(c, k);
        StepRecord {
            seq: k,
            t: v(1),
            x: [v(2), v(3)],
            d: v(4),
            y: v(5),
            x_hat: [v(6), v(7)],
            k1_hat: v(8),
            u_c: v(9),
            u: v(10),
            d_hat: v(11),
            s: v(12),
            s2: v(13),
        }
    }

    #[test]
    fn the_trajectory_reads_back_into_the_fields_it_was_written_from() {
        let path = std::env::temp_dir().join(format!("nbeam-report-{}.csv", std::process::id()));
        let mut w = RecordWriter::create(&path).expect("create");
        let mut pushed = Trajectory::default();
        for r in (0..3).map(record) {
            w.write(&r).expect("write");
            pushed.push(&r);
        }
        w.finish().expect("finish");
        let read = read_trajectory(&path);
        std::fs::remove_file(&path).expect("remove");
        let read = read.expect("read");
        let column = |c| (0..3).map(|k| value(c, k)).collect::<Vec<_>>();
        assert_eq!(read.x2, column(3));
        assert_eq!(read.x1_hat, column(6));
        assert_eq!(read.u_c, column(9));
        assert_eq!(read.s2, column(13));
        assert_eq!(read, pushed);
    }

    #[test]
    fn timing_pairs_stamps_by_seq() {
        let t = timing_from_stamps(
            &[0, 1, 2],
            &[1_000_000, 2_000_500, 3_000_000],
            &[0, 2],
            &[1_000_100, 3_000_300],
            1e-3,
        );
        assert_eq!(t.loop_latency_us, vec![0.1, 0.3]);
        assert_eq!(t.tick_lateness_us, vec![0.0, 0.5, 0.0]);
    }
}
