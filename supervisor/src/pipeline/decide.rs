//! The supervisor's decisions about its children, as pure functions of what
//! it has seen: what a child's exit means, how long before a restart, who is
//! to blame for a failure, and when to escalate a stop to signals. The watch
//! loop only gathers the facts and carries the decisions out.

use std::time::Duration;

use nbeam_shared::config::RestartRule;
use nbeam_shared::Role;

/// What the supervisor does about one child that exited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OnExit {
    /// Start it again after this delay.
    Restart { after: Duration },
    /// The run has failed because of it.
    Fail,
    /// The plant ended the run: the others finish on its end marker.
    RunEnded,
    /// Nothing to do (a clean exit, or a failure after the run ended).
    Record,
}

/// Facts about one child's exit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExitFacts {
    pub role: Role,
    pub success: bool,
    /// The run's ending is decided (failed or interrupted).
    pub ended: bool,
    /// A stop is under way (the plant ended the run, or was asked to).
    pub stopping: bool,
    /// A failure was already decided this round.
    pub failure_known: bool,
    pub restarts_used: u32,
    pub rule: Option<RestartRule>,
}

/// The delay before restart number `used + 1`: the backoff doubled for each
/// earlier restart.
pub fn restart_delay(rule: RestartRule, used: u32) -> Duration {
    Duration::from_secs_f64(rule.backoff_s * f64::from(1u32 << used.min(16)))
}

/// A failure while the run goes on restarts the child if its rule allows,
/// else fails the run; once a stop is under way nothing restarts, but a
/// failure still fails a run that was ending well.
pub fn on_exit(f: ExitFacts) -> OnExit {
    if f.success {
        return if f.role == Role::Plant && !f.stopping {
            OnExit::RunEnded
        } else {
            OnExit::Record
        };
    }
    if f.ended {
        return OnExit::Record;
    }
    match f.rule {
        Some(rule) if !f.stopping && f.restarts_used < rule.max_restarts => OnExit::Restart {
            after: restart_delay(rule, f.restarts_used),
        },
        _ if f.failure_known => OnExit::Record,
        _ => OnExit::Fail,
    }
}

/// Who failed the run. A stopped child (SIGSTOP) is silent to the others,
/// so the process that timed out waiting for it is not the one to blame.
pub fn blame(failed: Role, how: &str, stopped: Option<Role>) -> (Role, String) {
    match stopped {
        Some(s) => (
            s,
            format!(
                "was stopped (SIGSTOP or similar) and stalled the pipeline; then the {failed} process failed: {how}"
            ),
        ),
        None => (failed, how.to_string()),
    }
}

/// After the run's end, who is to blame for not finishing within `grace`.
pub fn blame_overdue(running: &[Role], stopped: Option<Role>, grace: Duration) -> (Role, String) {
    let g = grace.as_secs_f64();
    match stopped {
        Some(s) => (
            s,
            format!("was stopped (SIGSTOP or similar) and did not finish within {g:.0} s of the end of the run"),
        ),
        None => (
            running.first().copied().unwrap_or(Role::Logger),
            format!("did not finish within {g:.0} s of the end of the run"),
        ),
    }
}

/// What to do about children still running while a run winds down.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Escalation {
    Wait,
    /// SIGTERM to every child still running.
    Terminate,
    /// SIGKILL to every child still running.
    Kill,
}

/// Since the stop request (`since_stop`) and the SIGTERM (`since_term`).
pub fn escalation(
    since_stop: Option<Duration>,
    since_term: Option<Duration>,
    grace: Duration,
    term_grace: Duration,
) -> Escalation {
    match (since_stop, since_term) {
        (_, Some(t)) if t >= term_grace => Escalation::Kill,
        (_, Some(_)) => Escalation::Wait,
        (Some(s), None) if s >= grace => Escalation::Terminate,
        _ => Escalation::Wait,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULE: RestartRule = RestartRule {
        max_restarts: 2,
        backoff_s: 0.05,
    };

    fn facts(role: Role, success: bool) -> ExitFacts {
        ExitFacts {
            role,
            success,
            ended: false,
            stopping: false,
            failure_known: false,
            restarts_used: 0,
            rule: None,
        }
    }

    #[test]
    fn what_an_exit_means_table() {
        let ms = Duration::from_millis;
        let cases: &[(&str, ExitFacts, OnExit)] = &[
            (
                "the plant ending well ends the run",
                facts(Role::Plant, true),
                OnExit::RunEnded,
            ),
            (
                "the plant ending well after a stop is recorded",
                ExitFacts {
                    stopping: true,
                    ..facts(Role::Plant, true)
                },
                OnExit::Record,
            ),
            (
                "a stage ending well is recorded",
                facts(Role::Logger, true),
                OnExit::Record,
            ),
            (
                "a failure without a rule fails the run",
                facts(Role::Controller, false),
                OnExit::Fail,
            ),
            (
                "a failure with a rule restarts after the backoff",
                ExitFacts {
                    rule: Some(RULE),
                    ..facts(Role::Controller, false)
                },
                OnExit::Restart { after: ms(50) },
            ),
            (
                "the second restart waits twice as long",
                ExitFacts {
                    rule: Some(RULE),
                    restarts_used: 1,
                    ..facts(Role::Estimator, false)
                },
                OnExit::Restart { after: ms(100) },
            ),
            (
                "restarts used up fail the run",
                ExitFacts {
                    rule: Some(RULE),
                    restarts_used: 2,
                    ..facts(Role::Estimator, false)
                },
                OnExit::Fail,
            ),
            (
                "a failure after the run's ending is decided is only recorded",
                ExitFacts {
                    ended: true,
                    rule: Some(RULE),
                    ..facts(Role::Controller, false)
                },
                OnExit::Record,
            ),
            (
                "nothing restarts while the run stops, and the failure counts",
                ExitFacts {
                    stopping: true,
                    rule: Some(RULE),
                    ..facts(Role::Controller, false)
                },
                OnExit::Fail,
            ),
            (
                "a second failure in one round keeps the first as the cause",
                ExitFacts {
                    failure_known: true,
                    ..facts(Role::Logger, false)
                },
                OnExit::Record,
            ),
        ];
        for (name, f, want) in cases {
            assert_eq!(on_exit(*f), *want, "{name}");
        }
    }

    #[test]
    fn a_stopped_child_takes_the_blame() {
        let (role, how) = blame(Role::Estimator, "exit status 1", Some(Role::Controller));
        assert_eq!(role, Role::Controller);
        assert!(
            how.contains("then the estimator process failed: exit status 1"),
            "{how}"
        );
        assert_eq!(
            blame(Role::Estimator, "exit status 1", None),
            (Role::Estimator, "exit status 1".to_string())
        );
    }

    #[test]
    fn the_first_child_still_running_is_overdue() {
        let g = Duration::from_secs(5);
        let (role, how) = blame_overdue(&[Role::Logger, Role::Controller], None, g);
        assert_eq!(role, Role::Logger);
        assert_eq!(how, "did not finish within 5 s of the end of the run");
        let (role, how) = blame_overdue(&[Role::Logger], Some(Role::Estimator), g);
        assert_eq!(role, Role::Estimator);
        assert!(how.starts_with("was stopped"), "{how}");
    }

    #[test]
    fn escalation_table() {
        let s = Duration::from_secs;
        let (grace, term) = (s(5), s(2));
        let cases = [
            (None, None, Escalation::Wait),
            (Some(s(1)), None, Escalation::Wait),
            (Some(s(5)), None, Escalation::Terminate),
            (Some(s(6)), Some(s(1)), Escalation::Wait),
            (Some(s(8)), Some(s(2)), Escalation::Kill),
            (None, Some(s(3)), Escalation::Kill),
        ];
        for (stop, t, want) in cases {
            assert_eq!(escalation(stop, t, grace, term), want, "{stop:?} {t:?}");
        }
    }
}
