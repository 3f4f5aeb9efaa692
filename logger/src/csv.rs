//! The trajectory as CSV, one row per control period, for spreadsheets and
//! pandas. Floats are written with Rust's shortest round-trip formatting, so
//! reading a value back gives the same bits.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use nbeam_shared::record::StepRecord;

pub const HEADER: &str = "seq,t,x1,x2,d,y,x1_hat,x2_hat,k1_hat,u_c,u,d_hat,s,s2";

/// A buffered CSV file that starts with its header line.
pub(crate) struct CsvFile {
    pub out: BufWriter<File>,
}

impl CsvFile {
    pub fn create(path: &Path, header: &str) -> io::Result<CsvFile> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{header}")?;
        Ok(CsvFile { out })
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
        let out = &mut self.file.out;
        write!(out, "{}", r.seq)?;
        for v in r.digest_fields() {
            write!(out, ",{v:?}")?;
        }
        writeln!(out)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }

    pub fn finish(mut self) -> io::Result<()> {
        self.file.finish()
    }
}
