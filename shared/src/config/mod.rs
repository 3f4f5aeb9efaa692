//! The scenario file: one TOML document describing the plant, the estimator,
//! the controller, timing and metrics. Parsing is strict (unknown keys are
//! errors) and [`Scenario::validate`] reports every broken rule at once, each
//! naming its key path.

mod deployment;
mod error;
mod hosts;
mod science;
mod settings;
mod validate;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use deployment::*;
pub use error::{ConfigError, Problem};
pub use hosts::{check_endpoint, Emulation, HostConfig, Placement, ENDPOINT_PROTOCOLS};
pub use science::*;
pub use settings::{default_wait, profile_priority, RestartRule, RoleSettings};
pub use validate::Validator;

/// A scenario as written in a TOML file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short identifier, used in run directory names and summaries.
    pub name: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    pub timing: Timing,
    #[serde(default)]
    pub model: ModelConfig,
    pub plant: PlantConfig,
    pub estimator: EstimatorConfig,
    pub controller: ControllerConfig,
    #[serde(default)]
    pub metrics: MetricsConfig,
    #[serde(default)]
    pub pipeline: PipelineConfig,
    #[serde(default)]
    pub processes: ProcessesConfig,
    /// The hosts the run spans (`[hosts.<name>]`); empty: one host.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub hosts: std::collections::BTreeMap<String, HostConfig>,
}

impl Scenario {
    /// Parse and validate a scenario. `origin` names the source in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ConfigError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let problems = scenario.validate();
        if problems.is_empty() {
            Ok(scenario)
        } else {
            Err(ConfigError::Invalid {
                origin: origin.to_string(),
                problems,
            })
        }
    }

    /// Read, parse and validate a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        Scenario::from_toml_str(&text, &path.display().to_string())
    }

    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("a validated scenario always serialises")
    }
}

#[cfg(test)]
mod tests;
