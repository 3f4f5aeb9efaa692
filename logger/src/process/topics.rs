//! What the logger does with a sample of each topic beyond the common path:
//! its CSV row, its place in the join, and what it says about the state the
//! run ends in.

use std::io::{self, Write};

use nbeam_shared::node::Sequenced;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

use super::join::{Joiner, Slot};
use super::FinalState;
use crate::mcap_log::Channel;

/// CSV header of each topic's file, in [`TOPICS`](crate::mcap_log::TOPICS) order.
pub(crate) const CSV_HEADERS: [&str; 4] = [
    "seq,t,stamp_ns,y,x1_measured,x2_measured,u_applied,flags",
    "seq,t,stamp_ns,x1,x2,d,u_applied,flags",
    "seq,stamp_ns,x1_hat,x2_hat,k1_hat,p11,p22,p33,flags",
    "seq,stamp_ns,u,d_hat,s,s2,flags",
];

/// A sample type the logger subscribes to.
pub(crate) trait Topic: Channel + Copy {
    /// The row under the topic's [`CSV_HEADERS`] entry.
    fn write_row(&self, out: &mut impl Write) -> io::Result<()>;

    /// Put the sample into its period's slot.
    fn place(self, slot: &mut Slot);

    /// What the sample, end marker or not, tells beyond its own period.
    fn note(&self, _joiner: &mut Joiner, _end: &mut FinalState) {}
}

impl Topic for Measurement {
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let m = self;
        writeln!(
            out,
            "{},{:?},{},{:?},{:?},{:?},{:?},{}",
            m.seq, m.t, m.stamp_ns, m.y, m.x_measured[0], m.x_measured[1], m.u_applied, m.flags
        )
    }

    fn place(self, slot: &mut Slot) {
        slot.m = Some(self);
    }

    fn note(&self, joiner: &mut Joiner, end: &mut FinalState) {
        if !joiner.truth_expected() {
            if self.seq > 0 {
                if let Some(previous) = joiner.slot(self.seq - 1) {
                    previous.u_next = Some(self.u_applied);
                }
            }
            if self.is_end() {
                end.x1 = self.y;
                end.x2 = self.x_measured[1];
            }
        }
        if !self.is_end() {
            joiner.saw_measurement(self.seq);
        }
    }
}

impl Topic for PlantTruth {
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let t = self;
        writeln!(
            out,
            "{},{:?},{},{:?},{:?},{:?},{:?},{}",
            t.seq, t.t, t.stamp_ns, t.x[0], t.x[1], t.d, t.u_applied, t.flags
        )
    }

    fn place(self, slot: &mut Slot) {
        slot.truth = Some(self);
    }

    fn note(&self, _joiner: &mut Joiner, end: &mut FinalState) {
        if self.is_end() {
            end.x1 = self.x[0];
            end.x2 = self.x[1];
        }
    }
}

impl Topic for Estimate {
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let e = self;
        writeln!(
            out,
            "{},{},{:?},{:?},{:?},{:?},{:?},{:?},{}",
            e.seq,
            e.stamp_ns,
            e.x_hat[0],
            e.x_hat[1],
            e.k1_hat,
            e.p_diag[0],
            e.p_diag[1],
            e.p_diag[2],
            e.flags
        )
    }

    fn place(self, slot: &mut Slot) {
        slot.e = Some(self);
    }

    fn note(&self, _joiner: &mut Joiner, end: &mut FinalState) {
        if !self.is_end() {
            end.k1_hat = self.k1_hat;
        }
    }
}

impl Topic for Command {
    fn write_row(&self, out: &mut impl Write) -> io::Result<()> {
        let c = self;
        writeln!(
            out,
            "{},{},{:?},{:?},{:?},{:?},{}",
            c.seq, c.stamp_ns, c.u, c.d_hat, c.s, c.s2, c.flags
        )
    }

    fn place(self, slot: &mut Slot) {
        slot.c = Some(self);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(sample: &impl Topic) -> String {
        let mut out = Vec::new();
        sample.write_row(&mut out).expect("write to memory");
        String::from_utf8(out).expect("utf-8")
    }

    #[test]
    fn each_row_has_as_many_fields_as_its_header() {
        let rows = [
            row(&Measurement::default()),
            row(&PlantTruth::default()),
            row(&Estimate::default()),
            row(&Command::default()),
        ];
        for (header, row) in CSV_HEADERS.iter().zip(&rows) {
            assert_eq!(header.split(',').count(), row.trim_end().split(',').count());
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
