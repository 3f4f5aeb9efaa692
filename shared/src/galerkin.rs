//! Galerkin reduction (40)-(46) of the nonlocal strain gradient beam with the
//! single mode `φ(x) = sin(π x)`.
//!
//! (45) printed with strain gradient terms does not give the paper's
//! `K2 = -19.97`: for this mode `∫φ'''φ' = -∫(φ'')²`, the β² terms cancel and
//! `K2 = π⁴/4` for any α, β (ERRATA 6). We evaluate (44)-(46) as printed, so
//! the discrepancy is visible rather than hidden.

use std::f64::consts::PI;

use crate::config::BeamParameters;
use crate::Coefficients;

/// The mode-shape integrals over `[0, 1]` that (44)-(46) need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeIntegrals {
    /// `∫ φ²`
    pub phi_phi: f64,
    /// `∫ φ'' φ`
    pub phi2_phi: f64,
    /// `∫ φ⁽⁴⁾ φ`
    pub phi4_phi: f64,
    /// `∫ φ⁽⁶⁾ φ`
    pub phi6_phi: f64,
    /// `∫ (φ')²`
    pub phi1_sq: f64,
    /// `∫ φ''' φ'`
    pub phi3_phi1: f64,
    /// `∫ (φ'')²`
    pub phi2_sq: f64,
}

impl ModeIntegrals {
    /// Closed forms for `φ = sin(π x)`.
    pub fn first_sine_mode() -> ModeIntegrals {
        let p2 = PI * PI;
        let p4 = p2 * p2;
        ModeIntegrals {
            phi_phi: 0.5,
            phi2_phi: -p2 / 2.0,
            phi4_phi: p4 / 2.0,
            phi6_phi: -p4 * p2 / 2.0,
            phi1_sq: p2 / 2.0,
            phi3_phi1: -p4 / 2.0,
            phi2_sq: p4 / 2.0,
        }
    }
}

/// (44)-(46) for a homogeneous beam (39): `D̄xx = Āxx = Ī_A = 1`.
pub fn coefficients(beam: &BeamParameters) -> Coefficients {
    coefficients_with(beam, &ModeIntegrals::first_sine_mode())
}

pub fn coefficients_with(beam: &BeamParameters, m: &ModeIntegrals) -> Coefficients {
    let (a2, b2) = (beam.alpha * beam.alpha, beam.beta * beam.beta);
    let (dxx, axx, ia) = (1.0, 1.0, 1.0);
    let den = a2 * ia * m.phi2_phi - ia * m.phi_phi;
    let k1 = (b2 * dxx * m.phi6_phi - dxx * m.phi4_phi) / den;
    let axial = |weight: f64| {
        (axx / 2.0) * m.phi1_sq * weight - b2 * axx * (m.phi3_phi1 * weight + m.phi2_sq * weight)
    };
    let k2 = (axial(m.phi2_phi) - a2 * axial(m.phi4_phi)) / den;
    let g = beam.lambda * (a2 * PI * PI + 1.0) / den;
    Coefficients { k1, k2, g }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Composite Simpson rule on [0, 1].
    fn simpson(f: impl Fn(f64) -> f64) -> f64 {
        let n = 2000;
        let h = 1.0 / n as f64;
        let mut acc = f(0.0) + f(1.0);
        for i in 1..n {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            acc += w * f(i as f64 * h);
        }
        acc * h / 3.0
    }

    fn beam(alpha: f64, beta: f64, lambda: f64) -> Coefficients {
        coefficients(&BeamParameters {
            alpha,
            beta,
            lambda,
        })
    }

    #[test]
    fn closed_form_integrals_match_quadrature() {
        // d^n/dx^n sin(πx) = π^n sin(πx + nπ/2)
        let d = |n: i32, x: f64| PI.powi(n) * (PI * x + f64::from(n) * PI / 2.0).sin();
        let m = ModeIntegrals::first_sine_mode();
        let pairs = [
            (m.phi_phi, simpson(|x| d(0, x) * d(0, x))),
            (m.phi2_phi, simpson(|x| d(2, x) * d(0, x))),
            (m.phi4_phi, simpson(|x| d(4, x) * d(0, x))),
            (m.phi6_phi, simpson(|x| d(6, x) * d(0, x))),
            (m.phi1_sq, simpson(|x| d(1, x) * d(1, x))),
            (m.phi3_phi1, simpson(|x| d(3, x) * d(1, x))),
            (m.phi2_sq, simpson(|x| d(2, x) * d(2, x))),
        ];
        for (closed, numeric) in pairs {
            assert!(
                (closed - numeric).abs() < 1e-8 * closed.abs().max(1.0),
                "{closed} vs {numeric}"
            );
        }
    }

    #[test]
    fn k1_is_pi_to_the_fourth_for_the_local_beam() {
        let c = beam(0.0, 0.0, 0.545);
        assert!((c.k1 - PI.powi(4)).abs() < 1e-9);
        assert!((c.g + 2.0 * 0.545).abs() < 1e-12, "g = -2λ, got {}", c.g);
    }

    #[test]
    fn k1_follows_the_nonlocal_strain_gradient_closed_form() {
        for (alpha, beta) in [(0.1, 0.0), (0.0, 0.1), (0.2, 0.05), (0.05, 0.3)] {
            let c = beam(alpha, beta, 1.0);
            let p2 = PI * PI;
            let expected = p2 * p2 * (1.0 + beta * beta * p2) / (1.0 + alpha * alpha * p2);
            assert!((c.k1 - expected).abs() < 1e-9 * expected);
            assert!((c.g + 2.0).abs() < 1e-12);
        }
    }

    #[test]
    fn k2_of_the_printed_formula_is_pi4_over_4_whatever_alpha_and_beta() {
        // ERRATA 6: the paper's K2 = -19.97 cannot come from (45).
        for (alpha, beta) in [(0.0, 0.0), (0.3, 0.0), (0.0, 0.3), (0.2, 0.4)] {
            let c = beam(alpha, beta, 1.0);
            assert!((c.k2 - PI.powi(4) / 4.0).abs() < 1e-9, "K2 = {}", c.k2);
        }
    }
}
