//! The CSV files: one per topic and the trajectory, one row per sample or
//! control period, for spreadsheets and pandas. Floats are written with
//! Rust's shortest round-trip formatting, so reading a value back gives the
//! same bits.

use std::borrow::Cow;
use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use nbeam_shared::abi::SampleDesc;
use nbeam_shared::record::StepRecord;

use crate::fields::{self, Element};
use crate::mcap_log::Channel;

pub const HEADER: &str = "seq,t,x1,x2,d,y,x1_hat,x2_hat,k1_hat,u_c,u,d_hat,s,s2";

/// A value with a CSV file of its own, one row each: a control period's
/// record or a topic's sample (what the logger writes and the report's
/// export writes again).
pub trait CsvRow {
    /// The file's first line, the names of the row's columns.
    fn header() -> Cow<'static, str>;
    /// The row under [`header`](CsvRow::header), with its line end.
    fn write_row(&self, out: &mut impl Write) -> io::Result<()>;
}

impl CsvRow for StepRecord {
    fn header() -> Cow<'static, str> {
        HEADER.into()
    }

    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        write!(out, "{}", self.seq)?;
        for v in self.digest_fields() {
            write!(out, ",{v:?}")?;
        }
        writeln!(out)
    }
}

/// Write the CSV row of the sample `bytes` that `desc` describes, with its
/// line end: one column per element of each value field, in the order of
/// [`SampleDesc::csv_header`].
pub fn write_sample_row(desc: &SampleDesc, bytes: &[u8], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "{}", SampleRow { desc, bytes })
}

/// A sample's row, formatted in one pass: one `write!` per row, as a
/// hand-written row has, rather than one per column (the logger writes a
/// row per sample).
struct SampleRow<'a> {
    desc: &'a SampleDesc,
    bytes: &'a [u8],
}

impl fmt::Display for SampleRow<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for field in self.desc.value_fields() {
            for e in fields::elements(field, self.bytes) {
                if !first {
                    f.write_str(",")?;
                }
                first = false;
                match e {
                    Element::Integer(n) => fmt::Display::fmt(&n, f)?,
                    // Debug is the shortest text that reads back to the same bits.
                    Element::Float(x) => fmt::Debug::fmt(&x, f)?,
                }
            }
        }
        Ok(())
    }
}

/// A topic's samples, with the columns of their description.
impl<T: Channel> CsvRow for T {
    fn header() -> Cow<'static, str> {
        T::DESC.csv_header().into()
    }

    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        write_sample_row(&T::DESC, self.as_bytes(), out)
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

    /// A file of rows of type `T`, under their header.
    pub fn for_rows<T: CsvRow>(path: &Path) -> io::Result<CsvFile> {
        CsvFile::create(path, &T::header())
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
    use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

    use super::*;

    fn row(r: &impl CsvRow) -> String {
        let mut out = Vec::new();
        r.write_row(&mut out).expect("write to memory");
        String::from_utf8(out).expect("utf-8")
    }

    #[test]
    fn topic_headers_are_the_columns_readers_depend_on() {
        let headers = [
            (
                Measurement::header(),
                "seq,t,stamp_ns,y,x1_measured,x2_measured,u_applied,flags",
            ),
            (
                PlantTruth::header(),
                "seq,t,stamp_ns,x1,x2,d,u_applied,flags,modes,q1,q2,q3,q4,q5,q6,q7,q8,\
                 q1_dot,q2_dot,q3_dot,q4_dot,q5_dot,q6_dot,q7_dot,q8_dot",
            ),
            (
                Estimate::header(),
                "seq,stamp_ns,x1_hat,x2_hat,k1_hat,p11,p22,p33,flags",
            ),
            (Command::header(), "seq,stamp_ns,u,d_hat,s,s2,flags"),
            (StepRecord::header(), HEADER),
        ];
        for (got, want) in headers {
            assert_eq!(got, want);
        }
    }

    /// Column `i`'s value in the rows below: `i` for integers, `i + 0.5` for
    /// floats, so a column moved, dropped or written as the other kind shows;
    /// the padding is 99, which no row may show.
    fn real(i: u32) -> f64 {
        f64::from(i) + 0.5
    }

    #[test]
    fn each_topic_writes_its_value_fields_in_header_order() {
        let m = Measurement {
            seq: 1,
            t: real(2),
            stamp_ns: 3,
            y: real(4),
            x_measured: [real(5), real(6)],
            u_applied: real(7),
            flags: 8,
            _pad: 99,
        };
        let t = PlantTruth {
            seq: 1,
            t: real(2),
            stamp_ns: 3,
            x: [real(4), real(5)],
            d: real(6),
            u_applied: real(7),
            flags: 8,
            modes: 2,
            q: [real(9), real(10), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            q_dot: [real(11), real(12), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let e = Estimate {
            seq: 1,
            stamp_ns: 2,
            x_hat: [real(3), real(4)],
            k1_hat: real(5),
            p_diag: [real(6), real(7), real(8)],
            flags: 9,
            _pad: 99,
        };
        let c = Command {
            seq: 1,
            stamp_ns: 2,
            u: real(3),
            d_hat: real(4),
            s: real(5),
            s2: real(6),
            flags: 7,
            _pad: 99,
        };
        let rows = [
            (
                Measurement::header(),
                row(&m),
                "1,2.5,3,4.5,5.5,6.5,7.5,8\n",
            ),
            (
                PlantTruth::header(),
                row(&t),
                "1,2.5,3,4.5,5.5,6.5,7.5,8,2,9.5,10.5,0.0,0.0,0.0,0.0,0.0,0.0,11.5,12.5,0.0,0.0,0.0,0.0,0.0,0.0\n",
            ),
            (
                Estimate::header(),
                row(&e),
                "1,2,3.5,4.5,5.5,6.5,7.5,8.5,9\n",
            ),
            (Command::header(), row(&c), "1,2,3.5,4.5,5.5,6.5,7\n"),
        ];
        for (header, row, want) in rows {
            assert_eq!(row, want, "{header}");
            assert_eq!(header.split(',').count(), want.split(',').count());
        }
    }

    #[test]
    fn floats_are_written_to_round_trip() {
        let c = Command {
            seq: 7,
            stamp_ns: 9,
            u: 0.1 + 0.2,
            d_hat: f64::NAN,
            s: -0.0,
            s2: 1e-300,
            flags: 1,
            _pad: 0,
        };
        assert_eq!(row(&c), "7,9,0.30000000000000004,NaN,-0.0,1e-300,1\n");
    }
}
