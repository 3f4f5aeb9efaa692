//! The extended Kalman filter (26)-(30) on the augmented state `[x1, x2, K1]`.
//!
//! The model is (47) discretised by forward Euler (27) with the applied
//! command held over the period; `K1` is a random walk. The paper prints only
//! the 2x2 block of the Jacobian (56); the full 3x3 one has
//! `∂x2⁺/∂K1 = -Ts x1` and a constant third row (ERRATA 3). Everything is on
//! fixed-size matrices, so a step never allocates.

use nalgebra::{Matrix3, Vector3};

use nbeam_shared::config::EkfConfig;
use nbeam_shared::record::{EstimateOut, MeasurementIn};
use nbeam_shared::NominalModel;

#[derive(Clone, Debug)]
pub struct Ekf {
    model: NominalModel,
    ts: f64,
    q: Matrix3<f64>,
    r: f64,
    x: Vector3<f64>,
    p: Matrix3<f64>,
    started: bool,
}

impl Ekf {
    pub fn new(cfg: &EkfConfig, model: NominalModel, ts: f64) -> Ekf {
        Ekf {
            model,
            ts,
            q: Matrix3::from_diagonal(&Vector3::from(cfg.q)),
            r: cfg.r,
            x: Vector3::from(cfg.x0),
            p: Matrix3::from_diagonal(&Vector3::from(cfg.p0)),
            started: false,
        }
    }

    /// `f_cl` of (26): one Euler period of the augmented model.
    #[inline]
    pub fn transition(&self, x: &Vector3<f64>, u: f64) -> Vector3<f64> {
        Vector3::new(
            x[0] + self.ts * x[1],
            x[1] + self.ts * self.model.acceleration(x[0], x[2], u),
            x[2],
        )
    }

    /// `F = ∂f_cl/∂x` of (30), all three rows and columns.
    #[inline]
    pub fn jacobian(&self, x: &Vector3<f64>) -> Matrix3<f64> {
        let ts = self.ts;
        Matrix3::new(
            1.0,
            ts,
            0.0,
            ts * self.model.drift_dx1(x[0], x[2]),
            1.0,
            ts * self.model.drift_dk1(x[0]),
            0.0,
            0.0,
            1.0,
        )
    }

    pub fn state(&self) -> Vector3<f64> {
        self.x
    }

    pub fn covariance(&self) -> Matrix3<f64> {
        self.p
    }

    /// Predict over the previous period with the command the plant applied
    /// (28), then correct with `y_k` (29). The first measurement is only a
    /// correction of the initial estimate.
    #[inline]
    pub fn step(&mut self, m: &MeasurementIn) -> EstimateOut {
        if self.started {
            let f = self.jacobian(&self.x);
            self.x = self.transition(&self.x, m.u_applied_prev);
            self.p = f * self.p * f.transpose() + self.q;
        }
        self.started = true;

        // H = [1 0 0]
        let innovation = m.y - self.x[0];
        let s = self.p[(0, 0)] + self.r;
        let gain: Vector3<f64> = self.p.column(0) / s;
        self.x += gain * innovation;
        self.p -= gain * gain.transpose() * s;
        // Keep P symmetric against rounding.
        self.p = (self.p + self.p.transpose()) * 0.5;

        EstimateOut {
            seq: m.seq,
            x_hat: [self.x[0], self.x[1]],
            k1_hat: self.x[2],
            p_diag: [self.p[(0, 0)], self.p[(1, 1)], self.p[(2, 2)]],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nbeam_shared::Coefficients;

    fn filter() -> Ekf {
        let cfg = EkfConfig {
            x0: [1.0, 5.0, 20.0],
            p0: [1e-4, 1e-4, 1e4],
            q: [1e-4, 1e-4, 0.01],
            r: 0.01,
        };
        Ekf::new(&cfg, Coefficients::PAPER.nominal(), 1e-3)
    }

    #[test]
    fn jacobian_is_the_derivative_of_the_transition() {
        let ekf = filter();
        let x = Vector3::new(0.6, -2.0, 90.0);
        let j = ekf.jacobian(&x);
        for col in 0..3 {
            let h = 1e-6;
            let mut xp = x;
            let mut xm = x;
            xp[col] += h;
            xm[col] -= h;
            let fd = (ekf.transition(&xp, 3.0) - ekf.transition(&xm, 3.0)) / (2.0 * h);
            for row in 0..3 {
                assert!(
                    (fd[row] - j[(row, col)]).abs() < 1e-7,
                    "F[{row},{col}] = {} vs {}",
                    j[(row, col)],
                    fd[row]
                );
            }
        }
        // The column the paper's (56) leaves out.
        assert!((j[(1, 2)] + 1e-3 * 0.6).abs() < 1e-15);
    }

    #[test]
    fn covariance_stays_symmetric_and_positive() {
        let mut ekf = filter();
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let m = MeasurementIn {
                seq: k,
                t,
                y: (10.0 * t).cos(),
                x_measured: [0.0; 2],
                u_applied_prev: 1.0,
            };
            ekf.step(&m);
            let p = ekf.covariance();
            assert_eq!(p, p.transpose());
            assert!(p.symmetric_eigenvalues().iter().all(|&e| e > 0.0));
        }
    }
}
