//! Galerkin reduction (40)-(46) of the nonlocal strain gradient beam with the
//! single mode `φ(x) = sin(π x)`, and its extension to the modes
//! `φ_n(x) = sin(nπx)` ([`ModalCoefficients`]).
//!
//! (45) printed with strain gradient terms does not give the paper's
//! `K2 = -19.97`: for this mode `∫φ'''φ' = -∫(φ'')²`, the β² terms cancel and
//! `K2 = π⁴/4` for any α, β (ERRATA 6). We evaluate (44)-(46) as printed, so
//! the discrepancy is visible rather than hidden.

use std::f64::consts::PI;

use crate::config::{BeamModes, BeamOutput, BeamParameters, MAX_MODES};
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
        ModeIntegrals::sine_mode(1)
    }

    /// Closed forms for `φ_n = sin(nπx)` (`κ = nπ`; the derivatives are
    /// `κ^p sin(κx + pπ/2)`).
    pub fn sine_mode(n: usize) -> ModeIntegrals {
        let kappa = n as f64 * PI;
        let p2 = kappa * kappa;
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
    coefficients_of_mode(beam, m, PI * PI, 1.0)
}

/// (44)-(46) for one mode with integrals `m`, `κ²` of its shape
/// (`φ'' = -κ² φ`) and the shape's value `φ(a)` where the force acts: the
/// delta's projection (42) gives `λ (α² κ² + 1) φ(a)`, which is (46) for
/// `κ = π`, `a = 1/2`. `K2` is the mode's cubic self-coupling.
pub fn coefficients_of_mode(
    beam: &BeamParameters,
    m: &ModeIntegrals,
    kappa2: f64,
    phi_at_force: f64,
) -> Coefficients {
    let (a2, b2) = (beam.alpha * beam.alpha, beam.beta * beam.beta);
    let (dxx, axx, ia) = (1.0, 1.0, 1.0);
    let den = a2 * ia * m.phi2_phi - ia * m.phi_phi;
    let k1 = (b2 * dxx * m.phi6_phi - dxx * m.phi4_phi) / den;
    let axial = |weight: f64| {
        (axx / 2.0) * m.phi1_sq * weight - b2 * axx * (m.phi3_phi1 * weight + m.phi2_sq * weight)
    };
    let k2 = (axial(m.phi2_phi) - a2 * axial(m.phi4_phi)) / den;
    let g = beam.lambda * (a2 * kappa2 + 1.0) * phi_at_force / den;
    Coefficients { k1, k2, g }
}

/// The factors of the cubic term of mode `m`'s projection: the axial
/// integral's weight of mode `n` in `Σ_n A_n Q_n²` (the bracket of (38)), and
/// the linear factor `L_m` multiplying it, over the mass term; mode `m`'s
/// equation gets `+ (Σ_n A_n Q_n²) L_m Q_m`, so `C_mn = A_n L_m`.
fn cubic_factors(beam: &BeamParameters, m: &ModeIntegrals) -> (f64, f64) {
    let (a2, b2) = (beam.alpha * beam.alpha, beam.beta * beam.beta);
    let den = a2 * m.phi2_phi - m.phi_phi;
    let axial = 0.5 * m.phi1_sq - b2 * (m.phi3_phi1 + m.phi2_sq);
    (axial, (m.phi2_phi - a2 * m.phi4_phi) / den)
}

/// The N-mode beam: `Q_m'' + K1_m Q_m + Σ_n C_mn Q_m Q_n² = -g_m P0`
/// (`+ d` on mode 1), `m, n = 1..=modes`, and the sensor's view of each mode.
///
/// Mode 1 with the force at mid-span is the scenario's own `(K1, K2, g)`,
/// stated or from (44)-(46); the other modes and other force positions are
/// scaled from it by the projection's ratios for the beam's `α`, `β`, so a
/// beam given by its parameters gets exactly its projection, and the
/// paper's stated coefficients get higher modes of a beam with `K1_1 = 97.4`
/// (close to `π⁴ = 97.41`, the local beam's). With `φ_n = sin(nπx)` the
/// strain-gradient part of the axial bracket cancels (ERRATA 6) and the
/// couplings come out as `C_mn = K2 m² n²`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModalCoefficients {
    pub modes: usize,
    /// `K1_m`, the square of mode `m`'s linear frequency.
    pub k1: [f64; MAX_MODES],
    /// `C_mn`: mode `m`'s equation carries `C_mn Q_m Q_n²`.
    pub cubic: [[f64; MAX_MODES]; MAX_MODES],
    /// `g_m`: mode `m`'s equation carries `-g_m P0`.
    pub g: [f64; MAX_MODES],
    /// `φ_m(sensor_at)`.
    pub sensor: [f64; MAX_MODES],
    pub output: BeamOutput,
}

impl ModalCoefficients {
    /// The modes of `beam` scaled from mode 1's `mode1`, for a beam of shape
    /// `shape` (`α`, `β`; `λ` only scales `g`, which `mode1` fixes).
    pub fn new(
        mode1: &Coefficients,
        shape: &BeamParameters,
        beam: &BeamModes,
    ) -> ModalCoefficients {
        let n = beam.modes.clamp(1, MAX_MODES);
        let integrals: [ModeIntegrals; MAX_MODES] =
            std::array::from_fn(|i| ModeIntegrals::sine_mode(i + 1));
        let kappa2 = |i: usize| {
            let k = (i + 1) as f64 * PI;
            k * k
        };
        let shape_at = |i: usize, at: f64| sin_pi((i + 1) as f64 * at);
        let reference = coefficients_of_mode(shape, &integrals[0], kappa2(0), 1.0);
        let (a1, l1) = cubic_factors(shape, &integrals[0]);
        let mut c = ModalCoefficients {
            modes: n,
            k1: [0.0; MAX_MODES],
            cubic: [[0.0; MAX_MODES]; MAX_MODES],
            g: [0.0; MAX_MODES],
            sensor: [0.0; MAX_MODES],
            output: beam.output,
        };
        for i in 0..n {
            let own = coefficients_of_mode(
                shape,
                &integrals[i],
                kappa2(i),
                shape_at(i, beam.actuator_at),
            );
            c.k1[i] = mode1.k1 * (own.k1 / reference.k1);
            c.g[i] = mode1.g * (own.g / reference.g);
            c.sensor[i] = shape_at(i, beam.sensor_at);
            let (_, li) = cubic_factors(shape, &integrals[i]);
            for (cij, mj) in c.cubic[i].iter_mut().zip(&integrals).take(n) {
                let (aj, _) = cubic_factors(shape, mj);
                *cij = mode1.k2 * ((aj * li) / (a1 * l1));
            }
        }
        c
    }

    /// The energy the unforced, undisturbed model keeps: with `C_mn =
    /// K2 m² n²` the couplings derive from the potential
    /// `(K2/4) (Σ n² Q_n²)²`, so `E = Σ (Q̇_m² + K1_m Q_m²)/2 + (K2/4)(Σ n² Q_n²)²`
    /// (for α = 0 twice the beam's kinetic, bending and stretching energy).
    pub fn energy(&self, q: &[f64], v: &[f64]) -> f64 {
        let (mut quadratic, mut stretch) = (0.0, 0.0);
        for i in 0..self.modes {
            quadratic += 0.5 * (v[i] * v[i] + self.k1[i] * q[i] * q[i]);
            let n2 = ((i + 1) * (i + 1)) as f64;
            stretch += n2 * q[i] * q[i];
        }
        quadratic + 0.25 * (self.cubic[0][0]) * stretch * stretch
    }

    /// The energy of mode `m` alone, `(Q̇_m² + K1_m Q_m²)/2`.
    pub fn mode_energy(&self, m: usize, q: f64, v: f64) -> f64 {
        0.5 * (v * v + self.k1[m] * q * q)
    }

    /// The beam's deflection at `x` (fraction of the span).
    pub fn deflection_at(&self, x: f64, q: &[f64]) -> f64 {
        (0..self.modes)
            .map(|i| q[i] * sin_pi((i + 1) as f64 * x))
            .sum()
    }
}

/// `sin(πx)`, exact where it is 0 or ±1: a mode's node is a node, so an
/// actuator or a sensor there does not touch the mode at all (`sin(π)` in
/// floating point is 1.2e-16, not 0).
pub fn sin_pi(x: f64) -> f64 {
    let r = x.rem_euclid(2.0);
    if r == 0.0 || r == 1.0 {
        0.0
    } else if r == 0.5 {
        1.0
    } else if r == 1.5 {
        -1.0
    } else {
        (PI * x).sin()
    }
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

    /// `∫₀¹ φ_m^(p) φ_n^(q)` for `φ_k = sin(kπx)`, in closed form for any
    /// pair, so the projection below is built without assuming orthogonality.
    fn product(m: usize, p: u32, n: usize, q: u32) -> f64 {
        let (a, b) = (m as f64 * PI, n as f64 * PI);
        let (f1, f2) = (f64::from(p) * PI / 2.0, f64::from(q) * PI / 2.0);
        let cos_integral = |c: f64, psi: f64| {
            if c == 0.0 {
                psi.cos()
            } else {
                ((c + psi).sin() - psi.sin()) / c
            }
        };
        let half = 0.5 * (cos_integral(a - b, f1 - f2) - cos_integral(a + b, f1 + f2));
        a.powi(p as i32) * b.powi(q as i32) * half
    }

    fn modes_of(beam: &BeamParameters, n: usize, at: f64) -> ModalCoefficients {
        let spec = BeamModes {
            modes: n,
            actuator_at: at,
            sensor_at: 0.3,
            output: BeamOutput::Deflection,
        };
        ModalCoefficients::new(&coefficients(beam), beam, &spec)
    }

    const SHAPES: [(f64, f64); 4] = [(0.0, 0.0), (0.1, 0.0), (0.0, 0.08), (0.15, 0.05)];

    fn shape(alpha: f64, beta: f64, lambda: f64) -> BeamParameters {
        BeamParameters {
            alpha,
            beta,
            lambda,
        }
    }

    #[test]
    fn modal_stiffnesses_are_the_simply_supported_beams_eigenvalues() {
        // Linear part of (38) with w = sin(κx) e^{iωt}: ω² = κ⁴ (1 + β²κ²) / (1 + α²κ²).
        for (alpha, beta) in SHAPES {
            let c = modes_of(&shape(alpha, beta, 0.7), MAX_MODES, 0.5);
            for m in 0..MAX_MODES {
                let k2 = ((m + 1) as f64 * PI).powi(2);
                let exact = k2 * k2 * (1.0 + beta * beta * k2) / (1.0 + alpha * alpha * k2);
                let rel = (c.k1[m] - exact).abs() / exact;
                assert!(
                    rel < 1e-9,
                    "mode {}: {} vs {exact} ({rel:e})",
                    m + 1,
                    c.k1[m]
                );
            }
        }
    }

    #[test]
    fn full_projection_of_the_linear_part_has_the_same_frequencies() {
        // M Q'' + K Q = 0 with M_ij = ∫φ_i (α²φ_j'' - φ_j) and
        // K_ij = ∫φ_i (β²φ_j⁽⁶⁾ - φ_j⁽⁴⁾), every pair integrated: ω² are the
        // eigenvalues of (-M)⁻¹(-K).
        use nalgebra::DMatrix;
        let n = MAX_MODES;
        for (alpha, beta) in SHAPES {
            let (a2, b2) = (alpha * alpha, beta * beta);
            let mass = DMatrix::from_fn(n, n, |i, j| {
                -(a2 * product(i + 1, 0, j + 1, 2) - product(i + 1, 0, j + 1, 0))
            });
            let stiff = DMatrix::from_fn(n, n, |i, j| {
                -(b2 * product(i + 1, 0, j + 1, 6) - product(i + 1, 0, j + 1, 4))
            });
            let l = mass
                .cholesky()
                .expect("the mass matrix is positive definite");
            let l_inv = l
                .l()
                .try_inverse()
                .expect("a Cholesky factor is invertible");
            let s = &l_inv * stiff * l_inv.transpose();
            let s = (&s + s.transpose()) * 0.5;
            let mut eig: Vec<f64> = s.symmetric_eigen().eigenvalues.iter().copied().collect();
            eig.sort_by(f64::total_cmp);
            let c = modes_of(&shape(alpha, beta, 1.0), n, 0.5);
            for (m, e) in eig.iter().enumerate() {
                let rel = (c.k1[m] - e).abs() / e;
                assert!(
                    rel < 1e-9,
                    "α {alpha} β {beta} mode {}: {} vs {e}",
                    m + 1,
                    c.k1[m]
                );
            }
        }
    }

    #[test]
    fn cubic_couplings_and_input_gains_are_the_projection_of_38() {
        // Mode m carries (Σ_j A_j Q_j²) (N_mm Q_m) over its mass term, with
        // A_j = ½∫(φ_j')² - β²∫(φ_j' φ_j⁽³⁾ + (φ_j'')²) and
        // N_mk = ∫φ_m (φ_k'' - α²φ_k⁽⁴⁾) (zero off the diagonal); the force
        // P0 δ(x - a) projects to λ (α² φ_m''(a) - φ_m(a)) P0 by (42).
        let n = 5;
        for (alpha, beta) in SHAPES {
            let (a2, b2) = (alpha * alpha, beta * beta);
            let lambda = 0.9;
            let at = 0.37;
            let c = modes_of(&shape(alpha, beta, lambda), n, at);
            for m in 1..=n {
                for k in (1..=n).filter(|&k| k != m) {
                    let off = product(m, 0, k, 2) - a2 * product(m, 0, k, 4);
                    assert!(off.abs() < 1e-9 * (m * k) as f64, "N_{m}{k} = {off}");
                }
                let mass = a2 * product(m, 0, m, 2) - product(m, 0, m, 0);
                let linear = (product(m, 0, m, 2) - a2 * product(m, 0, m, 4)) / mass;
                for j in 1..=n {
                    let axial = 0.5 * product(j, 1, j, 1)
                        - b2 * (product(j, 1, j, 3) + product(j, 2, j, 2));
                    let want = axial * linear;
                    let got = c.cubic[m - 1][j - 1];
                    assert!(
                        (got - want).abs() < 1e-9 * want.abs(),
                        "C_{m}{j}: {got} vs {want}"
                    );
                    let rule = c.cubic[0][0] * ((m * m * j * j) as f64);
                    assert!((got - rule).abs() < 1e-9 * rule.abs(), "C_mn = K2 m² n²");
                }
                let kappa = m as f64 * PI;
                let phi = (kappa * at).sin();
                let force = lambda * (-a2 * kappa * kappa * phi - phi);
                // Q_m'' + ... = (force / mass) P0 = -g_m P0.
                let want_g = -force / mass;
                let got_g = c.g[m - 1];
                assert!(
                    (got_g - want_g).abs() < 1e-9 * want_g.abs(),
                    "g_{m}: {got_g} vs {want_g}"
                );
            }
        }
    }

    #[test]
    fn one_mode_at_mid_span_is_the_scenarios_own_coefficients() {
        let spec = BeamModes::default();
        for mode1 in [Coefficients::PAPER, beam(0.12, 0.04, 0.545)] {
            let c = ModalCoefficients::new(&mode1, &shape(0.0, 0.0, 1.0), &spec);
            assert_eq!(c.modes, 1);
            assert_eq!(c.k1[0].to_bits(), mode1.k1.to_bits());
            assert_eq!(c.cubic[0][0].to_bits(), mode1.k2.to_bits());
            assert_eq!(c.g[0].to_bits(), mode1.g.to_bits());
            assert_eq!(c.sensor[0], 1.0);
        }
    }

    #[test]
    fn even_modes_are_not_driven_from_mid_span() {
        let c = modes_of(&shape(0.0, 0.0, 1.0), 4, 0.5);
        assert_eq!(
            (c.g[1], c.g[3]),
            (0.0, 0.0),
            "mid-span is a node of modes 2 and 4"
        );
        assert!((c.g[2] + c.g[0]).abs() < 1e-12, "sin(3π/2) = -1");
        for x in [0.1, 0.25, 0.37, 1.3, 7.9] {
            assert!((sin_pi(x) - (PI * x).sin()).abs() < 1e-12);
        }
    }
}
