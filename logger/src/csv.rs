//! The CSV files: one per topic and the trajectory, one row per sample or
//! control period, for spreadsheets and pandas. Floats are written with
//! Rust's shortest round-trip formatting, so reading a value back gives the
//! same bits.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use nbeam_shared::record::StepRecord;

use crate::mcap_log::{CommandMsg, EstimateMsg, MeasurementMsg, TruthMsg};

pub const HEADER: &str = "seq,t,x1,x2,d,y,x1_hat,x2_hat,k1_hat,u_c,u,d_hat,s,s2";

/// A value with a CSV file of its own, one row each: a control period's
/// record or a topic's message (what the logger writes and the report's
/// export writes again).
pub trait CsvRow {
    /// The file's first line, the names of the row's fields.
    const HEADER: &'static str;
    /// The row under [`HEADER`](CsvRow::HEADER), with its line end.
    fn write_row(&self, out: &mut impl Write) -> io::Result<()>;
}

impl CsvRow for StepRecord {
    const HEADER: &'static str = HEADER;
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        write!(out, "{}", self.seq)?;
        for v in self.digest_fields() {
            write!(out, ",{v:?}")?;
        }
        writeln!(out)
    }
}

impl CsvRow for MeasurementMsg {
    const HEADER: &'static str = "seq,t,stamp_ns,y,x1_measured,x2_measured,u_applied,flags";
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let (m, [x1, x2]) = (self, self.x_measured);
        writeln!(
            out,
            "{},{:?},{},{:?},{:?},{:?},{:?},{}",
            m.seq, m.t.0, m.stamp_ns, m.y.0, x1.0, x2.0, m.u_applied.0, m.flags
        )
    }
}

impl CsvRow for TruthMsg {
    const HEADER: &'static str = "seq,t,stamp_ns,x1,x2,d,u_applied,flags";
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let (t, [x1, x2]) = (self, self.x);
        writeln!(
            out,
            "{},{:?},{},{:?},{:?},{:?},{:?},{}",
            t.seq, t.t.0, t.stamp_ns, x1.0, x2.0, t.d.0, t.u_applied.0, t.flags
        )
    }
}

impl CsvRow for EstimateMsg {
    const HEADER: &'static str = "seq,stamp_ns,x1_hat,x2_hat,k1_hat,p11,p22,p33,flags";
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let (e, [x1, x2], [p11, p22, p33]) = (self, self.x_hat, self.p_diag);
        writeln!(
            out,
            "{},{},{:?},{:?},{:?},{:?},{:?},{:?},{}",
            e.seq, e.stamp_ns, x1.0, x2.0, e.k1_hat.0, p11.0, p22.0, p33.0, e.flags
        )
    }
}

impl CsvRow for CommandMsg {
    const HEADER: &'static str = "seq,stamp_ns,u,d_hat,s,s2,flags";
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let c = self;
        writeln!(
            out,
            "{},{},{:?},{:?},{:?},{:?},{}",
            c.seq, c.stamp_ns, c.u.0, c.d_hat.0, c.s.0, c.s2.0, c.flags
        )
    }
}

/// A buffered CSV file that starts with its header line.
pub struct CsvFile {
    out: BufWriter<File>,
}

impl CsvFile {
    pub fn create(path: &Path, header: &str) -> io::Result<CsvFile> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{header}")?;
        Ok(CsvFile { out })
    }

    pub fn write(&mut self, row: &impl CsvRow) -> io::Result<()> {
        row.write_row(&mut self.out)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Flush and sync: the rows are on disk.
    pub fn finish(&mut self) -> io::Result<()> {
        self.out.flush()?;
        self.out.get_ref().sync_data()
    }
}

pub struct RecordWriter {
    file: CsvFile,
}

impl RecordWriter {
    pub fn create(path: &Path) -> io::Result<RecordWriter> {
        Ok(RecordWriter {
            file: CsvFile::create(path, HEADER)?,
        })
    }

    pub fn write(&mut self, r: &StepRecord) -> io::Result<()> {
        self.file.write(r)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }

    pub fn finish(mut self) -> io::Result<()> {
        self.file.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mcap_log::Real;

    fn row(message: &impl CsvRow) -> String {
        let mut out = Vec::new();
        message.write_row(&mut out).expect("write to memory");
        String::from_utf8(out).expect("utf-8")
    }

    /// Column `i`'s value in the rows below: `i` for integers, `i + 0.5` for
    /// floats, so a column moved, dropped or written as the other kind shows.
    fn real(i: u32) -> Real {
        Real(f64::from(i) + 0.5)
    }

    #[test]
    fn each_topic_writes_its_fields_in_header_order() {
        let m = MeasurementMsg {
            seq: 1,
            t: real(2),
            stamp_ns: 3,
            y: real(4),
            x_measured: [real(5), real(6)],
            u_applied: real(7),
            flags: 8,
        };
        let t = TruthMsg {
            seq: 1,
            t: real(2),
            stamp_ns: 3,
            x: [real(4), real(5)],
            d: real(6),
            u_applied: real(7),
            flags: 8,
        };
        let e = EstimateMsg {
            seq: 1,
            stamp_ns: 2,
            x_hat: [real(3), real(4)],
            k1_hat: real(5),
            p_diag: [real(6), real(7), real(8)],
            flags: 9,
        };
        let c = CommandMsg {
            seq: 1,
            stamp_ns: 2,
            u: real(3),
            d_hat: real(4),
            s: real(5),
            s2: real(6),
            flags: 7,
        };
        let rows = [
            (
                MeasurementMsg::HEADER,
                row(&m),
                "1,2.5,3,4.5,5.5,6.5,7.5,8\n",
            ),
            (TruthMsg::HEADER, row(&t), "1,2.5,3,4.5,5.5,6.5,7.5,8\n"),
            (
                EstimateMsg::HEADER,
                row(&e),
                "1,2,3.5,4.5,5.5,6.5,7.5,8.5,9\n",
            ),
            (CommandMsg::HEADER, row(&c), "1,2,3.5,4.5,5.5,6.5,7\n"),
        ];
        for (header, row, want) in rows {
            assert_eq!(row, want, "{header}");
            assert_eq!(header.split(',').count(), want.split(',').count());
        }
    }

    #[test]
    fn floats_are_written_to_round_trip() {
        let c = CommandMsg {
            seq: 7,
            stamp_ns: 9,
            u: Real(0.1 + 0.2),
            d_hat: Real(f64::NAN),
            s: Real(-0.0),
            s2: Real(1e-300),
            flags: 1,
        };
        assert_eq!(row(&c), "7,9,0.30000000000000004,NaN,-0.0,1e-300,1\n");
    }
}
