//! The nonsingular prescribed-time TSMC for the `n = 2` plant: the plain law
//! (15) fed by the observer (6)-(8), and the saturated law (19) + (24) fed by
//! the compound-disturbance observer (21)-(23).
//!
//! Written from Theorems 2 and 3, not from the printed (49) and (52), whose
//! signs are wrong (ERRATA 1, 2). Both make `s2' = -δ s2 - μ sig(s2)^(p2/q2)`
//! in continuous time whatever the disturbance, because `s` enters `s2` and
//! `s' = d̂ - d`.

use nbeam_shared::record::{command_flags, CommandOut, EstimateOut};
use nbeam_shared::NominalModel;

use crate::observer::{DisturbanceObserver, ObserverTerms};
use crate::surface::Surface;

/// The controller's memory: the observer's internal state `z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TsmcState {
    pub z: f64,
}

/// Every term of the law at one sample, for logging and for tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TsmcTerms {
    /// `f(x̂)` with the estimated `K1`.
    pub f: f64,
    pub observer: ObserverTerms,
    pub s2: f64,
    /// `α1 x2`
    pub alpha_x2: f64,
    /// `β1 d/dt sig(x1)^(p1/q1)`
    pub beta_d_sig: f64,
    /// `δ s2 + μ sig(s2)^(p2/q2)`
    pub reaching: f64,
    pub floored: bool,
}

#[derive(Clone, Copy, Debug)]
pub struct Tsmc {
    pub model: NominalModel,
    pub observer: DisturbanceObserver,
    pub surface: Surface,
    /// `Some(τ)`: the saturated law (19) + (24); `None`: the plain law (15).
    pub tau: Option<f64>,
    pub ts: f64,
}

impl Tsmc {
    pub fn new(
        model: NominalModel,
        observer: DisturbanceObserver,
        surface: Surface,
        tau: Option<f64>,
        ts: f64,
    ) -> Tsmc {
        Tsmc {
            model,
            observer,
            surface,
            tau,
            ts,
        }
    }

    pub fn initial_state(&self) -> TsmcState {
        TsmcState {
            z: self.observer.gains.z0,
        }
    }

    #[inline]
    pub fn terms(&self, state: &TsmcState, est: &EstimateOut) -> TsmcTerms {
        let [x1, x2] = est.x_hat;
        let f = self.model.drift(x1, est.k1_hat);
        let observer = self.observer.terms(state.z, x2, f);
        let s2 = self.surface.s2(x1, x2, observer.s);
        let (d_sig, floored) = self.surface.d_sig_x1(x1, x2);
        TsmcTerms {
            f,
            observer,
            s2,
            alpha_x2: self.surface.gains.alpha1 * x2,
            beta_d_sig: self.surface.gains.beta1 * d_sig,
            reaching: self.surface.reaching(s2),
            floored,
        }
    }

    /// Command `k` and the observer update over `[t_k, t_{k+1})`.
    #[inline]
    pub fn step(&self, state: &mut TsmcState, est: &EstimateOut) -> CommandOut {
        let t = self.terms(state, est);
        let b = self.model.input_gain();
        let (u, observer_input) = match self.tau {
            None => {
                // (15): u = -(1/g(x)) (f + α1 x2 + β1 d/dt sig + d̂ + δ s2 + μ sig(s2))
                let u = -(t.f + t.alpha_x2 + t.beta_d_sig + t.observer.d_hat + t.reaching) / b;
                (u, b * u)
            }
            Some(tau) => {
                // (24): v_r = -f - α1 x2 - β1 d/dt sig - D̂ - δ s2 - μ sig(s2)
                let v_r = -t.f - t.alpha_x2 - t.beta_d_sig - t.observer.d_hat - t.reaching;
                // (19) with g(x), not the printed g (ERRATA 2)
                (b * v_r / (b * b + tau), v_r)
            }
        };
        state.z = self
            .observer
            .advance(state.z, &t.observer, observer_input, self.ts);
        CommandOut {
            seq: est.seq,
            u,
            d_hat: t.observer.d_hat,
            s: t.observer.s,
            s2: t.s2,
            flags: if t.floored {
                command_flags::SINGULARITY_FLOORED
            } else {
                0
            },
        }
    }
}
