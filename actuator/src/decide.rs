//! What the actuator applies over a period, decided from what arrived and
//! how the hardware behaved: hold the last good command when command `k` is
//! late, the safe command after `max_consecutive_misses` misses in a row, the
//! safe command in place of a non-finite one or after a hardware fault, and
//! the end of the run when the hardware keeps failing. Pure decisions, so
//! their tables of cases are tested on their own.

use nbeam_shared::samples::plant_flags;

/// Where the command applied over a period came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Command `k` arrived in time.
    Fresh,
    /// It missed its deadline: the last good command is held.
    Held,
    /// Too many misses in a row: the safe command.
    Safe,
    /// It arrived but was not finite: the safe command instead.
    Rejected,
    /// The hardware's read or write failed: the safe command.
    Fault,
}

impl Source {
    /// The truth sample's flag bits for this source.
    pub fn flags(self) -> u32 {
        match self {
            Source::Fresh => 0,
            Source::Held => plant_flags::DEADLINE_MISSED,
            Source::Safe => plant_flags::DEADLINE_MISSED | plant_flags::SAFE_COMMAND,
            Source::Rejected => plant_flags::NON_FINITE_REPLACED,
            Source::Fault => plant_flags::SAFE_COMMAND,
        }
    }

    /// Whether the hardware is given the safe command (its `safe` hook).
    pub fn is_safe_command(self) -> bool {
        matches!(self, Source::Safe | Source::Rejected | Source::Fault)
    }

    /// Whether command `k` missed its deadline.
    pub fn is_miss(self) -> bool {
        matches!(self, Source::Held | Source::Safe)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watchdog {
    max_consecutive_misses: u32,
    safe_command: f64,
    consecutive_misses: u32,
    last_good_u: f64,
}

impl Watchdog {
    /// Before any command arrives, the last good one is the safe command.
    pub fn new(max_consecutive_misses: u32, safe_command: f64) -> Watchdog {
        Watchdog {
            max_consecutive_misses,
            safe_command,
            consecutive_misses: 0,
            last_good_u: safe_command,
        }
    }

    pub fn safe_command(&self) -> f64 {
        self.safe_command
    }

    /// The command to apply over this period, given what arrived in time.
    /// A non-finite command is answered with the safe command; it neither
    /// becomes the command to hold nor counts as a miss.
    pub fn decide(&mut self, received: Option<f64>) -> (f64, Source) {
        match received {
            Some(u) if !u.is_finite() => (self.safe_command, Source::Rejected),
            Some(u) => {
                self.consecutive_misses = 0;
                self.last_good_u = u;
                (u, Source::Fresh)
            }
            None => {
                self.consecutive_misses += 1;
                if self.consecutive_misses >= self.max_consecutive_misses {
                    (self.safe_command, Source::Safe)
                } else {
                    (self.last_good_u, Source::Held)
                }
            }
        }
    }
}

/// Whether the hardware's faults are still tolerated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultVerdict {
    /// No fault this period.
    Healthy,
    /// A fault, answered with the safe command; the run goes on.
    Tolerated,
    /// As many faulty periods in a row as misses are tolerated: the run
    /// ends, failed, with the hardware named.
    Persistent,
}

/// Counts the periods in which the hardware faulted, by the same rule as
/// missed commands: `limit` faulty periods in a row end the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultGuard {
    limit: u32,
    consecutive: u32,
}

impl FaultGuard {
    pub fn new(limit: u32) -> FaultGuard {
        FaultGuard {
            limit: limit.max(1),
            consecutive: 0,
        }
    }

    pub fn record(&mut self, faulted: bool) -> FaultVerdict {
        if !faulted {
            self.consecutive = 0;
            return FaultVerdict::Healthy;
        }
        self.consecutive += 1;
        if self.consecutive >= self.limit {
            FaultVerdict::Persistent
        } else {
            FaultVerdict::Tolerated
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row: its name, `max_consecutive_misses`, what arrived per period,
    /// and what is applied from where.
    type Case<'a> = (&'a str, u32, &'a [Option<f64>], &'a [(f64, Source)]);

    #[test]
    fn hold_then_safe_command_table() {
        let safe = -0.5;
        let nan = f64::NAN;
        let cases: &[Case] = &[
            (
                "every command in time",
                3,
                &[Some(1.0), Some(2.0)],
                &[(1.0, Source::Fresh), (2.0, Source::Fresh)],
            ),
            (
                "a miss before any command holds the safe command",
                3,
                &[None],
                &[(safe, Source::Held)],
            ),
            (
                "misses hold the last good command until the limit",
                3,
                &[Some(1.0), None, None, None, None],
                &[
                    (1.0, Source::Fresh),
                    (1.0, Source::Held),
                    (1.0, Source::Held),
                    (safe, Source::Safe),
                    (safe, Source::Safe),
                ],
            ),
            (
                "a fresh command resets the count",
                2,
                &[Some(1.0), None, Some(3.0), None, None],
                &[
                    (1.0, Source::Fresh),
                    (1.0, Source::Held),
                    (3.0, Source::Fresh),
                    (3.0, Source::Held),
                    (safe, Source::Safe),
                ],
            ),
            (
                "a limit of one goes straight to the safe command",
                1,
                &[Some(1.0), None],
                &[(1.0, Source::Fresh), (safe, Source::Safe)],
            ),
            (
                "a non-finite command is answered with the safe command and never held",
                3,
                &[Some(1.0), Some(nan), None, Some(f64::INFINITY)],
                &[
                    (1.0, Source::Fresh),
                    (safe, Source::Rejected),
                    (1.0, Source::Held),
                    (safe, Source::Rejected),
                ],
            ),
            (
                "a non-finite command neither counts as a miss nor resets the count",
                2,
                &[None, Some(nan), None],
                &[
                    (safe, Source::Held),
                    (safe, Source::Rejected),
                    (safe, Source::Safe),
                ],
            ),
        ];
        for (name, max, received, expected) in cases {
            let mut w = Watchdog::new(*max, safe);
            let got: Vec<_> = received.iter().map(|r| w.decide(*r)).collect();
            assert_eq!(&got, expected, "{name}");
        }
    }

    #[test]
    fn flags_say_what_was_applied() {
        assert_eq!(Source::Fresh.flags(), 0);
        assert_eq!(Source::Held.flags(), plant_flags::DEADLINE_MISSED);
        assert_ne!(Source::Safe.flags() & plant_flags::SAFE_COMMAND, 0);
        assert_ne!(Source::Safe.flags() & plant_flags::DEADLINE_MISSED, 0);
        assert_eq!(Source::Rejected.flags(), plant_flags::NON_FINITE_REPLACED);
        assert_eq!(Source::Fault.flags(), plant_flags::SAFE_COMMAND);
        for s in [Source::Safe, Source::Rejected, Source::Fault] {
            assert!(s.is_safe_command(), "{s:?}");
        }
        for s in [Source::Fresh, Source::Held] {
            assert!(!s.is_safe_command(), "{s:?}");
        }
    }

    #[test]
    fn faults_end_the_run_only_when_they_persist() {
        use FaultVerdict::*;
        let cases: &[(&str, u32, &[bool], &[FaultVerdict])] = &[
            ("no faults", 3, &[false, false], &[Healthy, Healthy]),
            (
                "scattered faults are tolerated",
                2,
                &[true, false, true, false],
                &[Tolerated, Healthy, Tolerated, Healthy],
            ),
            (
                "the limit in a row is persistent",
                3,
                &[true, true, true],
                &[Tolerated, Tolerated, Persistent],
            ),
            ("a limit of zero acts as one", 0, &[true], &[Persistent]),
        ];
        for (name, limit, faults, expected) in cases {
            let mut g = FaultGuard::new(*limit);
            let got: Vec<_> = faults.iter().map(|f| g.record(*f)).collect();
            assert_eq!(&got, expected, "{name}");
        }
    }
}
