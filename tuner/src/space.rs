//! What can be tuned, and how a point of the search space becomes a scenario.
//!
//! Continuous gains are one dimension each, searched within their bounds.
//! A discrete choice of odd exponents `p/q` is one dimension over `[0, n]`
//! for `n` listed pairs: the particle moves continuously and the pair is
//! `floor(x)` (the top edge `x = n` counts as the last pair), so the swarm's
//! arithmetic stays that of (32)-(33).

use nbeam_shared::config::ControllerKind;
use nbeam_shared::Scenario;

/// A continuous gain of the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Gain {
    ObserverK,
    ObserverBeta0,
    ObserverEpsilon,
    SurfaceAlpha1,
    SurfaceBeta1,
    SurfaceDelta,
    SurfaceMu,
    Tau,
    SmcUpsilon,
    SmcK,
}

pub const GAINS: [Gain; 10] = [
    Gain::ObserverK,
    Gain::ObserverBeta0,
    Gain::ObserverEpsilon,
    Gain::SurfaceAlpha1,
    Gain::SurfaceBeta1,
    Gain::SurfaceDelta,
    Gain::SurfaceMu,
    Gain::Tau,
    Gain::SmcUpsilon,
    Gain::SmcK,
];

impl Gain {
    /// The name used in `[tuning.parameters]`.
    pub fn name(&self) -> &'static str {
        match self {
            Gain::ObserverK => "observer.k",
            Gain::ObserverBeta0 => "observer.beta0",
            Gain::ObserverEpsilon => "observer.epsilon",
            Gain::SurfaceAlpha1 => "surface.alpha1",
            Gain::SurfaceBeta1 => "surface.beta1",
            Gain::SurfaceDelta => "surface.delta",
            Gain::SurfaceMu => "surface.mu",
            Gain::Tau => "tau",
            Gain::SmcUpsilon => "smc.upsilon",
            Gain::SmcK => "smc.k",
        }
    }

    pub fn from_name(name: &str) -> Option<Gain> {
        GAINS.into_iter().find(|g| g.name() == name)
    }

    /// The key the scenario's own validation uses for this gain.
    pub fn scenario_key(&self) -> String {
        format!("controller.{}", self.name())
    }

    /// Whether a controller of this kind has the gain.
    pub fn applies_to(&self, kind: ControllerKind) -> bool {
        match self {
            Gain::Tau => kind == ControllerKind::TsmcSaturated,
            Gain::SmcUpsilon | Gain::SmcK => kind == ControllerKind::Smc,
            _ => kind != ControllerKind::Smc,
        }
    }

    /// The scenario's value, if its controller has the gain.
    pub fn get(&self, s: &Scenario) -> Option<f64> {
        let c = &s.controller;
        match self {
            Gain::ObserverK => c.observer.map(|o| o.k),
            Gain::ObserverBeta0 => c.observer.map(|o| o.beta0),
            Gain::ObserverEpsilon => c.observer.map(|o| o.epsilon),
            Gain::SurfaceAlpha1 => c.surface.map(|o| o.alpha1),
            Gain::SurfaceBeta1 => c.surface.map(|o| o.beta1),
            Gain::SurfaceDelta => c.surface.map(|o| o.delta),
            Gain::SurfaceMu => c.surface.map(|o| o.mu),
            Gain::Tau => c.tau,
            Gain::SmcUpsilon => c.smc.map(|o| o.upsilon),
            Gain::SmcK => c.smc.map(|o| o.k),
        }
    }

    /// Set the gain; `false` if the scenario's controller lacks its section.
    pub fn set(&self, s: &mut Scenario, value: f64) -> bool {
        let c = &mut s.controller;
        let slot = match self {
            Gain::ObserverK => c.observer.as_mut().map(|o| &mut o.k),
            Gain::ObserverBeta0 => c.observer.as_mut().map(|o| &mut o.beta0),
            Gain::ObserverEpsilon => c.observer.as_mut().map(|o| &mut o.epsilon),
            Gain::SurfaceAlpha1 => c.surface.as_mut().map(|o| &mut o.alpha1),
            Gain::SurfaceBeta1 => c.surface.as_mut().map(|o| &mut o.beta1),
            Gain::SurfaceDelta => c.surface.as_mut().map(|o| &mut o.delta),
            Gain::SurfaceMu => c.surface.as_mut().map(|o| &mut o.mu),
            Gain::Tau => c.tau.as_mut(),
            Gain::SmcUpsilon => c.smc.as_mut().map(|o| &mut o.upsilon),
            Gain::SmcK => c.smc.as_mut().map(|o| &mut o.k),
        };
        match slot {
            Some(v) => {
                *v = value;
                true
            }
            None => false,
        }
    }
}

/// A pair of odd exponents `p/q` of the observer or the surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Exponent {
    ObserverP0Q0,
    SurfaceP1Q1,
    SurfaceP2Q2,
}

pub const EXPONENTS: [Exponent; 3] = [
    Exponent::ObserverP0Q0,
    Exponent::SurfaceP1Q1,
    Exponent::SurfaceP2Q2,
];

impl Exponent {
    /// The name used in `[tuning.discrete]`.
    pub fn name(&self) -> &'static str {
        match self {
            Exponent::ObserverP0Q0 => "observer.p0/q0",
            Exponent::SurfaceP1Q1 => "surface.p1/q1",
            Exponent::SurfaceP2Q2 => "surface.p2/q2",
        }
    }

    pub fn from_name(name: &str) -> Option<Exponent> {
        EXPONENTS.into_iter().find(|e| e.name() == name)
    }

    /// The scenario keys of `p` and `q`.
    pub fn scenario_keys(&self) -> [&'static str; 2] {
        match self {
            Exponent::ObserverP0Q0 => ["controller.observer.p0", "controller.observer.q0"],
            Exponent::SurfaceP1Q1 => ["controller.surface.p1", "controller.surface.q1"],
            Exponent::SurfaceP2Q2 => ["controller.surface.p2", "controller.surface.q2"],
        }
    }

    pub fn applies_to(&self, kind: ControllerKind) -> bool {
        kind != ControllerKind::Smc
    }

    pub fn get(&self, s: &Scenario) -> Option<(u32, u32)> {
        let c = &s.controller;
        match self {
            Exponent::ObserverP0Q0 => c.observer.map(|o| (o.p0, o.q0)),
            Exponent::SurfaceP1Q1 => c.surface.map(|o| (o.p1, o.q1)),
            Exponent::SurfaceP2Q2 => c.surface.map(|o| (o.p2, o.q2)),
        }
    }

    pub fn set(&self, s: &mut Scenario, (p, q): (u32, u32)) -> bool {
        let c = &mut s.controller;
        let slot = match self {
            Exponent::ObserverP0Q0 => c.observer.as_mut().map(|o| (&mut o.p0, &mut o.q0)),
            Exponent::SurfaceP1Q1 => c.surface.as_mut().map(|o| (&mut o.p1, &mut o.q1)),
            Exponent::SurfaceP2Q2 => c.surface.as_mut().map(|o| (&mut o.p2, &mut o.q2)),
        };
        match slot {
            Some((sp, sq)) => {
                *sp = p;
                *sq = q;
                true
            }
            None => false,
        }
    }
}

/// One dimension of the search.
#[derive(Clone, Debug, PartialEq)]
pub enum Dimension {
    Continuous {
        gain: Gain,
        lower: f64,
        upper: f64,
    },
    Discrete {
        exponent: Exponent,
        choices: Vec<(u32, u32)>,
    },
}

impl Dimension {
    pub fn name(&self) -> &'static str {
        match self {
            Dimension::Continuous { gain, .. } => gain.name(),
            Dimension::Discrete { exponent, .. } => exponent.name(),
        }
    }

    /// The box the swarm searches in this dimension.
    pub fn bounds(&self) -> (f64, f64) {
        match self {
            Dimension::Continuous { lower, upper, .. } => (*lower, *upper),
            Dimension::Discrete { choices, .. } => (0.0, choices.len() as f64),
        }
    }

    fn choice(choices: &[(u32, u32)], x: f64) -> (u32, u32) {
        let last = choices.len().saturating_sub(1);
        let i = if x.is_finite() && x > 0.0 {
            (x.floor() as usize).min(last)
        } else {
            0
        };
        choices[i]
    }
}

/// How near a bound, as a fraction of the parameter's range, a value counts
/// as on it: a swarm pressing on a wall stops there (the wall absorbs it),
/// or hovers within a few thousandths of the range of it.
pub const ON_BOUND_FRACTION: f64 = 0.01;

/// Which end of a parameter's range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bound {
    Lower,
    Upper,
}

impl Bound {
    pub fn as_str(&self) -> &'static str {
        match self {
            Bound::Lower => "lower",
            Bound::Upper => "upper",
        }
    }
}

/// A continuous parameter on, or within [`ON_BOUND_FRACTION`] of the range
/// of, one of its bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct OnBound {
    pub parameter: &'static str,
    pub bound: Bound,
    pub value: f64,
    /// The bound's value.
    pub limit: f64,
}

impl OnBound {
    /// The finding and what to do about it, in a sentence.
    pub fn advice(&self) -> String {
        let (name, bound, value, limit) =
            (self.parameter, self.bound.as_str(), self.value, self.limit);
        let place = if value == limit {
            format!("is on its {bound} bound")
        } else {
            format!(
                "is within {} % of the range of its {bound} bound {limit:?}",
                ON_BOUND_FRACTION * 100.0
            )
        };
        let direction = match self.bound {
            Bound::Lower => "lower",
            Bound::Upper => "raise",
        };
        format!(
            "{name} = {value:?} {place}: the optimum may lie outside the box; {direction} that bound of tuning.parameters.\"{name}\" (or say in the file why it is physical)"
        )
    }
}

/// Which bound `x` is on, or within `fraction` of the range of; the lower
/// one if both are (a range narrower than twice the margin).
pub fn bound_reached(x: f64, lower: f64, upper: f64, fraction: f64) -> Option<Bound> {
    let margin = fraction * (upper - lower);
    if x - lower <= margin {
        Some(Bound::Lower)
    } else if upper - x <= margin {
        Some(Bound::Upper)
    } else {
        None
    }
}

/// A parameter's value at a point, for records and summaries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Real(f64),
    Ratio(u32, u32),
}

impl Value {
    /// CSV and text form; reals print so that they parse back to the same bits.
    pub fn text(&self) -> String {
        match self {
            Value::Real(x) => format!("{x:?}"),
            Value::Ratio(p, q) => format!("{p}/{q}"),
        }
    }

    pub fn json(&self) -> serde_json::Value {
        match self {
            Value::Real(x) => serde_json::json!(x),
            Value::Ratio(p, q) => serde_json::json!([p, q]),
        }
    }
}

/// The search space over a base scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct Space {
    pub dimensions: Vec<Dimension>,
}

impl Space {
    pub fn lower(&self) -> Vec<f64> {
        self.dimensions.iter().map(|d| d.bounds().0).collect()
    }

    pub fn upper(&self) -> Vec<f64> {
        self.dimensions.iter().map(|d| d.bounds().1).collect()
    }

    pub fn names(&self) -> Vec<&'static str> {
        self.dimensions.iter().map(Dimension::name).collect()
    }

    /// The parameter values at a point.
    pub fn values(&self, x: &[f64]) -> Vec<Value> {
        self.dimensions
            .iter()
            .zip(x)
            .map(|(d, &xi)| match d {
                Dimension::Continuous { .. } => Value::Real(xi),
                Dimension::Discrete { choices, .. } => {
                    let (p, q) = Dimension::choice(choices, xi);
                    Value::Ratio(p, q)
                }
            })
            .collect()
    }

    /// The base scenario with the point's gains.
    pub fn apply(&self, base: &Scenario, x: &[f64]) -> Scenario {
        let mut s = base.clone();
        for (d, &xi) in self.dimensions.iter().zip(x) {
            match d {
                Dimension::Continuous { gain, .. } => {
                    gain.set(&mut s, xi);
                }
                Dimension::Discrete { exponent, choices } => {
                    exponent.set(&mut s, Dimension::choice(choices, xi));
                }
            }
        }
        s
    }

    /// The continuous parameters of a point that are on (or within
    /// `fraction` of the range of) a bound, in the order of the space.
    /// Exponent pairs are choices from a list, so they have no bound to widen.
    pub fn on_bounds(&self, x: &[f64], fraction: f64) -> Vec<OnBound> {
        self.dimensions
            .iter()
            .zip(x)
            .filter_map(|(d, &xi)| match d {
                Dimension::Continuous { gain, lower, upper } => {
                    bound_reached(xi, *lower, *upper, fraction).map(|bound| OnBound {
                        parameter: gain.name(),
                        bound,
                        value: xi,
                        limit: match bound {
                            Bound::Lower => *lower,
                            Bound::Upper => *upper,
                        },
                    })
                }
                Dimension::Discrete { .. } => None,
            })
            .collect()
    }

    /// The point of the scenario's own gains, and whether it lies inside the
    /// space (a gain outside its bounds is clamped; an exponent pair not
    /// listed becomes the first listed pair).
    pub fn point_of(&self, s: &Scenario) -> (Vec<f64>, bool) {
        let mut inside = true;
        let x = self
            .dimensions
            .iter()
            .map(|d| match d {
                Dimension::Continuous { gain, lower, upper } => {
                    let v = gain.get(s).unwrap_or(*lower);
                    if !(*lower..=*upper).contains(&v) {
                        inside = false;
                    }
                    v.clamp(*lower, *upper)
                }
                Dimension::Discrete { exponent, choices } => {
                    let current = exponent.get(s);
                    match choices.iter().position(|c| Some(*c) == current) {
                        Some(i) => i as f64 + 0.5,
                        None => {
                            inside = false;
                            0.5
                        }
                    }
                }
            })
            .collect();
        (x, inside)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_on_or_within_the_margin_of_a_bound_is_reported() {
        // (x, lower, upper, fraction, expected)
        let table = [
            (1.0, 1.0, 15.0, 0.01, Some(Bound::Lower)),
            (20.0, 1.0, 20.0, 0.01, Some(Bound::Upper)),
            (1.14, 1.0, 15.0, 0.01, Some(Bound::Lower)),
            (1.15, 1.0, 15.0, 0.01, None),
            (19.82, 1.0, 20.0, 0.01, Some(Bound::Upper)),
            (19.8, 1.0, 20.0, 0.01, None),
            (8.0, 1.0, 15.0, 0.01, None),
            (-5.0, -10.0, 0.0, 0.01, None),
            (-0.05, -10.0, 0.0, 0.01, Some(Bound::Upper)),
            // Exactly on the bound counts even with no margin.
            (1.0, 1.0, 2.0, 0.0, Some(Bound::Lower)),
            (2.0, 1.0, 2.0, 0.0, Some(Bound::Upper)),
            (1.5, 1.0, 2.0, 0.0, None),
            // A margin wider than half the range: the lower bound wins.
            (1.5, 1.0, 2.0, 0.6, Some(Bound::Lower)),
        ];
        for (x, lower, upper, fraction, expected) in table {
            assert_eq!(
                bound_reached(x, lower, upper, fraction),
                expected,
                "{x} in [{lower}, {upper}] at {fraction}"
            );
        }
    }

    #[test]
    fn only_continuous_parameters_are_reported_in_the_order_of_the_space() {
        let space = Space {
            dimensions: vec![
                Dimension::Continuous {
                    gain: Gain::ObserverBeta0,
                    lower: 1.0,
                    upper: 15.0,
                },
                Dimension::Discrete {
                    exponent: Exponent::SurfaceP1Q1,
                    choices: vec![(3, 5), (5, 7)],
                },
                Dimension::Continuous {
                    gain: Gain::ObserverK,
                    lower: 1.0,
                    upper: 10.0,
                },
                Dimension::Continuous {
                    gain: Gain::SurfaceDelta,
                    lower: 1.0,
                    upper: 10.0,
                },
            ],
        };
        let found = space.on_bounds(&[1.0, 0.0, 5.0, 9.95], ON_BOUND_FRACTION);
        assert_eq!(
            found,
            vec![
                OnBound {
                    parameter: "observer.beta0",
                    bound: Bound::Lower,
                    value: 1.0,
                    limit: 1.0
                },
                OnBound {
                    parameter: "surface.delta",
                    bound: Bound::Upper,
                    value: 9.95,
                    limit: 10.0
                },
            ]
        );
        assert!(found[0].advice().contains("is on its lower bound"));
        assert!(found[0]
            .advice()
            .contains("lower that bound of tuning.parameters.\"observer.beta0\""));
        assert!(found[1]
            .advice()
            .contains("within 1 % of the range of its upper bound 10.0"));
        assert!(found[1].advice().contains("raise"));
        assert!(space
            .on_bounds(&[5.0, 2.0, 5.0, 5.0], ON_BOUND_FRACTION)
            .is_empty());
    }
}
