//! The nominal model of the reduced nanobeam, eq. (47) written in the form of
//! system (1): `x1' = x2`, `x2' = f(x) + g(x) u + d` with
//! `f(x) = -K1 x1 - K2 x1^3` and `g(x) = -g`. The estimator and the controller
//! use this; only the plant adds integration, disturbance, noise and saturation.

use serde::{Deserialize, Serialize};

/// The coefficients of eq. (43)/(47) in the paper's own sign convention:
/// `Q'' + K1 Q + K2 Q^3 = -g P0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Coefficients {
    pub k1: f64,
    pub k2: f64,
    pub g: f64,
}

impl Coefficients {
    /// The values stated in section 7 of the paper.
    pub const PAPER: Coefficients = Coefficients {
        k1: 97.4,
        k2: -19.97,
        g: -1.09,
    };

    pub fn nominal(&self) -> NominalModel {
        NominalModel {
            k2: self.k2,
            g: self.g,
        }
    }
}

/// What the estimator and the controller know (Assumption 6): `K2` and `g`.
/// `K1` is passed in, because it is estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NominalModel {
    pub k2: f64,
    pub g: f64,
}

impl NominalModel {
    /// Drift `f(x)` of system (1) for stiffness `k1`.
    #[inline]
    pub fn drift(&self, x1: f64, k1: f64) -> f64 {
        -k1 * x1 - self.k2 * x1 * x1 * x1
    }

    /// `∂f/∂x1`.
    #[inline]
    pub fn drift_dx1(&self, x1: f64, k1: f64) -> f64 {
        -k1 - 3.0 * self.k2 * x1 * x1
    }

    /// `∂f/∂K1`.
    #[inline]
    pub fn drift_dk1(&self, x1: f64) -> f64 {
        -x1
    }

    /// Input gain `g(x)` of system (1); eq. (47) writes `-g u`, so this is `-g`
    /// (ERRATA 2: +1.09 for the paper's beam).
    #[inline]
    pub fn input_gain(&self) -> f64 {
        -self.g
    }

    /// `x2'` of the model, without disturbance.
    #[inline]
    pub fn acceleration(&self, x1: f64, k1: f64, u: f64) -> f64 {
        self.drift(x1, k1) + self.input_gain() * u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn system_one_form_matches_eq_47() {
        let c = Coefficients::PAPER;
        let m = c.nominal();
        let (x1, u) = (0.7, -3.0);
        let eq47 = -c.k1 * x1 - c.k2 * x1.powi(3) - c.g * u;
        assert!((m.acceleration(x1, c.k1, u) - eq47).abs() < 1e-12);
        assert!(m.input_gain() > 0.0);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let m = Coefficients::PAPER.nominal();
        let (x1, k1, h) = (0.8, 90.0, 1e-6);
        let fd_x1 = (m.drift(x1 + h, k1) - m.drift(x1 - h, k1)) / (2.0 * h);
        let fd_k1 = (m.drift(x1, k1 + h) - m.drift(x1, k1 - h)) / (2.0 * h);
        assert!((fd_x1 - m.drift_dx1(x1, k1)).abs() < 1e-6);
        assert!((fd_k1 - m.drift_dk1(x1)).abs() < 1e-6);
    }
}
