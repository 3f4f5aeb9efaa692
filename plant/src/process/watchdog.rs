//! What the plant applies when command `k` is late: hold the last good
//! command, and after `max_consecutive_misses` misses in a row the safe
//! command. A pure decision, so its table of cases is tested on its own.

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
}

impl Source {
    /// The truth sample's flag bits for this source.
    pub fn flags(self) -> u32 {
        match self {
            Source::Fresh => 0,
            Source::Held => plant_flags::DEADLINE_MISSED,
            Source::Safe => plant_flags::DEADLINE_MISSED | plant_flags::SAFE_COMMAND,
        }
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

    /// The command to apply over this period, given what arrived in time.
    pub fn decide(&mut self, received: Option<f64>) -> (f64, Source) {
        match received {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A row: its name, `max_consecutive_misses`, what arrived per period,
    /// and what is applied from where.
    type Case<'a> = (&'a str, u32, &'a [Option<f64>], &'a [(f64, Source)]);

    #[test]
    fn hold_then_safe_command_table() {
        let safe = -0.5;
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
        ];
        for (name, max, received, expected) in cases {
            let mut w = Watchdog::new(*max, safe);
            let got: Vec<_> = received.iter().map(|r| w.decide(*r)).collect();
            assert_eq!(&got, expected, "{name}");
        }
    }

    #[test]
    fn the_safe_command_carries_the_miss_flag_too() {
        assert_eq!(Source::Fresh.flags(), 0);
        assert_eq!(Source::Held.flags(), plant_flags::DEADLINE_MISSED);
        assert_ne!(Source::Safe.flags() & plant_flags::SAFE_COMMAND, 0);
        assert_ne!(Source::Safe.flags() & plant_flags::DEADLINE_MISSED, 0);
    }
}
