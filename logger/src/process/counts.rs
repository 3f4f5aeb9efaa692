//! Each topic's sequence check: samples received, lost and repeated, and
//! whether its end marker came.

use serde::{Deserialize, Serialize};

/// Counts of one topic's sequence check.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TopicCounts {
    pub received: u64,
    /// Gaps in `seq`.
    pub lost: u64,
    /// Samples with a `seq` at or below one already seen.
    pub duplicates: u64,
    pub ended: bool,
}

/// One topic's counts and the `seq` it expects next.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SeqCheck {
    pub counts: TopicCounts,
    next: u64,
}

impl SeqCheck {
    /// A sample of the run: counted, and true unless it is from the past.
    pub fn accept(&mut self, seq: u64) -> bool {
        self.counts.received += 1;
        self.check(seq)
    }

    /// The end marker, which carries the `seq` after the last sample.
    pub fn end(&mut self, seq: u64) {
        self.counts.ended = true;
        self.check(seq);
    }

    fn check(&mut self, seq: u64) -> bool {
        if seq < self.next {
            self.counts.duplicates += 1;
            return false;
        }
        self.counts.lost += seq - self.next;
        self.next = seq + 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts_after(samples: &[u64], end: Option<u64>) -> TopicCounts {
        let mut check = SeqCheck::default();
        for &seq in samples {
            check.accept(seq);
        }
        if let Some(seq) = end {
            check.end(seq);
        }
        check.counts
    }

    #[test]
    fn gaps_count_as_lost_and_the_past_as_duplicates() {
        let c = |received, lost, duplicates, ended| TopicCounts {
            received,
            lost,
            duplicates,
            ended,
        };
        let cases: [(&[u64], Option<u64>, TopicCounts); 5] = [
            (&[0, 1, 2], Some(3), c(3, 0, 0, true)),
            (&[0, 2, 5], None, c(3, 3, 0, false)),
            (&[0, 1, 1, 0], None, c(4, 0, 2, false)),
            // Samples lost just before the end marker are lost all the same.
            (&[0, 1], Some(4), c(2, 2, 0, true)),
            (&[], Some(0), c(0, 0, 0, true)),
        ];
        for (samples, end, want) in cases {
            assert_eq!(counts_after(samples, end), want, "{samples:?} then {end:?}");
        }
    }

    #[test]
    fn only_a_sample_from_the_past_is_refused() {
        let mut check = SeqCheck::default();
        assert!(check.accept(0));
        assert!(check.accept(3));
        assert!(!check.accept(3));
        assert!(!check.accept(1));
        assert!(check.accept(4));
    }
}
