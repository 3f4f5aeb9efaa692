//! Signed powers. The paper writes `s^(p/q)` with odd `p`, `q`: the real odd
//! root, which is `sign(s) |s|^(p/q)` (ERRATA 4).

/// The sign function with `sgn(0) = 0`. A NaN stays NaN so that a corrupted
/// input is visible downstream instead of silently becoming zero.
#[inline]
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        x * 0.0
    }
}

/// `sig(x, p, q) = sgn(x) |x|^(p/q)`, the odd-root power of the paper.
#[inline]
pub fn sig(x: f64, p: u32, q: u32) -> f64 {
    sgn(x) * x.abs().powf(f64::from(p) / f64::from(q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sgn_of_zero_is_zero() {
        assert_eq!(sgn(0.0), 0.0);
        assert_eq!(sgn(-0.0), 0.0);
        assert_eq!(sgn(3.0), 1.0);
        assert_eq!(sgn(-3.0), -1.0);
        assert!(sgn(f64::NAN).is_nan());
    }

    #[test]
    fn sig_is_the_real_odd_root() {
        // (-8)^(1/3) = -2 as a real odd root.
        assert!((sig(-8.0, 1, 3) + 2.0).abs() < 1e-12);
        assert!((sig(32.0, 3, 5) - 8.0).abs() < 1e-12);
        assert_eq!(sig(0.0, 1, 7), 0.0);
    }

    proptest! {
        #[test]
        fn sig_is_odd_and_keeps_sign(x in -1e6f64..1e6, pq in prop::sample::select(vec![(1u32, 3u32), (3, 5), (1, 7), (5, 7)])) {
            let (p, q) = pq;
            prop_assert_eq!(sig(-x, p, q), -sig(x, p, q));
            prop_assert!(sig(x, p, q) * x >= 0.0);
            // |sig(x)|^(q/p) recovers |x|
            let back = sig(x, p, q).abs().powf(f64::from(q) / f64::from(p));
            prop_assert!((back - x.abs()).abs() <= 1e-9 * x.abs().max(1.0));
        }
    }
}
