//! The reduced beam (47) and its fixed-step integration.

use nbeam_shared::Coefficients;

use crate::Disturbance;

/// `[x1', x2']` of (47): `x2' = -K1 x1 - K2 x1³ - g u + d(t)`.
#[inline]
pub fn derivative(c: &Coefficients, x: [f64; 2], u: f64, d: f64) -> [f64; 2] {
    [x[1], -c.k1 * x[0] - c.k2 * x[0] * x[0] * x[0] - c.g * u + d]
}

/// The RK4 step given the disturbance at the step's start, middle and end.
#[inline]
fn rk4_with(c: &Coefficients, x: [f64; 2], h: f64, u: f64, [d0, dm, d1]: [f64; 3]) -> [f64; 2] {
    let half = 0.5 * h;
    let k1 = derivative(c, x, u, d0);
    let k2 = derivative(c, [x[0] + half * k1[0], x[1] + half * k1[1]], u, dm);
    let k3 = derivative(c, [x[0] + half * k2[0], x[1] + half * k2[1]], u, dm);
    let k4 = derivative(c, [x[0] + h * k3[0], x[1] + h * k3[1]], u, d1);
    let w = h / 6.0;
    [
        x[0] + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x[1] + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
    ]
}

/// Integrate `[t, t + period)` in `substeps` equal RK4 steps with the command
/// held (zero-order hold).
///
/// The disturbance at a substep's end is the next one's start, so it is
/// evaluated once: two evaluations per substep instead of three. Its
/// transcendental functions are most of a period's cost, and the tuner runs
/// millions of periods.
#[inline]
pub fn integrate_period(
    c: &Coefficients,
    dist: &Disturbance,
    mut x: [f64; 2],
    t: f64,
    period: f64,
    substeps: u32,
    u: f64,
) -> [f64; 2] {
    let h = period / f64::from(substeps);
    let mut d0 = dist.at(t);
    for i in 0..substeps {
        let start = t + f64::from(i) * h;
        let dm = dist.at(start + 0.5 * h);
        let d1 = dist.at(t + f64::from(i + 1) * h);
        x = rk4_with(c, x, h, u, [d0, dm, d1]);
        d0 = d1;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use nbeam_shared::config::{DisturbanceShape, DisturbanceTerm};

    fn setup() -> (Coefficients, Disturbance) {
        let dist = Disturbance::new(&[
            DisturbanceTerm {
                shape: DisturbanceShape::Sin,
                amplitude: 2.0,
                omega: 3.0,
            },
            DisturbanceTerm {
                shape: DisturbanceShape::SinSqrt,
                amplitude: 3.0,
                omega: 0.2,
            },
        ]);
        (Coefficients::PAPER, dist)
    }

    fn error_at(substeps: u32, reference: [f64; 2]) -> f64 {
        let (c, dist) = setup();
        let x = integrate_period(&c, &dist, [1.0, 5.0], 0.0, 0.5, substeps, 4.0);
        ((x[0] - reference[0]).powi(2) + (x[1] - reference[1]).powi(2)).sqrt()
    }

    #[test]
    fn rk4_converges_at_fourth_order() {
        let (c, dist) = setup();
        let reference = integrate_period(&c, &dist, [1.0, 5.0], 0.0, 0.5, 20_000, 4.0);
        let errors: Vec<f64> = [10, 20, 40, 80]
            .iter()
            .map(|&n| error_at(n, reference))
            .collect();
        for pair in errors.windows(2) {
            let order = (pair[0] / pair[1]).log2();
            assert!(
                (3.7..4.3).contains(&order),
                "observed order {order} from errors {errors:?}"
            );
        }
    }

    #[test]
    fn unforced_linear_oscillator_keeps_its_energy() {
        // With K2 = 0, no input and no disturbance, x1 = cos(ω t).
        let c = Coefficients {
            k1: 4.0,
            k2: 0.0,
            g: -1.0,
        };
        let dist = Disturbance::default();
        let x = integrate_period(&c, &dist, [1.0, 0.0], 0.0, 1.0, 1000, 0.0);
        assert!((x[0] - 2.0_f64.cos()).abs() < 1e-10);
        assert!((x[1] + 2.0 * 2.0_f64.sin()).abs() < 1e-10);
    }
}
