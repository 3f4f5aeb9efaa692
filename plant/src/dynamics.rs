//! The reduced beam (47) and its fixed-step integration, written once for a
//! single trial (`f64`) and for several trials side by side ([`Lanes`]).

use std::ops::{Add, Mul, Neg, Sub};

use nbeam_shared::Coefficients;

use crate::lanes::Lanes;

/// The arithmetic the integration needs: one `f64`, or one per lane.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    fn splat(v: f64) -> Self;
}

impl Real for f64 {
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }
}

impl Real for Lanes {
    #[inline(always)]
    fn splat(v: f64) -> Lanes {
        Lanes::splat(v)
    }
}

/// `K1`, `K2` and `g`, one set per lane.
#[derive(Clone, Copy, Debug)]
pub struct Beam<T> {
    pub k1: T,
    pub k2: T,
    pub g: T,
}

impl From<&Coefficients> for Beam<f64> {
    fn from(c: &Coefficients) -> Beam<f64> {
        Beam {
            k1: c.k1,
            k2: c.k2,
            g: c.g,
        }
    }
}

/// `[x1', x2']` of (47): `x2' = -K1 x1 - K2 x1³ - g u + d(t)`.
#[inline(always)]
pub fn derivative<T: Real>(c: &Beam<T>, x: [T; 2], u: T, d: T) -> [T; 2] {
    [x[1], -c.k1 * x[0] - c.k2 * x[0] * x[0] * x[0] - c.g * u + d]
}

/// `x + a k`, component-wise.
#[inline(always)]
fn along<T: Real>(x: [T; 2], a: f64, k: [T; 2]) -> [T; 2] {
    let a = T::splat(a);
    [x[0] + a * k[0], x[1] + a * k[1]]
}

/// The RK4 step given the disturbance at the step's start, middle and end.
#[inline(always)]
fn rk4_with<T: Real>(c: &Beam<T>, x: [T; 2], h: f64, u: T, [d0, dm, d1]: [f64; 3]) -> [T; 2] {
    let half = 0.5 * h;
    let k1 = derivative(c, x, u, T::splat(d0));
    let k2 = derivative(c, along(x, half, k1), u, T::splat(dm));
    let k3 = derivative(c, along(x, half, k2), u, T::splat(dm));
    let k4 = derivative(c, along(x, h, k3), u, T::splat(d1));
    let (w, two) = (T::splat(h / 6.0), T::splat(2.0));
    [
        x[0] + w * (k1[0] + two * k2[0] + two * k3[0] + k4[0]),
        x[1] + w * (k1[1] + two * k2[1] + two * k3[1] + k4[1]),
    ]
}

/// Integrate one period in `substeps` equal RK4 steps with the command held
/// (zero-order hold), given `d` where RK4 samples it (`d[0]` at the
/// period's start, then each substep's midpoint and end, as
/// [`crate::Disturbance::fill_period`] lays them out). `d` is the same for
/// every lane: the lanes are trials of one scenario at the same time.
#[inline(always)]
pub fn integrate_period_of<T: Real>(
    c: &Beam<T>,
    mut x: [T; 2],
    period: f64,
    substeps: u32,
    u: T,
    d: &[f64],
) -> [T; 2] {
    debug_assert_eq!(d.len(), 1 + 2 * substeps as usize);
    let h = period / f64::from(substeps);
    let mut d0 = d[0];
    for pair in d[1..].chunks_exact(2) {
        x = rk4_with(c, x, h, u, [d0, pair[0], pair[1]]);
        d0 = pair[1];
    }
    x
}

/// [`integrate_period_of`] for one trial.
#[inline]
pub fn integrate_period(
    c: &Coefficients,
    x: [f64; 2],
    period: f64,
    substeps: u32,
    u: f64,
    d: &[f64],
) -> [f64; 2] {
    integrate_period_of(&Beam::from(c), x, period, substeps, u, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Disturbance;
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

    /// One period from `t = 0`, `d` evaluated directly.
    fn integrate(
        c: &Coefficients,
        dist: &Disturbance,
        x: [f64; 2],
        period: f64,
        substeps: u32,
        u: f64,
    ) -> [f64; 2] {
        let mut d = vec![0.0; 1 + 2 * substeps as usize];
        dist.fill_period(0.0, period, substeps, &mut d);
        integrate_period(c, x, period, substeps, u, &d)
    }

    fn error_at(substeps: u32, reference: [f64; 2]) -> f64 {
        let (c, dist) = setup();
        let x = integrate(&c, &dist, [1.0, 5.0], 0.5, substeps, 4.0);
        ((x[0] - reference[0]).powi(2) + (x[1] - reference[1]).powi(2)).sqrt()
    }

    #[test]
    fn rk4_converges_at_fourth_order() {
        let (c, dist) = setup();
        let reference = integrate(&c, &dist, [1.0, 5.0], 0.5, 20_000, 4.0);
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
        let x = integrate(&c, &dist, [1.0, 0.0], 1.0, 1000, 0.0);
        assert!((x[0] - 2.0_f64.cos()).abs() < 1e-10);
        assert!((x[1] + 2.0 * 2.0_f64.sin()).abs() < 1e-10);
    }
}
