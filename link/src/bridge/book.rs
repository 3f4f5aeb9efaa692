//! When each period's sample passed this side, for the round trip and the
//! leader's dwell.

use std::sync::atomic::{AtomicU64, Ordering};

/// Periods the rig remembers measurement departure times for.
pub(super) const BOOK: usize = 1 << 14;

/// When each period's sample passed this side: the rig's departures of
/// measurement k, or the leader's arrivals of it.
pub(super) struct Book {
    seq: Vec<AtomicU64>,
    at_ns: Vec<AtomicU64>,
}

impl Book {
    pub(super) fn new() -> Book {
        Book {
            seq: (0..BOOK).map(|_| AtomicU64::new(u64::MAX)).collect(),
            at_ns: (0..BOOK).map(|_| AtomicU64::new(0)).collect(),
        }
    }

    pub(super) fn put(&self, seq: u64, at_ns: u64) {
        let i = (seq as usize) % BOOK;
        self.at_ns[i].store(at_ns, Ordering::Relaxed);
        self.seq[i].store(seq, Ordering::Release);
    }

    pub(super) fn get(&self, seq: u64) -> Option<u64> {
        let i = (seq as usize) % BOOK;
        (self.seq[i].load(Ordering::Acquire) == seq).then(|| self.at_ns[i].load(Ordering::Relaxed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_book_answers_only_for_the_period_it_holds() {
        let b = Book::new();
        b.put(5, 100);
        assert_eq!(b.get(5), Some(100));
        assert_eq!(b.get(5 + BOOK as u64), None);
        b.put(5 + BOOK as u64, 200);
        assert_eq!(b.get(5), None);
    }
}
