//! The delay line a test or a study puts on the receiving side of a link
//! (`[hosts.<name>.emulate]`): this kernel has no netem, and a delay line
//! in the bridge delays exactly the loop's samples, on the host's own
//! clock, with no process between the namespaces.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use nbeam_shared::config::Emulation;

/// When each arriving sample is let through, or that it is dropped.
#[derive(Debug, Clone)]
pub struct DelayLine {
    delay_ns: u64,
    jitter_ns: u64,
    loss: f64,
    rng: ChaCha8Rng,
    last_release_ns: u64,
}

impl DelayLine {
    pub fn new(e: &Emulation) -> DelayLine {
        DelayLine {
            delay_ns: (e.delay_ms * 1e6) as u64,
            jitter_ns: (e.jitter_ms * 1e6) as u64,
            loss: e.loss_pct / 100.0,
            rng: ChaCha8Rng::seed_from_u64(e.seed),
            last_release_ns: 0,
        }
    }

    /// The time to release a sample that arrived at `arrival_ns`, or `None`
    /// if the line drops it. Releases never go backwards: a sample is not
    /// overtaken by a later one, as on one TCP stream.
    pub fn admit(&mut self, arrival_ns: u64) -> Option<u64> {
        if self.loss > 0.0 && self.rng.random::<f64>() < self.loss {
            return None;
        }
        let jitter = if self.jitter_ns > 0 {
            self.rng.random_range(0..=self.jitter_ns)
        } else {
            0
        };
        let release = arrival_ns
            .saturating_add(self.delay_ns)
            .saturating_add(jitter)
            .max(self.last_release_ns);
        self.last_release_ns = release;
        Some(release)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn line(delay_ms: f64, jitter_ms: f64, loss_pct: f64) -> DelayLine {
        DelayLine::new(&Emulation {
            delay_ms,
            jitter_ms,
            loss_pct,
            seed: 7,
        })
    }

    #[test]
    fn no_emulation_is_no_delay() {
        let mut l = line(0.0, 0.0, 0.0);
        assert_eq!(l.admit(1_000), Some(1_000));
        assert_eq!(l.admit(2_000), Some(2_000));
    }

    #[test]
    fn loss_drops_about_its_share() {
        let mut l = line(0.0, 0.0, 1.0);
        let dropped = (0..100_000).filter(|&i| l.admit(i).is_none()).count();
        assert!((800..1200).contains(&dropped), "{dropped} of 100000 at 1 %");
    }

    proptest! {
        /// Every released sample waited at least the delay and at most the
        /// delay plus the jitter beyond the one before it, and order holds.
        #[test]
        fn releases_keep_order_and_the_delay_bounds(
            delay in 0.0f64..2.0, jitter in 0.0f64..1.0,
            gaps in proptest::collection::vec(0u64..2_000_000, 1..200),
        ) {
            let mut l = line(delay, jitter, 0.0);
            let (d, j) = ((delay * 1e6) as u64, (jitter * 1e6) as u64);
            let (mut t, mut last) = (0u64, 0u64);
            for g in gaps {
                t += g;
                let r = l.admit(t).expect("no loss configured");
                prop_assert!(r >= t + d);
                prop_assert!(r >= last);
                prop_assert!(r <= (t + d + j).max(last));
                last = r;
            }
        }
    }
}
