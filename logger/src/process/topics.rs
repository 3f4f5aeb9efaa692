//! What the logger does with a sample of each topic beyond the common path:
//! its place in the join, and what it says about the state the run ends in.

use nbeam_shared::node::Sequenced;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

use super::join::{Joiner, Slot};
use super::FinalState;
use crate::mcap_log::Channel;

/// A sample type the logger subscribes to.
pub(crate) trait Topic: Channel {
    /// Put the sample into its period's slot.
    fn place(self, slot: &mut Slot);

    /// What the sample, end marker or not, tells beyond its own period.
    fn note(&self, _joiner: &mut Joiner, _end: &mut FinalState) {}
}

impl Topic for Measurement {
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
    fn place(self, slot: &mut Slot) {
        slot.c = Some(self);
    }
}
