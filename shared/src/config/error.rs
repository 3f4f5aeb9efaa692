//! Why a scenario could not be used: every broken rule, naming its key.

use std::fmt;
use std::path::PathBuf;

/// One broken rule, naming the key it concerns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    pub key: String,
    pub rule: String,
}

impl Problem {
    /// One indented `- key: rule` line per problem, for an error message.
    pub fn list(problems: &[Problem]) -> String {
        problems
            .iter()
            .map(|p| format!("  - {p}"))
            .collect::<Vec<_>>()
            .join("\n")
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.rule)
    }
}

/// Why a scenario could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    // The cause is in the message, not in `source()`, so that a report of
    // the whole chain does not say it twice.
    #[error("cannot read scenario file {path}: {cause} (give the path of a TOML scenario file, e.g. configs/paper-7.1-tsmc.toml)")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: invalid scenario:\n{}", Problem::list(problems))]
    Invalid {
        origin: String,
        problems: Vec<Problem>,
    },
}
