//! The prescribed-time disturbance observer (6)-(8), and the same structure
//! for the compound disturbance (21)-(23): only the input term of `z'` differs
//! (`g(x) u`, or `v_r`).

use nbeam_shared::config::ObserverGains;
use nbeam_shared::{sgn, sig};

/// One evaluation of the observer at a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObserverTerms {
    /// `s = z - x2` (7)/(22).
    pub s: f64,
    /// `-k s - β0 sgn(s) - ε sig(s)^(p0/q0) - |f| sgn(s)`, shared by `z'` and `d̂`.
    pub switching: f64,
    /// `d̂ = switching - f` (6)/(21).
    pub d_hat: f64,
}

#[derive(Clone, Copy, Debug)]
pub struct DisturbanceObserver {
    pub gains: ObserverGains,
}

impl DisturbanceObserver {
    pub fn new(gains: ObserverGains) -> DisturbanceObserver {
        DisturbanceObserver { gains }
    }

    #[inline]
    pub fn terms(&self, z: f64, x2: f64, f: f64) -> ObserverTerms {
        let g = &self.gains;
        let s = z - x2;
        let switching =
            -g.k * s - g.beta0 * sgn(s) - g.epsilon * sig(s, g.p0, g.q0) - f.abs() * sgn(s);
        ObserverTerms {
            s,
            switching,
            d_hat: switching - f,
        }
    }

    /// Forward-Euler update of `z` over one period with `z' = switching + input`.
    #[inline]
    pub fn advance(&self, z: f64, terms: &ObserverTerms, input: f64, ts: f64) -> f64 {
        z + ts * (terms.switching + input)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn observer() -> DisturbanceObserver {
        DisturbanceObserver::new(ObserverGains {
            k: 4.0,
            beta0: 7.0,
            epsilon: 10.0,
            p0: 1,
            q0: 7,
            z0: 0.0,
        })
    }

    #[test]
    fn estimate_error_is_s_dot() {
        // (9): with x2' = f + b u + d, s' = d̂ - d.
        let o = observer();
        let (z, x2, f, b, u, d) = (0.3, -0.2, 12.0, 1.09, 4.0, 1.5);
        let t = o.terms(z, x2, f);
        let z_dot = t.switching + b * u;
        let x2_dot = f + b * u + d;
        assert!(((z_dot - x2_dot) - (t.d_hat - d)).abs() < 1e-12);
    }

    #[test]
    fn at_s_zero_the_estimate_is_minus_f() {
        let o = observer();
        let t = o.terms(1.0, 1.0, 7.5);
        assert_eq!(t.s, 0.0);
        assert_eq!(t.d_hat, -7.5);
    }
}
