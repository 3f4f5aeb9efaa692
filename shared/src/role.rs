//! The four processes of a pipeline. One enum names them everywhere: on the
//! command line (`node <role>`), in the scenario's `[processes.<role>]`, in
//! iceoryx2 node names, report files and the summary.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Plant,
    Estimator,
    Controller,
    Logger,
}

impl Role {
    /// Every role, in the order the supervisor starts them.
    pub const ALL: [Role; 4] = [Role::Plant, Role::Estimator, Role::Controller, Role::Logger];

    pub fn as_str(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Estimator => "estimator",
            Role::Controller => "controller",
            Role::Logger => "logger",
        }
    }

    /// A loop stage: on the path from measurement to command.
    pub fn is_loop_stage(self) -> bool {
        matches!(self, Role::Estimator | Role::Controller)
    }
}

impl AsRef<str> for Role {
    fn as_ref(&self) -> &str {
        self.as_str()
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A name that is not one of the four roles.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown role {0:?}: expected plant, estimator, controller or logger")]
pub struct UnknownRole(pub String);

impl FromStr for Role {
    type Err = UnknownRole;

    fn from_str(s: &str) -> Result<Role, UnknownRole> {
        Role::ALL
            .into_iter()
            .find(|r| r.as_str() == s)
            .ok_or_else(|| UnknownRole(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_role_parses_back_from_its_name() {
        for role in Role::ALL {
            assert_eq!(role.as_str().parse::<Role>(), Ok(role));
            assert_eq!(role.to_string(), role.as_str());
        }
        assert!("actuator".parse::<Role>().is_err());
    }

    #[test]
    fn serde_and_the_command_line_use_the_same_names() {
        use clap::ValueEnum;
        for role in Role::ALL {
            let json = serde_json::to_string(&role).unwrap();
            assert_eq!(json, format!("\"{}\"", role.as_str()));
            let pv = role.to_possible_value().unwrap();
            assert_eq!(pv.get_name(), role.as_str());
        }
    }
}
