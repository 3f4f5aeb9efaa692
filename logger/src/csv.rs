//! The trajectory as CSV, one row per control period, for spreadsheets and
//! pandas. Floats are written with Rust's shortest round-trip formatting, so
//! reading a value back gives the same bits.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use nbeam_shared::record::StepRecord;

pub const HEADER: &str = "seq,t,x1,x2,d,y,x1_hat,x2_hat,k1_hat,u_c,u,d_hat,s,s2";

pub struct RecordWriter {
    out: BufWriter<File>,
}

impl RecordWriter {
    pub fn create(path: &Path) -> io::Result<RecordWriter> {
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{HEADER}")?;
        Ok(RecordWriter { out })
    }

    pub fn write(&mut self, r: &StepRecord) -> io::Result<()> {
        write!(self.out, "{}", r.seq)?;
        for v in r.digest_fields() {
            write!(self.out, ",{v:?}")?;
        }
        writeln!(self.out)
    }

    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    pub fn finish(mut self) -> io::Result<()> {
        self.out.flush()?;
        self.out.get_ref().sync_data()
    }
}
