//! Lemma 1: if `V' + ϑ V + ξ V^γ ≤ 0` then `V` reaches 0 by
//! `t0 + ln((ϑ V(t0)^(1-γ) + ξ) / ξ) / (ϑ (1 - γ))` (3).

use crate::config::{ObserverGains, SurfaceGains};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lemma1 {
    pub theta: f64,
    pub xi: f64,
    pub gamma: f64,
}

impl Lemma1 {
    /// For the observer's `V0 = s²/2`, from (10): `ϑ = 2k`, `ξ = 2^γ ε`,
    /// `γ = (p0 + q0) / (2 q0)`.
    pub fn for_observer(g: &ObserverGains) -> Lemma1 {
        Lemma1::for_half_square(g.k, g.epsilon, g.p0, g.q0)
    }

    /// For `V = s2²/2`, from (17)/(25): `ϑ = 2δ`, `ξ = 2^γ μ`,
    /// `γ = (p2 + q2) / (2 q2)`.
    pub fn for_surface(g: &SurfaceGains) -> Lemma1 {
        Lemma1::for_half_square(g.delta, g.mu, g.p2, g.q2)
    }

    /// `V = s²/2` with `V' ≤ -rate s² - gain |s|^(1 + p/q)`, the form both
    /// the observer's and the surface's analyses reach.
    fn for_half_square(rate: f64, gain: f64, p: u32, q: u32) -> Lemma1 {
        let gamma = f64::from(p + q) / (2.0 * f64::from(q));
        Lemma1 {
            theta: 2.0 * rate,
            xi: gain * 2f64.powf(gamma),
            gamma,
        }
    }

    /// The bound (3) on the settling time of `V` from `V(t0) = v0`.
    pub fn bound(&self, t0: f64, v0: f64) -> f64 {
        let one_minus = 1.0 - self.gamma;
        t0 + ((self.theta * v0.powf(one_minus) + self.xi) / self.xi).ln() / (self.theta * one_minus)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_is_exact_for_the_comparison_equation() {
        // V' = -ϑ V - ξ V^γ has the closed-form settling time (3); integrate it
        // finely and compare.
        let l = Lemma1 {
            theta: 2.0,
            xi: 0.5,
            gamma: 0.6,
        };
        let (mut v, mut t, h) = (3.0f64, 0.0, 1e-6);
        while v > 0.0 {
            v -= h * (l.theta * v + l.xi * v.max(0.0).powf(l.gamma));
            t += h;
        }
        let bound = l.bound(0.0, 3.0);
        assert!((t - bound).abs() < 1e-3, "{t} vs {bound}");
    }

    #[test]
    fn the_paper_gains_give_the_constants_of_10_and_17() {
        let text = include_str!("../../configs/paper-7.1-tsmc.toml");
        let s = crate::Scenario::from_toml_str(text, "7.1").expect("paper scenario");
        let c = &s.controller;
        let cases = [
            (
                Lemma1::for_observer(c.observer.as_ref().expect("observer")),
                8.0,
                10.0,
                4.0 / 7.0,
            ),
            (
                Lemma1::for_surface(c.surface.as_ref().expect("surface")),
                10.0,
                1e-4,
                2.0 / 3.0,
            ),
        ];
        for (l, theta, gain, gamma) in cases {
            assert_eq!((l.theta, l.gamma), (theta, gamma));
            assert!(
                (l.xi - gain * 2f64.powf(gamma)).abs() < 1e-12 * l.xi,
                "{l:?}"
            );
        }
    }

    #[test]
    fn zero_start_gives_zero_bound() {
        let l = Lemma1 {
            theta: 10.0,
            xi: 1e-4,
            gamma: 2.0 / 3.0,
        };
        assert_eq!(l.bound(0.0, 0.0), 0.0);
    }
}
