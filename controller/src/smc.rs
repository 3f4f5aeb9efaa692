//! The conventional SMC baseline (57)-(60): `s = x2 + Υ x1`,
//! `u = u_eq + u_c`, in the sign convention of (47) (`g` = the paper's g).

use nbeam_shared::config::SmcGains;
use nbeam_shared::record::{CommandOut, EstimateOut};
use nbeam_shared::{sgn, NominalModel};

#[derive(Clone, Copy, Debug)]
pub struct Smc {
    pub gains: SmcGains,
    pub model: NominalModel,
}

impl Smc {
    pub fn new(gains: SmcGains, model: NominalModel) -> Smc {
        Smc { gains, model }
    }

    /// `s` of (57) with `e = x1` (`y_d = 0`).
    #[inline]
    pub fn surface(&self, x1: f64, x2: f64) -> f64 {
        x2 + self.gains.upsilon * x1
    }

    #[inline]
    pub fn step(&self, est: &EstimateOut) -> CommandOut {
        let [x1, x2] = est.x_hat;
        let g = &self.gains;
        let k1 = est.k1_hat;
        let s = self.surface(x1, x2);
        let gp = self.model.g;
        // (59)
        let u_eq = (g.upsilon * x2 - k1 * x1 - self.model.k2 * x1 * x1 * x1) / gp;
        // (60)
        let u_c = ((k1 - g.k1_min) * x1.abs() + g.k) / gp * sgn(s);
        CommandOut {
            seq: est.seq,
            u: u_eq + u_c,
            d_hat: 0.0,
            s: 0.0,
            s2: s,
            flags: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nbeam_shared::Coefficients;

    fn smc(upsilon: f64, k: f64, k1_min: f64) -> Smc {
        let gains = SmcGains { upsilon, k, k1_min };
        Smc::new(gains, Coefficients::PAPER.nominal())
    }

    #[test]
    fn equivalent_control_cancels_s_dot_for_the_nominal_model() {
        // (59): with u = u_eq and d = 0, s' = Υ x2 + f + g(x) u = 0.
        let model = Coefficients::PAPER.nominal();
        let smc = smc(2.0, 0.0, 97.4);
        let est = EstimateOut {
            seq: 0,
            x_hat: [0.0, 0.0],
            k1_hat: 97.4,
            p_diag: [0.0; 3],
        };
        for (x1, x2) in [(0.5, 1.0), (-1.2, 3.0), (2.0, -0.4)] {
            let cmd = smc.step(&EstimateOut {
                x_hat: [x1, x2],
                ..est
            });
            let s_dot = 2.0 * x2 + model.acceleration(x1, 97.4, cmd.u);
            assert!(s_dot.abs() < 1e-9, "s' = {s_dot}");
        }
    }

    #[test]
    fn switching_term_pushes_towards_the_surface() {
        let smc = smc(1.0, 10.0, 94.8);
        for (x1, x2) in [(0.5, 1.0), (-1.2, -3.0), (0.0, 0.3)] {
            let est = EstimateOut {
                seq: 0,
                x_hat: [x1, x2],
                k1_hat: 97.4,
                p_diag: [0.0; 3],
            };
            let s = smc.surface(x1, x2);
            let cmd = smc.step(&est);
            // With the true K1 = 97.4 and d = 0: s s' ≤ -K |s|.
            let model = Coefficients::PAPER.nominal();
            let s_dot = x2 + model.acceleration(x1, 97.4, cmd.u);
            assert!(s * s_dot <= -10.0 * s.abs() + 1e-9);
        }
    }
}
