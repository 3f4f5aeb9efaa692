//! A receiving stage steps only on samples it can trust: any NaN or infinite
//! value, a `seq` from the past or a stamp going backwards is caught by
//! `judge`, whatever the bit patterns a foreign producer sends.

use nbeam_shared::node::{judge, Sequenced, Verdict};
use nbeam_shared::samples::{Command, Estimate, Measurement};
use proptest::prelude::*;

/// Any f64 bit pattern: NaNs, infinities, subnormals, ordinary numbers.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<u64>().prop_map(f64::from_bits),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        -1e6..1e6f64,
    ]
}

fn measurement() -> impl Strategy<Value = Measurement> {
    (
        any::<u64>(),
        any_f64(),
        any::<u64>(),
        any_f64(),
        [any_f64(), any_f64()],
        any_f64(),
    )
        .prop_map(|(seq, t, stamp_ns, y, x_measured, u_applied)| Measurement {
            seq,
            t,
            stamp_ns,
            y,
            x_measured,
            u_applied,
            flags: 0,
            _pad: 0,
        })
}

fn check<S: Sequenced>(s: &S, expected: u64, last_stamp: u64, values: &[f64]) {
    let verdict = judge(s, expected, last_stamp);
    let finite = values.iter().all(|v| v.is_finite());
    match verdict {
        Verdict::Accept => {
            assert!(finite && s.seq() >= expected && s.stamp_ns() >= last_stamp)
        }
        Verdict::Stale => assert!(s.seq() < expected),
        Verdict::NonFinite => assert!(!finite && s.seq() >= expected),
        Verdict::TimeBackwards => assert!(finite && s.stamp_ns() < last_stamp),
    }
    // Nothing trustworthy is refused.
    if finite && s.seq() >= expected && s.stamp_ns() >= last_stamp {
        assert_eq!(verdict, Verdict::Accept);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn measurements_are_judged_by_every_value(m in measurement(), expected in any::<u64>(), last in any::<u64>()) {
        check(&m, expected, last, &[m.t, m.y, m.x_measured[0], m.x_measured[1], m.u_applied]);
    }

    #[test]
    fn estimates_are_judged_by_what_the_controller_uses(
        seq in 0u64..100, stamp_ns in 0u64..100, x in [any_f64(), any_f64()], k1 in any_f64(),
        expected in 0u64..100, last in 0u64..100,
    ) {
        let e = Estimate { seq, stamp_ns, x_hat: x, k1_hat: k1, ..Estimate::default() };
        check(&e, expected, last, &[x[0], x[1], k1]);
    }

    #[test]
    fn commands_are_judged_by_their_input(
        seq in 0u64..100, stamp_ns in 0u64..100, u in any_f64(), expected in 0u64..100, last in 0u64..100,
    ) {
        let c = Command { seq, stamp_ns, u, ..Command::default() };
        check(&c, expected, last, &[u]);
    }
}
