//! The N-mode beam ([`ModalCoefficients`]) and its fixed-step integration:
//! the same RK4 as [`crate::dynamics`] over every modal amplitude, so that
//! one mode gives the bits of (47) itself (tested).

use nbeam_shared::config::MAX_MODES;
use nbeam_shared::galerkin::ModalCoefficients;

/// Modal amplitudes `Q_n` and rates `Q̇_n`, `n = 1..=modes` (the rest 0).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ModalState {
    pub q: [f64; MAX_MODES],
    pub v: [f64; MAX_MODES],
}

impl ModalState {
    /// Mode 1 at `[x1, x2]`, every other mode at rest.
    pub fn mode1(x: [f64; 2]) -> ModalState {
        let mut s = ModalState::default();
        s.q[0] = x[0];
        s.v[0] = x[1];
        s
    }

    /// Mode 1's `[Q_1, Q̇_1]`: the paper's `[x1, x2]`.
    pub fn x(&self) -> [f64; 2] {
        [self.q[0], self.v[0]]
    }
}

/// `[Q', Q̇']` of the N-mode beam: `Q_m'' = -K1_m Q_m - Σ_n C_mn Q_m Q_n² - g_m u`,
/// with `d` on mode 1 as in (47). The cubic sum runs in the order that makes
/// one mode `((K2 x1) x1) x1`, as (47) is evaluated.
#[inline(always)]
fn derivative(c: &ModalCoefficients, s: &ModalState, u: f64, d: f64) -> ModalState {
    let mut out = ModalState::default();
    for m in 0..c.modes {
        let qm = s.q[m];
        let mut cubic = c.cubic[m][0] * qm * s.q[0] * s.q[0];
        for n in 1..c.modes {
            cubic += c.cubic[m][n] * qm * s.q[n] * s.q[n];
        }
        let acc = -c.k1[m] * qm - cubic - c.g[m] * u;
        out.q[m] = s.v[m];
        out.v[m] = if m == 0 { acc + d } else { acc };
    }
    out
}

/// `s + a k` over the active modes.
#[inline(always)]
fn along(c: &ModalCoefficients, s: &ModalState, a: f64, k: &ModalState) -> ModalState {
    let mut out = *s;
    for m in 0..c.modes {
        out.q[m] = s.q[m] + a * k.q[m];
        out.v[m] = s.v[m] + a * k.v[m];
    }
    out
}

#[inline(always)]
fn rk4_with(
    c: &ModalCoefficients,
    s: &ModalState,
    h: f64,
    u: f64,
    [d0, dm, d1]: [f64; 3],
) -> ModalState {
    let half = 0.5 * h;
    let k1 = derivative(c, s, u, d0);
    let k2 = derivative(c, &along(c, s, half, &k1), u, dm);
    let k3 = derivative(c, &along(c, s, half, &k2), u, dm);
    let k4 = derivative(c, &along(c, s, h, &k3), u, d1);
    let (w, two) = (h / 6.0, 2.0);
    let mut out = *s;
    for m in 0..c.modes {
        out.q[m] = s.q[m] + w * (k1.q[m] + two * k2.q[m] + two * k3.q[m] + k4.q[m]);
        out.v[m] = s.v[m] + w * (k1.v[m] + two * k2.v[m] + two * k3.v[m] + k4.v[m]);
    }
    out
}

/// One period in `substeps` RK4 steps with `u` held, `d` laid out as for
/// [`crate::dynamics::integrate_period_of`].
#[inline]
pub fn integrate_period(
    c: &ModalCoefficients,
    mut s: ModalState,
    period: f64,
    substeps: u32,
    u: f64,
    d: &[f64],
) -> ModalState {
    debug_assert_eq!(d.len(), 1 + 2 * substeps as usize);
    let h = period / f64::from(substeps);
    let mut d0 = d[0];
    for pair in d[1..].chunks_exact(2) {
        s = rk4_with(c, &s, h, u, [d0, pair[0], pair[1]]);
        d0 = pair[1];
    }
    s
}

/// What the sensor reads of `s`: `[y, ẏ]` before noise.
#[inline]
pub fn sensed(c: &ModalCoefficients, s: &ModalState) -> [f64; 2] {
    use nbeam_shared::config::BeamOutput;
    match c.output {
        BeamOutput::Mode1 => s.x(),
        BeamOutput::Deflection => {
            let (mut w, mut w_dot) = (c.sensor[0] * s.q[0], c.sensor[0] * s.v[0]);
            for n in 1..c.modes {
                w += c.sensor[n] * s.q[n];
                w_dot += c.sensor[n] * s.v[n];
            }
            [w, w_dot]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics;
    use nbeam_shared::config::{BeamModes, BeamOutput, BeamParameters};
    use nbeam_shared::Coefficients;
    use proptest::prelude::*;

    fn local_beam() -> BeamParameters {
        BeamParameters {
            alpha: 0.0,
            beta: 0.0,
            lambda: 1.0,
        }
    }

    fn modes(n: usize) -> ModalCoefficients {
        let spec = BeamModes {
            modes: n,
            ..BeamModes::default()
        };
        ModalCoefficients::new(&Coefficients::PAPER, &local_beam(), &spec)
    }

    proptest! {
        /// One mode is (47): the same bits as the paper's reduced beam.
        #[test]
        fn one_mode_integrates_to_the_bits_of_eq_47(
            x1 in -2.0f64..2.0, x2 in -10.0f64..10.0, u in -50.0f64..50.0,
            t in 0.0f64..10.0, substeps in 1u32..20,
        ) {
            let c = modes(1);
            let dist = crate::disturbance::paper_7_1();
            let mut d = vec![0.0; 1 + 2 * substeps as usize];
            dist.fill_period(t, 1e-3, substeps, &mut d);
            let reduced = dynamics::integrate_period(&Coefficients::PAPER, [x1, x2], 1e-3, substeps, u, &d);
            let modal = integrate_period(&c, ModalState::mode1([x1, x2]), 1e-3, substeps, u, &d);
            prop_assert_eq!(modal.x()[0].to_bits(), reduced[0].to_bits());
            prop_assert_eq!(modal.x()[1].to_bits(), reduced[1].to_bits());
            prop_assert_eq!(sensed(&c, &modal), modal.x());
        }
    }

    /// `E(T)` of the unforced, undisturbed three-mode beam from a state
    /// with every mode moving, integrated with `steps` RK4 steps.
    fn energy_after(c: &ModalCoefficients, s0: ModalState, t_end: f64, steps: u32) -> f64 {
        let d = vec![0.0; 1 + 2 * steps as usize];
        let s = integrate_period(c, s0, t_end, steps, 0.0, &d);
        c.energy(&s.q, &s.v)
    }

    #[test]
    fn three_modes_keep_their_energy_to_the_order_rk4_gives_an_oscillator() {
        // The physical beam (K2 = π⁴/4 > 0): E is a bounded Hamiltonian. RK4
        // is not symplectic, but on an oscillator of frequency ω its step
        // multiplies the energy by |R(iωh)|² = 1 - (ωh)⁶/72 + O(h⁸): the
        // O(h⁵) local energy error cancels, so over a fixed time E drifts
        // down at O(h⁵) (one order better than the state's O(h⁴)), by about
        // Σ_m E_m N (ω_m h)⁶ / 72 in N steps.
        let shape = local_beam();
        let spec = BeamModes {
            modes: 3,
            actuator_at: 0.4,
            ..BeamModes::default()
        };
        let c =
            ModalCoefficients::new(&nbeam_shared::galerkin::coefficients(&shape), &shape, &spec);
        let mut s0 = ModalState::default();
        s0.q[..3].copy_from_slice(&[0.8, -0.05, 0.02]);
        s0.v[..3].copy_from_slice(&[2.0, 1.0, -3.0]);
        let e0 = c.energy(&s0.q, &s0.v);
        let t_end = 0.5;
        let steps = [2000u32, 4000, 8000];
        let drift: Vec<f64> = steps
            .iter()
            .map(|&n| (energy_after(&c, s0, t_end, n) - e0) / e0)
            .collect();
        assert!(
            drift.iter().all(|d| *d < 0.0),
            "RK4 loses energy: {drift:?}"
        );
        for pair in drift.windows(2) {
            let order = (pair[0] / pair[1]).log2();
            assert!(
                (4.7..5.3).contains(&order),
                "observed order {order} from relative drifts {drift:?}"
            );
        }
        let h = t_end / f64::from(steps[0]);
        let predicted: f64 = (0..3)
            .map(|m| {
                let wh = c.k1[m].sqrt() * h;
                c.mode_energy(m, s0.q[m], s0.v[m]) * f64::from(steps[0]) * wh.powi(6) / 72.0
            })
            .sum::<f64>()
            / e0;
        let ratio = -drift[0] / predicted;
        assert!(
            (0.5..2.0).contains(&ratio),
            "drift {} vs the linear prediction {predicted}",
            drift[0]
        );
    }

    #[test]
    fn the_cubic_couplings_make_the_modes_interact() {
        // Not a linear system in disguise: mode 3 at rest stays at rest
        // (every term of its equation carries Q_3), but with mode 3
        // displaced, mode 1's stiffness depends on it.
        let c = modes(3);
        let d = vec![0.0; 21];
        let mut alone = ModalState::mode1([0.5, 0.0]);
        let mut coupled = alone;
        coupled.q[2] = 0.01;
        alone = integrate_period(&c, alone, 0.1, 10, 0.0, &d);
        coupled = integrate_period(&c, coupled, 0.1, 10, 0.0, &d);
        assert_eq!(alone.q[2], 0.0);
        assert_eq!(alone.q[1], 0.0);
        assert!((alone.q[0] - coupled.q[0]).abs() > 1e-6);
    }

    #[test]
    fn the_sensor_sees_the_deflection_or_mode_1() {
        let mut spec = BeamModes {
            modes: 3,
            sensor_at: 0.25,
            ..BeamModes::default()
        };
        let mut s = ModalState::default();
        s.q[..3].copy_from_slice(&[1.0, 2.0, 3.0]);
        s.v[..3].copy_from_slice(&[-1.0, 0.5, 0.25]);
        let c = ModalCoefficients::new(&Coefficients::PAPER, &local_beam(), &spec);
        let phi = |n: f64| (n * std::f64::consts::PI * 0.25).sin();
        let [y, y_dot] = sensed(&c, &s);
        assert!((y - (phi(1.0) + 2.0 * phi(2.0) + 3.0 * phi(3.0))).abs() < 1e-12);
        assert!((y_dot - (-phi(1.0) + 0.5 * phi(2.0) + 0.25 * phi(3.0))).abs() < 1e-12);
        spec.output = BeamOutput::Mode1;
        let c = ModalCoefficients::new(&Coefficients::PAPER, &local_beam(), &spec);
        assert_eq!(sensed(&c, &s), [1.0, -1.0]);
    }
}
