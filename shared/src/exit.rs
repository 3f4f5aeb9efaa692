//! The exit statuses of every binary of the project, defined once: the
//! supervisor's, the tuner's and each pipeline process's.

use std::process::ExitCode;

/// What a process's exit status says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Exit {
    /// Every process ended cleanly and no sample was lost.
    Success = 0,
    /// Anything else.
    Failure = 1,
    /// The configuration (scenario, tuning file, command line) is invalid.
    Config = 2,
    /// A pipeline process failed.
    ProcessFailed = 3,
    /// Samples were lost.
    SamplesLost = 4,
    /// Interrupted by SIGINT or SIGTERM (128 + SIGINT).
    Interrupted = 130,
}

impl Exit {
    /// Every status, in the order the bindings list them.
    pub const ALL: [Exit; 6] = [
        Exit::Success,
        Exit::Failure,
        Exit::Config,
        Exit::ProcessFailed,
        Exit::SamplesLost,
        Exit::Interrupted,
    ];

    pub fn code(self) -> u8 {
        self as u8
    }

    /// The status of a binary that failed with `error`: [`Exit::Config`]
    /// when `C`, the binary's configuration error, caused it (with or
    /// without context around it), otherwise [`Exit::Failure`].
    pub fn for_failure<C>(error: &anyhow::Error) -> Exit
    where
        C: std::fmt::Display + std::fmt::Debug + Send + Sync + 'static,
    {
        if error.downcast_ref::<C>().is_some() {
            Exit::Config
        } else {
            Exit::Failure
        }
    }
}

impl From<Exit> for ExitCode {
    fn from(e: Exit) -> ExitCode {
        ExitCode::from(e.code())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_statuses_are_distinct() {
        let all = Exit::ALL;
        for e in all {
            // A new status must join `Exit::ALL`: this match stops compiling.
            match e {
                Exit::Success
                | Exit::Failure
                | Exit::Config
                | Exit::ProcessFailed
                | Exit::SamplesLost
                | Exit::Interrupted => {}
            }
        }
        let codes: std::collections::BTreeSet<u8> = all.iter().map(|e| e.code()).collect();
        assert_eq!(codes.len(), all.len());
        assert_eq!(Exit::Interrupted.code(), 128 + libc::SIGINT as u8);
    }

    #[test]
    fn a_configuration_error_gives_the_config_status_even_under_context() {
        use crate::ConfigError;
        let parse = || ConfigError::Parse {
            origin: "x.toml".to_string(),
            message: "bad".to_string(),
        };
        let bare = anyhow::Error::new(parse());
        let wrapped = anyhow::Error::new(parse()).context("loading the scenario");
        let other = anyhow::anyhow!("the plant died");
        assert_eq!(Exit::for_failure::<ConfigError>(&bare), Exit::Config);
        assert_eq!(Exit::for_failure::<ConfigError>(&wrapped), Exit::Config);
        assert_eq!(Exit::for_failure::<ConfigError>(&other), Exit::Failure);
    }
}
