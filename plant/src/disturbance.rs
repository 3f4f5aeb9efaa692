//! The external load disturbance `d(t)` as a sum of the paper's terms.

use nbeam_shared::config::{DisturbanceShape, DisturbanceTerm};

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Disturbance {
    terms: Vec<DisturbanceTerm>,
}

impl Disturbance {
    pub fn new(terms: &[DisturbanceTerm]) -> Disturbance {
        Disturbance {
            terms: terms.to_vec(),
        }
    }

    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        self.terms
            .iter()
            .map(|term| match term.shape {
                DisturbanceShape::Sin => term.amplitude * (term.omega * t).sin(),
                DisturbanceShape::SinSqrt => term.amplitude * (term.omega * (t + 1.0).sqrt()).sin(),
            })
            .sum()
    }

    /// `sup |d|`, bounded by the sum of amplitudes (Assumption 4).
    pub fn bound(&self) -> f64 {
        self.terms.iter().map(|t| t.amplitude.abs()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_7_1_disturbance() {
        let d = Disturbance::new(&[
            DisturbanceTerm {
                shape: DisturbanceShape::Sin,
                amplitude: 2.0,
                omega: 0.1 * std::f64::consts::PI,
            },
            DisturbanceTerm {
                shape: DisturbanceShape::SinSqrt,
                amplitude: 3.0,
                omega: 0.2,
            },
        ]);
        let t = 3.0_f64;
        let expected =
            2.0 * (0.1 * std::f64::consts::PI * t).sin() + 3.0 * (0.2 * (t + 1.0).sqrt()).sin();
        assert!((d.at(t) - expected).abs() < 1e-15);
        assert_eq!(d.bound(), 5.0);
        assert_eq!(Disturbance::default().at(1.0), 0.0);
    }
}
