//! The tuning file: a scenario plus a `[tuning]` section.
//!
//! `Scenario` rejects unknown keys, so the `[tuning]` section is taken out
//! before the rest of the document is parsed as a scenario. The lines of the
//! `[tuning]` tables are blanked rather than deleted, so that the scenario's
//! own error messages still point at the right line of the user's file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use nbeam_shared::config::ConfigError;
use nbeam_shared::{Problem, Scenario};

use crate::pso::Inertia;

mod strip;
mod validate;

use strip::blank_tuning;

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
    /// The cost over several noise draws and plant stiffnesses.
    #[serde(default)]
    pub robust: Option<RobustConfig>,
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
    /// Real-time trials: more deadline misses than this break a constraint.
    #[serde(default)]
    pub max_deadline_misses: Option<u64>,
    /// Real-time trials: cost added per deadline miss.
    #[serde(default)]
    pub deadline_miss_penalty: f64,
}

/// `[tuning.robust]`: each candidate is costed on every case of
/// (noise seeds × plant K1 values), and its cost is the worst or the mean.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobustConfig {
    /// Noise seeds `plant.noise.seed`, `seed + 1`, ..., `seed + seeds - 1`.
    #[serde(default = "default_robust_seeds")]
    pub seeds: u32,
    /// The plant's true `K1` values; left out, the model's own K1 only.
    #[serde(default)]
    pub k1: Option<Vec<f64>>,
    #[serde(default)]
    pub aggregate: Aggregate,
}

fn default_robust_seeds() -> u32 {
    1
}

/// How the costs of a candidate's cases make its cost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    /// The largest case cost.
    #[default]
    Worst,
    /// The mean case cost, for a candidate that every case runs feasibly.
    Mean,
}

impl Aggregate {
    pub fn as_str(&self) -> &'static str {
        match self {
            Aggregate::Worst => "worst",
            Aggregate::Mean => "mean",
        }
    }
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
    #[error("{origin}: invalid [tuning] section:\n{}", Problem::list(problems))]
    Invalid {
        origin: String,
        problems: Vec<Problem>,
    },
}

impl LoadError {
    fn parse(origin: &str, message: impl Into<String>) -> LoadError {
        LoadError::Parse {
            origin: origin.to_string(),
            message: message.into(),
        }
    }
}

/// A parsed tuning file; [`TuningFile::plan`](crate::plan) validates it.
#[derive(Clone, Debug, PartialEq)]
pub struct TuningFile {
    pub origin: String,
    pub scenario: Scenario,
    pub tuning: TuningConfig,
}

#[derive(Deserialize)]
struct Document {
    tuning: Option<TuningConfig>,
    #[serde(flatten)]
    _rest: toml::Table,
}

impl TuningFile {
    /// Parse a tuning file's text; `origin` names it in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<TuningFile, LoadError> {
        let parse_error = |e: toml::de::Error| LoadError::parse(origin, e.to_string().trim_end());
        let doc: Document = toml::from_str(text).map_err(parse_error)?;
        let tuning = doc.tuning.ok_or_else(|| LoadError::NoTuning {
            origin: origin.to_string(),
        })?;
        let mut rest: toml::Table = toml::from_str(text).map_err(parse_error)?;
        rest.remove("tuning");
        Ok(TuningFile {
            origin: origin.to_string(),
            scenario: scenario_without_tuning(text, rest, origin)?,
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
}

/// The scenario of a tuning file's text, `rest` being its document without
/// the `[tuning]` section.
fn scenario_without_tuning(
    text: &str,
    rest: toml::Table,
    origin: &str,
) -> Result<Scenario, LoadError> {
    let blanked = blank_tuning(text);
    if toml::from_str::<toml::Table>(&blanked).is_ok_and(|t| t == rest) {
        return Ok(Scenario::from_toml_str(&blanked, origin)?);
    }
    // An unusual layout of [tuning] (say, a dotted key between other
    // tables) defeats the line blanking; the re-serialised document is
    // the same scenario, only its line numbers differ from the file's.
    let text = toml::to_string(&rest).map_err(|e| LoadError::parse(origin, e.to_string()))?;
    Ok(Scenario::from_toml_str(
        &text,
        &format!("{origin} (without [tuning])"),
    )?)
}
