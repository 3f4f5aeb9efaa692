//! What a receiving stage checks on every sample before it steps on it.

use crate::samples::{Command, Estimate, Measurement, PlantTruth, FLAG_END};

/// A sample that can end a run.
pub trait Sequenced {
    fn seq(&self) -> u64;
    fn is_end(&self) -> bool;
    /// CLOCK_MONOTONIC when the producer published it.
    fn stamp_ns(&self) -> u64;
    /// Every value the receiver computes with is finite.
    fn finite(&self) -> bool;
}

/// What a receiving stage does with an input sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Step it.
    Accept,
    /// An old or repeated period, already answered: drop it.
    Stale,
    /// A value is NaN or infinite: answer it without stepping on it.
    NonFinite,
    /// Stamped before the previous sample: answer it without stepping on it.
    TimeBackwards,
}

/// Judge `sample` given the next expected `seq` and the previous sample's
/// stamp. A stage never steps on what it rejects, so one bad sample from a
/// foreign producer cannot poison its state (an EKF fed one NaN stays NaN).
pub fn judge<I: Sequenced>(sample: &I, expected_seq: u64, last_stamp_ns: u64) -> Verdict {
    if sample.seq() < expected_seq {
        Verdict::Stale
    } else if !sample.finite() {
        Verdict::NonFinite
    } else if sample.stamp_ns() < last_stamp_ns {
        Verdict::TimeBackwards
    } else {
        Verdict::Accept
    }
}

/// Every sample type carries `seq`, `stamp_ns` and `flags` alike; what
/// differs is which of its values the receiver computes with.
macro_rules! sequenced {
    ($ty:ty, |$s:ident| $values:expr) => {
        impl Sequenced for $ty {
            fn finite(&self) -> bool {
                let $s = self;
                $values.iter().all(|v: &f64| v.is_finite())
            }
            fn seq(&self) -> u64 {
                self.seq
            }
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
            fn is_end(&self) -> bool {
                self.flags & FLAG_END != 0
            }
        }
    };
}

sequenced!(Measurement, |s| [
    s.t,
    s.y,
    s.x_measured[0],
    s.x_measured[1],
    s.u_applied
]);
// The covariance is the estimator's business; the controller uses these.
sequenced!(Estimate, |s| [s.x_hat[0], s.x_hat[1], s.k1_hat]);
sequenced!(Command, |s| [s.u]);
sequenced!(PlantTruth, |s| [s.t, s.x[0], s.x[1], s.d]);
