//! The rules of the `[tuning]` section, one function per part of it, each
//! returning its broken rules with the key to fix.

use nbeam_shared::config::ControllerKind;
use nbeam_shared::{Problem, Scenario};

use super::{Constraints, InertiaSpec, RobustConfig, TuningConfig, TuningFile};
use crate::space::{Exponent, Gain, EXPONENTS, GAINS};

impl TuningFile {
    /// Every broken rule of the `[tuning]` section, each naming its key.
    pub fn problems(&self) -> Vec<Problem> {
        let t = &self.tuning;
        let mut problems = t.swarm_problems();
        problems.extend(t.constraints.problems());
        problems.extend(search_space_problems(t, self.scenario.controller.kind));
        for (name, &bounds) in &t.parameters {
            problems.extend(parameter_problems(&self.scenario, name, bounds));
        }
        for (name, choices) in &t.discrete {
            problems.extend(discrete_problems(&self.scenario, name, choices));
        }
        if let Some(robust) = &t.robust {
            problems.extend(robust_problems(&self.scenario, robust));
        }
        problems
    }
}

/// The most noise seeds a robust cost may take.
const MAX_ROBUST_SEEDS: u32 = 10_000;

/// `[tuning.robust]`: a useful number of seeds and valid, distinct K1 values.
fn robust_problems(scenario: &Scenario, r: &RobustConfig) -> Vec<Problem> {
    let mut v = Problems::default();
    if !(1..=MAX_ROBUST_SEEDS).contains(&r.seeds) {
        v.push(
            "tuning.robust.seeds",
            format!(
                "must be between 1 and {MAX_ROBUST_SEEDS} noise seeds (got {})",
                r.seeds
            ),
        );
    } else if r.seeds > 1 && !has_noise(scenario) {
        v.push(
            "tuning.robust.seeds",
            format!(
                "is {}, but the scenario has no noise (plant.noise.measurement_std and process_std are 0), so every seed runs the same trial; set seeds = 1 (or leave it out), or give the noise in [plant.noise]",
                r.seeds
            ),
        );
    }
    if let Some(values) = &r.k1 {
        v.0.extend(k1_problems(scenario, values));
    }
    v.0
}

fn has_noise(scenario: &Scenario) -> bool {
    let n = &scenario.plant.noise;
    n.measurement_std != 0.0 || n.process_std.iter().any(|&s| s != 0.0)
}

/// Each plant K1 must be a stiffness the scenario accepts, listed once.
fn k1_problems(scenario: &Scenario, values: &[f64]) -> Vec<Problem> {
    let mut v = Problems::default();
    if values.is_empty() {
        v.push(
            "tuning.robust.k1",
            "lists no value; give the plant K1 values to cost, e.g. [94.8, 97.4, 100.0], or leave it out to keep the model's K1".to_string(),
        );
    }
    for (i, &k1) in values.iter().enumerate() {
        let key = format!("tuning.robust.k1[{i}]");
        if !k1.is_finite() {
            v.push(&key, format!("must be a finite number (got {k1})"));
        } else if values[..i].contains(&k1) {
            v.push(&key, format!("{k1} is listed twice; remove the repeat"));
        } else {
            let case = crate::robust::Case {
                noise_seed: scenario.plant.noise.seed,
                k1: Some(k1),
            };
            for p in crate::robust::expand(scenario, &case).validate() {
                v.push(
                    &key,
                    format!("K1 = {k1} makes {} invalid: {}", p.key, p.rule),
                );
            }
        }
    }
    v.0
}

impl TuningConfig {
    /// The swarm's size, length and coefficients.
    fn swarm_problems(&self) -> Vec<Problem> {
        let mut v = Problems::default();
        if !(1..=100_000).contains(&self.particles) {
            v.push(
                "tuning.particles",
                format!("must be between 1 and 100000 (got {})", self.particles),
            );
        }
        if !(1..=1_000_000).contains(&self.generations) {
            v.push(
                "tuning.generations",
                format!(
                    "must be between 1 and 1000000, the initial swarm included (got {})",
                    self.generations
                ),
            );
        }
        v.0.extend(self.inertia.problems());
        v.non_negative("tuning.c1", self.c1);
        v.non_negative("tuning.c2", self.c2);
        let f = self.vmax_fraction;
        if !(f.is_finite() && f > 0.0 && f <= 1.0) {
            v.push(
                "tuning.vmax_fraction",
                format!(
                    "must be in (0, 1], the speed limit per generation as a fraction of each range (got {f})"
                ),
            );
        }
        if self.stall_generations == Some(0) {
            v.push(
                "tuning.stall_generations",
                "must be at least 1, or left out to run every generation".to_string(),
            );
        }
        v.0
    }
}

impl InertiaSpec {
    fn problems(&self) -> Vec<Problem> {
        let mut v = Problems::default();
        match *self {
            InertiaSpec::Constant(w) => v.non_negative("tuning.inertia", w),
            InertiaSpec::Linear(l) => {
                v.non_negative("tuning.inertia.start", l.start);
                v.non_negative("tuning.inertia.end", l.end);
            }
        }
        v.0
    }
}

impl Constraints {
    fn problems(&self) -> Vec<Problem> {
        let mut v = Problems::default();
        if let Some(limit) = self.uc_inf_max {
            if !(limit.is_finite() && limit > 0.0) {
                v.push(
                    "tuning.constraints.uc_inf_max",
                    format!("must be a finite number greater than 0 (got {limit})"),
                );
            }
        }
        if self.uc_inf_max.is_some() && self.uc_inf_max_from_scenario {
            v.push(
                "tuning.constraints.uc_inf_max_from_scenario",
                "contradicts tuning.constraints.uc_inf_max: give a limit or take the scenario's, not both".to_string(),
            );
        }
        let p = self.deadline_miss_penalty;
        if !(p.is_finite() && p >= 0.0) {
            v.push(
                "tuning.constraints.deadline_miss_penalty",
                format!("must be a finite number, 0 or more (got {p})"),
            );
        }
        v.0
    }
}

/// A search needs at least one gain or exponent pair.
fn search_space_problems(t: &TuningConfig, kind: ControllerKind) -> Vec<Problem> {
    if !(t.parameters.is_empty() && t.discrete.is_empty()) {
        return Vec::new();
    }
    let example = GAINS
        .iter()
        .find(|g| g.applies_to(kind))
        .map_or("observer.k", |g| g.name());
    vec![problem(
        "tuning.parameters",
        format!(
            "names no gain to search; add e.g. \"{example}\" = [lower, upper] (gains of controller.kind = \"{}\": {})",
            kind.as_str(),
            gain_names(kind)
        ),
    )]
}

/// One `[tuning.parameters]` entry: a gain of the scenario's controller,
/// with finite, ordered bounds that both pass the scenario's own rules.
fn parameter_problems(scenario: &Scenario, name: &str, [lower, upper]: [f64; 2]) -> Vec<Problem> {
    let key = format!("tuning.parameters.\"{name}\"");
    let gain = tunable_gain(name, scenario.controller.kind)
        .and_then(|gain| ordered_bounds(lower, upper).map(|()| gain));
    match gain {
        Err(rule) => vec![problem(&key, rule)],
        Ok(gain) => scenario_rules_at_bounds(scenario, gain, lower, upper)
            .into_iter()
            .map(|rule| problem(&key, rule))
            .collect(),
    }
}

fn tunable_gain(name: &str, kind: ControllerKind) -> Result<Gain, String> {
    let Some(gain) = Gain::from_name(name) else {
        return Err(if Exponent::from_name(name).is_some() {
            format!("is an exponent pair; list its choices under [tuning.discrete] as \"{name}\" = [[p, q], ...]")
        } else {
            format!(
                "is not a tunable gain; for controller.kind = \"{}\" use one of: {}",
                kind.as_str(),
                gain_names(kind)
            )
        });
    };
    if !gain.applies_to(kind) {
        return Err(format!(
            "is not a gain of controller.kind = \"{}\"; use one of: {}",
            kind.as_str(),
            gain_names(kind)
        ));
    }
    Ok(gain)
}

fn ordered_bounds(lower: f64, upper: f64) -> Result<(), String> {
    if !(lower.is_finite() && upper.is_finite()) {
        return Err(format!(
            "bounds must be finite numbers (got [{lower}, {upper}])"
        ));
    }
    if lower >= upper {
        return Err(format!(
            "the lower bound must be less than the upper bound (got [{lower}, {upper}])"
        ));
    }
    Ok(())
}

/// The scenario's own rules decide what a gain may be; both ends of the
/// range must pass them (every rule on a gain is an interval).
fn scenario_rules_at_bounds(
    scenario: &Scenario,
    gain: Gain,
    lower: f64,
    upper: f64,
) -> Vec<String> {
    let scenario_key = gain.scenario_key();
    let mut rules = Vec::new();
    for (end, value) in [("lower", lower), ("upper", upper)] {
        let mut s = scenario.clone();
        gain.set(&mut s, value);
        rules.extend(
            s.validate()
                .into_iter()
                .filter(|p| p.key == scenario_key)
                .map(|p| format!("{end} bound {value} is not a valid {}: {}", p.key, p.rule)),
        );
    }
    rules
}

/// One `[tuning.discrete]` entry: an exponent pair of the scenario's
/// controller, with distinct choices that each pass the scenario's rules.
fn discrete_problems(scenario: &Scenario, name: &str, choices: &[[u32; 2]]) -> Vec<Problem> {
    let key = format!("tuning.discrete.\"{name}\"");
    let exponent = match tunable_exponent(name, scenario.controller.kind) {
        Ok(exponent) => exponent,
        Err(rule) => return vec![problem(&key, rule)],
    };
    let mut v = Problems::default();
    if choices.is_empty() {
        v.push(
            &key,
            "lists no choice; give at least one [p, q] pair".to_string(),
        );
    }
    for (i, &[p, q]) in choices.iter().enumerate() {
        let at = format!("{key}[{i}]");
        if choices[..i].contains(&[p, q]) {
            v.push(&at, format!("{p}/{q} is listed twice; remove the repeat"));
            continue;
        }
        for rule in scenario_rules_at_choice(scenario, exponent, (p, q)) {
            v.push(&at, rule);
        }
    }
    v.0
}

fn tunable_exponent(name: &str, kind: ControllerKind) -> Result<Exponent, String> {
    let Some(exponent) = Exponent::from_name(name) else {
        return Err(format!(
            "is not a tunable exponent pair; use one of: {}",
            EXPONENTS.map(|e| e.name()).join(", ")
        ));
    };
    if !exponent.applies_to(kind) {
        return Err(format!(
            "controller.kind = \"{}\" has no such exponents",
            kind.as_str()
        ));
    }
    Ok(exponent)
}

fn scenario_rules_at_choice(
    scenario: &Scenario,
    exponent: Exponent,
    (p, q): (u32, u32),
) -> Vec<String> {
    let mut s = scenario.clone();
    exponent.set(&mut s, (p, q));
    let keys = exponent.scenario_keys();
    s.validate()
        .into_iter()
        .filter(|prob| keys.contains(&prob.key.as_str()))
        .map(|prob| format!("{p}/{q} breaks {}: {}", prob.key, prob.rule))
        .collect()
}

fn gain_names(kind: ControllerKind) -> String {
    GAINS
        .iter()
        .filter(|g| g.applies_to(kind))
        .map(|g| g.name())
        .collect::<Vec<_>>()
        .join(", ")
}

fn problem(key: &str, rule: String) -> Problem {
    Problem {
        key: key.to_string(),
        rule,
    }
}

#[derive(Default)]
struct Problems(Vec<Problem>);

impl Problems {
    fn push(&mut self, key: &str, rule: String) {
        self.0.push(problem(key, rule));
    }

    fn non_negative(&mut self, key: &str, x: f64) {
        if !(x.is_finite() && x >= 0.0) {
            self.push(
                key,
                format!("must be a finite number, not negative (got {x})"),
            );
        }
    }
}
