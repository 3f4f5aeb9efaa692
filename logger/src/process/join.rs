//! The join: the samples of one period, from four topics arriving in any
//! order, become one [`StepRecord`], emitted in `seq` order.

use nbeam_shared::record::StepRecord;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

/// Periods the join buffer holds; a period still incomplete when a sample
/// this far ahead arrives is given up (a sample of it was lost).
pub(crate) const RING: usize = 8192;

/// What has arrived of one period.
#[derive(Clone, Copy, Default)]
pub(crate) struct Slot {
    seq: u64,
    pub m: Option<Measurement>,
    pub truth: Option<PlantTruth>,
    pub e: Option<Estimate>,
    pub c: Option<Command>,
    /// Without a truth topic, the command applied over this period is known
    /// only from the next measurement's `u_applied` (after the actuator's own
    /// limits).
    pub u_next: Option<f64>,
}

impl Slot {
    fn complete(&self, truth_expected: bool) -> bool {
        self.m.is_some()
            && self.e.is_some()
            && self.c.is_some()
            && if truth_expected {
                self.truth.is_some()
            } else {
                self.u_next.is_some()
            }
    }

    fn record(&self) -> Option<StepRecord> {
        let (m, e, c) = (self.m?, self.e?, self.c?);
        let (x, d, u) = match self.truth {
            Some(t) => (t.x, t.d, t.u_applied),
            None => ([f64::NAN; 2], f64::NAN, self.u_next.unwrap_or(f64::NAN)),
        };
        Some(StepRecord {
            seq: m.seq,
            t: m.t,
            x,
            d,
            y: m.y,
            x_hat: e.x_hat,
            k1_hat: e.k1_hat,
            u_c: c.u,
            u,
            d_hat: c.d_hat,
            s: c.s,
            s2: c.s2,
        })
    }
}

/// Joins the topics' samples by `seq` and emits records in order.
pub(crate) struct Joiner {
    ring: Vec<Slot>,
    next: u64,
    truth_expected: bool,
    /// The newest measurement's `seq`: how far the run has got.
    newest: u64,
    incomplete: u64,
    first_gap: Option<u64>,
    last_emitted: Option<u64>,
}

impl Joiner {
    pub fn new(truth_expected: bool) -> Joiner {
        Joiner {
            ring: vec![Slot::default(); RING],
            next: 0,
            truth_expected,
            newest: 0,
            incomplete: 0,
            first_gap: None,
            last_emitted: None,
        }
    }

    pub fn truth_expected(&self) -> bool {
        self.truth_expected
    }

    /// Periods given up because one of their samples never came.
    pub fn incomplete(&self) -> u64 {
        self.incomplete
    }

    /// A measurement of period `seq` arrived.
    pub fn saw_measurement(&mut self, seq: u64) {
        self.newest = self.newest.max(seq);
    }

    /// Period `seq`'s slot; `None` when the period was already emitted or given up.
    pub fn slot(&mut self, seq: u64) -> Option<&mut Slot> {
        if seq < self.next {
            return None;
        }
        let s = &mut self.ring[(seq % RING as u64) as usize];
        if s.seq != seq {
            *s = Slot {
                seq,
                ..Slot::default()
            };
        }
        Some(s)
    }

    /// The log holds every period up to this one, with no gap before it.
    pub fn complete_through(&self) -> Option<u64> {
        match self.first_gap {
            Some(gap) => gap.checked_sub(1),
            None => self.last_emitted,
        }
    }

    /// Emit every complete period in order; give up periods that fell a
    /// whole ring behind the newest measurement.
    pub fn drain_ready<E>(
        &mut self,
        emit: impl FnMut(&StepRecord) -> Result<(), E>,
    ) -> Result<(), E> {
        self.drain(self.newest, emit)
    }

    /// At the end of the run: emit what is complete and give up the rest,
    /// which will never complete.
    pub fn drain_rest<E>(
        &mut self,
        emit: impl FnMut(&StepRecord) -> Result<(), E>,
    ) -> Result<(), E> {
        self.drain(self.newest + RING as u64, emit)
    }

    fn drain<E>(
        &mut self,
        newest: u64,
        mut emit: impl FnMut(&StepRecord) -> Result<(), E>,
    ) -> Result<(), E> {
        loop {
            let idx = (self.next % RING as u64) as usize;
            let slot = self.ring[idx];
            let ready = slot.seq == self.next && slot.complete(self.truth_expected);
            if ready {
                if let Some(r) = slot.record() {
                    emit(&r)?;
                }
                self.last_emitted = Some(self.next);
            } else if newest >= self.next + RING as u64 {
                self.incomplete += 1;
                self.first_gap.get_or_insert(self.next);
            } else {
                return Ok(());
            }
            self.next += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fill period `seq` with every sample but those `missing` names.
    fn fill(j: &mut Joiner, seq: u64, missing: &str) {
        j.saw_measurement(seq);
        let slot = j.slot(seq).expect("period not yet emitted");
        if !missing.contains('m') {
            slot.m = Some(Measurement {
                seq,
                ..Measurement::default()
            });
        }
        if !missing.contains('e') {
            slot.e = Some(Estimate::default());
        }
        if !missing.contains('c') {
            slot.c = Some(Command::default());
        }
        if !missing.contains('t') {
            slot.truth = Some(PlantTruth::default());
        }
    }

    fn emitted_by(j: &mut Joiner, rest: bool) -> Vec<u64> {
        let mut seqs = Vec::new();
        let emit = |r: &StepRecord| -> Result<(), ()> {
            seqs.push(r.seq);
            Ok(())
        };
        let drained = if rest {
            j.drain_rest(emit)
        } else {
            j.drain_ready(emit)
        };
        drained.expect("emit never fails");
        seqs
    }

    #[test]
    fn records_come_out_in_order_once_complete() {
        let mut j = Joiner::new(true);
        fill(&mut j, 1, "");
        assert!(emitted_by(&mut j, false).is_empty(), "period 0 is missing");
        fill(&mut j, 0, "");
        assert_eq!(emitted_by(&mut j, false), [0, 1]);
        assert_eq!(j.complete_through(), Some(1));
        assert!(
            j.slot(1).is_none(),
            "an emitted period takes no more samples"
        );
    }

    #[test]
    fn without_truth_a_period_waits_for_the_next_measurement() {
        let mut j = Joiner::new(false);
        fill(&mut j, 0, "t");
        assert!(emitted_by(&mut j, false).is_empty());
        j.slot(0).expect("open").u_next = Some(0.25);
        let mut us = Vec::new();
        j.drain_ready(|r| -> Result<(), ()> {
            us.push(r.u);
            Ok(())
        })
        .expect("emit never fails");
        assert_eq!(us, [0.25]);
    }

    #[test]
    fn a_period_missing_a_sample_is_given_up_a_ring_later() {
        let mut j = Joiner::new(true);
        fill(&mut j, 0, "c");
        fill(&mut j, 1, "");
        fill(&mut j, RING as u64 - 1, "");
        assert!(emitted_by(&mut j, false).is_empty());
        fill(&mut j, RING as u64, "");
        assert_eq!(emitted_by(&mut j, false), [1]);
        assert_eq!(j.incomplete(), 1);
        assert_eq!(j.complete_through(), None, "the gap is at period 0");
    }

    #[test]
    fn at_the_end_every_incomplete_period_is_given_up() {
        let mut j = Joiner::new(true);
        fill(&mut j, 0, "");
        fill(&mut j, 1, "e");
        fill(&mut j, 2, "");
        assert_eq!(emitted_by(&mut j, false), [0]);
        assert_eq!(emitted_by(&mut j, true), [2]);
        assert_eq!(j.incomplete(), 1);
        assert_eq!(j.complete_through(), Some(0));
    }
}
