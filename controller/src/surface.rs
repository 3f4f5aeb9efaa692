//! The terminal sliding surface (13) for `n = 2` and the reaching law of (16).

use nbeam_shared::config::SurfaceGains;
use nbeam_shared::sig;

#[derive(Clone, Copy, Debug)]
pub struct Surface {
    pub gains: SurfaceGains,
    /// Floor on `|x1|` in `d/dt sig(x1)^(p1/q1)` (ERRATA 5); 0 = none.
    singularity_floor: f64,
    /// `floor^(p1/q1 - 1)`: once `x1` is inside the floor (most of a
    /// settled run) the power is of this constant, so it is taken once.
    floor_power: f64,
}

impl Surface {
    pub fn new(gains: SurfaceGains, singularity_floor: f64) -> Surface {
        Surface {
            gains,
            singularity_floor,
            floor_power: singularity_floor.powf(Self::ratio(&gains) - 1.0),
        }
    }

    fn ratio(g: &SurfaceGains) -> f64 {
        f64::from(g.p1) / f64::from(g.q1)
    }

    pub fn singularity_floor(&self) -> f64 {
        self.singularity_floor
    }

    /// `s2 = x2 + α1 x1 + β1 sig(x1)^(p1/q1) + s` (13) with `y_d = 0`.
    #[inline]
    pub fn s2(&self, x1: f64, x2: f64, s: f64) -> f64 {
        let g = &self.gains;
        x2 + g.alpha1 * x1 + g.beta1 * sig(x1, g.p1, g.q1) + s
    }

    /// `d/dt sig(x1)^(p1/q1) = (p1/q1) |x1|^(p1/q1 - 1) x2`, singular at
    /// `x1 = 0`; returns the value and whether the floor acted.
    #[inline]
    pub fn d_sig_x1(&self, x1: f64, x2: f64) -> (f64, bool) {
        let r = Self::ratio(&self.gains);
        let a = x1.abs();
        let floored = a < self.singularity_floor;
        let power = if floored {
            self.floor_power
        } else {
            a.powf(r - 1.0)
        };
        (r * power * x2, floored)
    }

    /// `δ s2 + μ sig(s2)^(p2/q2)`: the right side of (16) with its sign flipped.
    #[inline]
    pub fn reaching(&self, s2: f64) -> f64 {
        let g = &self.gains;
        g.delta * s2 + g.mu * sig(s2, g.p2, g.q2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn surface(floor: f64) -> Surface {
        Surface::new(
            SurfaceGains {
                alpha1: 4.9,
                beta1: 3.0,
                delta: 3.0,
                mu: 0.01,
                p1: 3,
                q1: 5,
                p2: 1,
                q2: 3,
            },
            floor,
        )
    }

    #[test]
    fn d_sig_matches_the_chain_rule() {
        let s = surface(0.0);
        let (x1, x2, h) = (0.4, -1.3, 1e-7);
        let fd = (sig(x1 + h * x2, 3, 5) - sig(x1 - h * x2, 3, 5)) / (2.0 * h);
        let (v, floored) = s.d_sig_x1(x1, x2);
        assert!(!floored);
        assert!((v - fd).abs() < 1e-6);
    }

    #[test]
    fn the_floored_power_is_the_power_of_the_floor() {
        for floor in [1e-5, 1e-3, 0.25] {
            let s = surface(floor);
            for x1 in [0.0, 1e-9, -floor / 2.0, floor * 0.999] {
                let (v, floored) = s.d_sig_x1(x1, 2.0);
                assert!(floored);
                assert_eq!(v.to_bits(), (0.6 * floor.powf(0.6 - 1.0) * 2.0).to_bits());
            }
        }
    }

    #[test]
    fn floor_bounds_the_singular_term_and_says_so() {
        let s = surface(1e-3);
        let (v, floored) = s.d_sig_x1(1e-9, 2.0);
        assert!(floored);
        assert!((v - 0.6 * 1e-3f64.powf(-0.4) * 2.0).abs() < 1e-9);
        let (unbounded, _) = surface(0.0).d_sig_x1(0.0, 2.0);
        assert!(unbounded.is_infinite());
    }
}
