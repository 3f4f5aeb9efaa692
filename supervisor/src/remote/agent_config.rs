//! The agent's own file: where it listens, whom it accepts, and which
//! programs it runs. Nothing a leader sends changes any of it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use nbeam_shared::config::{check_endpoint, Problem};
use nbeam_shared::{ConfigError, Role};

/// `agent.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentConfig {
    /// This host's name, as the scenarios' `[hosts.<name>]` call it.
    pub host: String,
    /// Zenoh endpoints to listen on (`tcp/ADDRESS:PORT`); the only ones.
    pub listen: Vec<String>,
    /// Parent of the rig's run directories.
    #[serde(default = "default_runs")]
    pub runs: PathBuf,
    /// `user:password` lines; with it, a leader without credentials is
    /// refused by the link itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dictionary_file: Option<PathBuf>,
    /// Milliseconds of silence after which a leader is declared gone.
    #[serde(default = "default_lease_ms")]
    pub lease_ms: u64,
    /// The plant's real-time profile for the agent itself (SCHED_FIFO 50,
    /// locked memory, a 0 µs wake-up latency request, 1 µs timer slack),
    /// applied before its Zenoh session starts so that every link thread
    /// inherits it: a rig runs one loop, and its link is on that loop's
    /// path. Default `auto`: on as root.
    #[serde(default)]
    pub rt_profile: nbeam_shared::config::RtProfile,
    /// The roles this agent runs, each with its own command line.
    pub roles: BTreeMap<String, AgentRole>,
}

/// One role the agent may run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentRole {
    /// Program and arguments (the node arguments are appended); absent:
    /// this executable's own `node <role>`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
}

fn default_runs() -> PathBuf {
    PathBuf::from("runs")
}

fn default_lease_ms() -> u64 {
    nbeam_link::session::DEFAULT_LEASE.as_millis() as u64
}

/// Roles an agent may run: the plant only (the rig's side of the loop).
pub const AGENT_ROLES: [Role; 1] = [Role::Plant];

impl AgentConfig {
    pub fn load(path: &Path) -> Result<AgentConfig, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Parse {
            origin: origin.clone(),
            message: format!("cannot read it: {e}"),
        })?;
        AgentConfig::from_toml_str(&text, &origin)
    }

    pub fn from_toml_str(text: &str, origin: &str) -> Result<AgentConfig, ConfigError> {
        let c: AgentConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let problems = c.validate();
        if problems.is_empty() {
            Ok(c)
        } else {
            Err(ConfigError::Invalid {
                origin: origin.to_string(),
                problems,
            })
        }
    }

    pub fn validate(&self) -> Vec<Problem> {
        let mut p = Vec::new();
        let mut problem = |key: &str, rule: String| {
            p.push(Problem {
                key: key.to_string(),
                rule,
            })
        };
        let name_ok = !self.host.is_empty()
            && self
                .host
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !name_ok {
            problem(
                "host",
                "may hold only ASCII letters, digits, '-' and '_'".into(),
            );
        }
        if self.listen.is_empty() {
            problem(
                "listen",
                "must give at least one endpoint (e.g. \"tcp/10.0.0.2:7447\")".into(),
            );
        }
        for (i, e) in self.listen.iter().enumerate() {
            if let Err(why) = check_endpoint(e) {
                problem(&format!("listen[{i}]"), why);
            }
        }
        if !(100..=60_000).contains(&self.lease_ms) {
            problem("lease_ms", "must be in 100..=60000".into());
        }
        if self.roles.is_empty() {
            problem(
                "roles",
                "must list the roles this agent runs ([roles.plant])".into(),
            );
        }
        for (name, role) in &self.roles {
            if !AGENT_ROLES.iter().any(|r| r.as_str() == name) {
                problem(
                    &format!("roles.{name}"),
                    "an agent runs only the plant (the rig's side of the loop)".into(),
                );
            }
            if role.command.as_ref().is_some_and(|c| c.is_empty()) {
                problem(
                    &format!("roles.{name}.command"),
                    "must name a program".into(),
                );
            }
        }
        p
    }

    /// The command line of `role`, if this agent runs it.
    pub fn role(&self, role: Role) -> Option<&AgentRole> {
        self.roles.get(role.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
host = "rig"
listen = ["tcp/10.77.0.1:7447"]
[roles.plant]
"#;

    fn keys(text: &str) -> Vec<String> {
        match AgentConfig::from_toml_str(text, "agent.toml") {
            Ok(_) => Vec::new(),
            Err(ConfigError::Invalid { problems, .. }) => {
                problems.into_iter().map(|p| p.key).collect()
            }
            Err(e) => vec![e.to_string()],
        }
    }

    #[test]
    fn a_minimal_agent_runs_its_own_plant() {
        let c = AgentConfig::from_toml_str(GOOD, "agent.toml").expect("valid");
        assert_eq!(c.role(Role::Plant), Some(&AgentRole::default()));
        assert_eq!(c.role(Role::Controller), None);
    }

    #[test]
    fn every_broken_rule_names_its_key() {
        assert_eq!(keys(&GOOD.replace("\"rig\"", "\"a/b\"")), vec!["host"]);
        assert_eq!(
            keys(&GOOD.replace("tcp/10.77.0.1:7447", "udp/x")),
            vec!["listen[0]"]
        );
        assert_eq!(
            keys(&GOOD.replace("[roles.plant]", "[roles.controller]")),
            vec!["roles.controller"]
        );
        assert_eq!(
            keys(&format!("{GOOD}command = []\n")),
            vec!["roles.plant.command"]
        );
        assert_eq!(keys(&format!("lease_ms = 5\n{GOOD}")), vec!["lease_ms"]);
        let unknown = keys(&format!("shell = \"sh\"\n{GOOD}"));
        assert!(unknown[0].contains("unknown field"), "{unknown:?}");
    }
}
