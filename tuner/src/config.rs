//! The tuning file: a scenario plus a `[tuning]` section.
//!
//! `Scenario` rejects unknown keys, so the `[tuning]` section is taken out
//! before the rest of the document is parsed as a scenario. The lines of the
//! `[tuning]` tables are blanked rather than deleted, so that the scenario's
//! own error messages still point at the right line of the user's file.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use nbeam_shared::config::{ConfigError, ControllerKind};
use nbeam_shared::{Problem, Scenario};

use crate::pso::{Inertia, Settings};
use crate::space::{Dimension, Exponent, Gain, Space, EXPONENTS, GAINS};

/// The `[tuning]` section as written.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TuningConfig {
    #[serde(default = "default_particles")]
    pub particles: u32,
    /// Generations, the initial swarm included.
    #[serde(default = "default_generations")]
    pub generations: u32,
    #[serde(default = "default_seed")]
    pub seed: u64,
    #[serde(default)]
    pub inertia: InertiaSpec,
    #[serde(default = "default_c")]
    pub c1: f64,
    #[serde(default = "default_c")]
    pub c2: f64,
    /// `V_max` of each dimension as a fraction of its range.
    #[serde(default = "default_vmax_fraction")]
    pub vmax_fraction: f64,
    #[serde(default)]
    pub stall_generations: Option<u32>,
    /// Particle 0 starts at the scenario's own gains.
    #[serde(default = "default_true")]
    pub include_scenario: bool,
    /// Continuous gains and their bounds `[lower, upper]`.
    #[serde(default)]
    pub parameters: BTreeMap<String, [f64; 2]>,
    /// Exponent pairs `p/q` and the `[p, q]` choices to search.
    #[serde(default)]
    pub discrete: BTreeMap<String, Vec<[u32; 2]>>,
    #[serde(default)]
    pub constraints: Constraints,
}

fn default_particles() -> u32 {
    20
}
fn default_generations() -> u32 {
    30
}
fn default_seed() -> u64 {
    1
}
fn default_c() -> f64 {
    1.5
}
fn default_vmax_fraction() -> f64 {
    0.2
}
fn default_true() -> bool {
    true
}

/// `inertia = 0.7` or `inertia = { start = 0.9, end = 0.4 }`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(
    untagged,
    expecting = "a number (constant inertia) or a table { start = .., end = .. } (linear schedule)"
)]
pub enum InertiaSpec {
    Constant(f64),
    Linear(LinearInertia),
}

#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearInertia {
    pub start: f64,
    pub end: f64,
}

impl Default for InertiaSpec {
    fn default() -> Self {
        InertiaSpec::Linear(LinearInertia {
            start: 0.9,
            end: 0.4,
        })
    }
}

impl InertiaSpec {
    pub fn to_inertia(self) -> Inertia {
        match self {
            InertiaSpec::Constant(w) => Inertia::Constant(w),
            InertiaSpec::Linear(l) => Inertia::Linear {
                start: l.start,
                end: l.end,
            },
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraints {
    /// Upper limit on `‖u_c‖∞`, the largest requested command.
    #[serde(default)]
    pub uc_inf_max: Option<f64>,
    /// The limit on `‖u_c‖∞` is what the scenario's own gains need (measured
    /// by the baseline trial), so a faster stabilisation is never bought with
    /// a larger command.
    #[serde(default)]
    pub uc_inf_max_from_scenario: bool,
}

/// Why a tuning file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("cannot read tuning file {path} (give a scenario file with a [tuning] section, or no file for the embedded example)")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: no [tuning] section; add one with [tuning.parameters] naming the gains to search (see configs/tune-7.1-tsmc.toml)")]
    NoTuning { origin: String },
    #[error(transparent)]
    Scenario(#[from] ConfigError),
    #[error("{origin}: invalid [tuning] section:\n{}", list(problems))]
    Invalid {
        origin: String,
        problems: Vec<Problem>,
    },
}

fn list(problems: &[Problem]) -> String {
    problems
        .iter()
        .map(|p| format!("  - {p}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A parsed tuning file; [`TuningFile::plan`] validates it.
#[derive(Clone, Debug, PartialEq)]
pub struct TuningFile {
    pub origin: String,
    pub scenario: Scenario,
    pub tuning: TuningConfig,
}

/// A validated tuning: what the swarm searches and how.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub settings: Settings,
    pub space: Space,
    pub constraints: Constraints,
    pub include_scenario: bool,
}

#[derive(Deserialize)]
struct Document {
    tuning: Option<TuningConfig>,
    #[serde(flatten)]
    _rest: toml::Table,
}

/// Whether a table header line opens one of the `[tuning]` tables.
fn header_name(line: &str) -> Option<String> {
    let t = line.trim_start();
    if !t.starts_with('[') {
        return None;
    }
    let inner = t.trim_start_matches('[');
    let end = inner.find(']')?;
    Some(inner[..end].trim().trim_matches('"').to_string())
}

fn is_tuning_key(key: &str) -> bool {
    key == "tuning" || key.starts_with("tuning.") || key.starts_with("tuning ")
}

/// The text with the `[tuning]` tables' lines blanked (line numbers kept).
fn blank_tuning(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_tuning = false;
    let mut before_any_header = true;
    for line in text.split_inclusive('\n') {
        let newline = if line.ends_with("\r\n") {
            "\r\n"
        } else if line.ends_with('\n') {
            "\n"
        } else {
            ""
        };
        if let Some(name) = header_name(line) {
            before_any_header = false;
            in_tuning = is_tuning_key(&name);
        }
        let top_level_tuning_key = before_any_header && {
            let t = line.trim_start();
            is_tuning_key(t.split('=').next().unwrap_or("").trim())
        };
        if in_tuning || top_level_tuning_key {
            out.push_str(newline);
        } else {
            out.push_str(line);
        }
    }
    out
}

impl TuningFile {
    /// Parse a tuning file's text; `origin` names it in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<TuningFile, LoadError> {
        let parse_error = |e: toml::de::Error| LoadError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        };
        let doc: Document = toml::from_str(text).map_err(parse_error)?;
        let tuning = doc.tuning.ok_or_else(|| LoadError::NoTuning {
            origin: origin.to_string(),
        })?;
        let mut rest: toml::Table = toml::from_str(text).map_err(parse_error)?;
        rest.remove("tuning");
        let blanked = blank_tuning(text);
        let same = toml::from_str::<toml::Table>(&blanked).is_ok_and(|t| t == rest);
        let scenario = if same {
            Scenario::from_toml_str(&blanked, origin)?
        } else {
            // An unusual layout of [tuning] (say, a dotted key between other
            // tables) defeats the line blanking; the re-serialised document is
            // the same scenario, only its line numbers differ from the file's.
            let text = toml::to_string(&rest).map_err(|e| LoadError::Parse {
                origin: origin.to_string(),
                message: e.to_string(),
            })?;
            Scenario::from_toml_str(&text, &format!("{origin} (without [tuning])"))?
        };
        Ok(TuningFile {
            origin: origin.to_string(),
            scenario,
            tuning,
        })
    }

    pub fn load(path: &Path) -> Result<TuningFile, LoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        TuningFile::from_toml_str(&text, &path.display().to_string())
    }

    /// Validate the tuning against the scenario, reporting every problem.
    pub fn plan(&self) -> Result<Plan, LoadError> {
        let problems = self.problems();
        if !problems.is_empty() {
            return Err(LoadError::Invalid {
                origin: self.origin.clone(),
                problems,
            });
        }
        let t = &self.tuning;
        let mut dimensions: Vec<Dimension> = Vec::new();
        for (name, [lower, upper]) in &t.parameters {
            if let Some(gain) = Gain::from_name(name) {
                dimensions.push(Dimension::Continuous {
                    gain,
                    lower: *lower,
                    upper: *upper,
                });
            }
        }
        for (name, choices) in &t.discrete {
            if let Some(exponent) = Exponent::from_name(name) {
                dimensions.push(Dimension::Discrete {
                    exponent,
                    choices: choices.iter().map(|[p, q]| (*p, *q)).collect(),
                });
            }
        }
        Ok(Plan {
            settings: Settings {
                particles: t.particles as usize,
                generations: t.generations,
                inertia: t.inertia.to_inertia(),
                c1: t.c1,
                c2: t.c2,
                vmax_fraction: t.vmax_fraction,
                stall_generations: t.stall_generations,
                seed: t.seed,
            },
            space: Space { dimensions },
            constraints: t.constraints,
            include_scenario: t.include_scenario,
        })
    }

    /// Every broken rule of the `[tuning]` section, each naming its key.
    pub fn problems(&self) -> Vec<Problem> {
        let t = &self.tuning;
        let kind = self.scenario.controller.kind;
        let mut v = Problems::default();
        if !(1..=100_000).contains(&t.particles) {
            v.push(
                "tuning.particles",
                format!("must be between 1 and 100000 (got {})", t.particles),
            );
        }
        if !(1..=1_000_000).contains(&t.generations) {
            v.push(
                "tuning.generations",
                format!(
                    "must be between 1 and 1000000, the initial swarm included (got {})",
                    t.generations
                ),
            );
        }
        match t.inertia {
            InertiaSpec::Constant(w) => v.non_negative("tuning.inertia", w),
            InertiaSpec::Linear(l) => {
                v.non_negative("tuning.inertia.start", l.start);
                v.non_negative("tuning.inertia.end", l.end);
            }
        }
        v.non_negative("tuning.c1", t.c1);
        v.non_negative("tuning.c2", t.c2);
        if !(t.vmax_fraction.is_finite() && t.vmax_fraction > 0.0 && t.vmax_fraction <= 1.0) {
            v.push(
                "tuning.vmax_fraction",
                format!(
                    "must be in (0, 1], the speed limit per generation as a fraction of each range (got {})",
                    t.vmax_fraction
                ),
            );
        }
        if t.stall_generations == Some(0) {
            v.push(
                "tuning.stall_generations",
                "must be at least 1, or left out to run every generation".to_string(),
            );
        }
        if let Some(limit) = t.constraints.uc_inf_max {
            if !(limit.is_finite() && limit > 0.0) {
                v.push(
                    "tuning.constraints.uc_inf_max",
                    format!("must be a finite number greater than 0 (got {limit})"),
                );
            }
        }
        if t.constraints.uc_inf_max.is_some() && t.constraints.uc_inf_max_from_scenario {
            v.push(
                "tuning.constraints.uc_inf_max_from_scenario",
                "contradicts tuning.constraints.uc_inf_max: give a limit or take the scenario's, not both".to_string(),
            );
        }
        if t.parameters.is_empty() && t.discrete.is_empty() {
            v.push(
                "tuning.parameters",
                format!(
                    "names no gain to search; add e.g. \"{}\" = [lower, upper] (gains of controller.kind = \"{}\": {})",
                    GAINS.iter().find(|g| g.applies_to(kind)).map_or("observer.k", |g| g.name()),
                    kind.as_str(),
                    gain_names(kind)
                ),
            );
        }
        for (name, &[lower, upper]) in &t.parameters {
            let key = format!("tuning.parameters.\"{name}\"");
            let Some(gain) = Gain::from_name(name) else {
                let hint = if Exponent::from_name(name).is_some() {
                    format!("is an exponent pair; list its choices under [tuning.discrete] as \"{name}\" = [[p, q], ...]")
                } else {
                    format!(
                        "is not a tunable gain; for controller.kind = \"{}\" use one of: {}",
                        kind.as_str(),
                        gain_names(kind)
                    )
                };
                v.push(&key, hint);
                continue;
            };
            if !gain.applies_to(kind) {
                v.push(
                    &key,
                    format!(
                        "is not a gain of controller.kind = \"{}\"; use one of: {}",
                        kind.as_str(),
                        gain_names(kind)
                    ),
                );
                continue;
            }
            let finite = lower.is_finite() && upper.is_finite();
            if !finite {
                v.push(
                    &key,
                    format!("bounds must be finite numbers (got [{lower}, {upper}])"),
                );
                continue;
            }
            if lower >= upper {
                v.push(
                    &key,
                    format!("the lower bound must be less than the upper bound (got [{lower}, {upper}])"),
                );
                continue;
            }
            // The scenario's own rules decide what a gain may be; both ends of
            // the range must pass them (every rule on a gain is an interval).
            for (end, value) in [("lower", lower), ("upper", upper)] {
                let mut s = self.scenario.clone();
                gain.set(&mut s, value);
                let scenario_key = gain.scenario_key();
                for p in s.validate().into_iter().filter(|p| p.key == scenario_key) {
                    v.push(
                        &key,
                        format!("{end} bound {value} is not a valid {}: {}", p.key, p.rule),
                    );
                }
            }
        }
        for (name, choices) in &t.discrete {
            let key = format!("tuning.discrete.\"{name}\"");
            let Some(exponent) = Exponent::from_name(name) else {
                v.push(
                    &key,
                    format!(
                        "is not a tunable exponent pair; use one of: {}",
                        EXPONENTS.map(|e| e.name()).join(", ")
                    ),
                );
                continue;
            };
            if !exponent.applies_to(kind) {
                v.push(
                    &key,
                    format!(
                        "controller.kind = \"{}\" has no such exponents",
                        kind.as_str()
                    ),
                );
                continue;
            }
            if choices.is_empty() {
                v.push(
                    &key,
                    "lists no choice; give at least one [p, q] pair".to_string(),
                );
            }
            for (i, &[p, q]) in choices.iter().enumerate() {
                if choices[..i].contains(&[p, q]) {
                    v.push(
                        &format!("{key}[{i}]"),
                        format!("{p}/{q} is listed twice; remove the repeat"),
                    );
                    continue;
                }
                let mut s = self.scenario.clone();
                exponent.set(&mut s, (p, q));
                let keys = exponent.scenario_keys();
                for prob in s
                    .validate()
                    .into_iter()
                    .filter(|prob| keys.contains(&prob.key.as_str()))
                {
                    v.push(
                        &format!("{key}[{i}]"),
                        format!("{p}/{q} breaks {}: {}", prob.key, prob.rule),
                    );
                }
            }
        }
        v.0
    }
}

fn gain_names(kind: ControllerKind) -> String {
    GAINS
        .iter()
        .filter(|g| g.applies_to(kind))
        .map(|g| g.name())
        .collect::<Vec<_>>()
        .join(", ")
}

#[derive(Default)]
struct Problems(Vec<Problem>);

impl Problems {
    fn push(&mut self, key: &str, rule: String) {
        self.0.push(Problem {
            key: key.to_string(),
            rule,
        });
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

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.settings;
        write!(
            f,
            "{} particles x {} generations, seed {}, inertia {:?}, c1 {}, c2 {}, vmax {} of each range",
            s.particles, s.generations, s.seed, s.inertia, s.c1, s.c2, s.vmax_fraction
        )?;
        for d in &self.space.dimensions {
            match d {
                Dimension::Continuous { gain, lower, upper } => {
                    write!(f, "; {} in [{lower}, {upper}]", gain.name())?
                }
                Dimension::Discrete { exponent, choices } => write!(
                    f,
                    "; {} in {{{}}}",
                    exponent.name(),
                    choices
                        .iter()
                        .map(|(p, q)| format!("{p}/{q}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blanking_keeps_every_other_line_in_place() {
        let text = "a = 1\n[tuning]\nseed = 2\n[tuning.parameters]\nx = [1, 2]\n[b]\nc = 3\n[[d]]\ne = 4\n";
        let blanked = blank_tuning(text);
        assert_eq!(blanked, "a = 1\n\n\n\n\n[b]\nc = 3\n[[d]]\ne = 4\n");
        assert_eq!(blank_tuning("tuning.seed = 1\nx = 2\n"), "\nx = 2\n");
        // A table merely named like it is kept.
        assert_eq!(blank_tuning("[tunings]\nx = 1\n"), "[tunings]\nx = 1\n");
    }
}
