//! Control stage: from estimate `k` to command `k`.
//!
//! Every law is a pure step over an explicit state struct; [`Controller`]
//! picks the law a scenario names and adds the safety net: a non-finite
//! command is never emitted.

pub mod observer;
pub mod process;
pub mod smc;
pub mod surface;
pub mod tsmc;

use nbeam_shared::config::{ControllerKind, Scenario};
use nbeam_shared::record::{command_flags, CommandOut, EstimateOut};
use nbeam_shared::Coefficients;

pub use observer::DisturbanceObserver;
pub use smc::Smc;
pub use surface::Surface;
pub use tsmc::{Tsmc, TsmcState, TsmcTerms};

/// A scenario section the chosen law needs is absent.
#[derive(Debug, thiserror::Error)]
#[error("{0} is required by controller.kind; validate the scenario first")]
pub struct MissingSection(pub &'static str);

/// Counts of what the controller corrected or regularised.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ControllerCounters {
    /// Steps in which the `|x1|` floor of the singular term acted (ERRATA 5).
    pub singularity_floored: u64,
    /// Steps whose law produced a non-finite value, replaced by the safe command.
    pub non_finite_replaced: u64,
}

#[derive(Clone, Debug)]
enum Law {
    Tsmc(Tsmc, TsmcState),
    Smc(Smc),
}

/// The controller a scenario names, with its state and counters.
#[derive(Clone, Debug)]
pub struct Controller {
    law: Law,
    safe_command: f64,
    counters: ControllerCounters,
}

impl Controller {
    /// Build the law a scenario names. Fails only for a scenario that skipped
    /// validation and lacks the section its `controller.kind` needs.
    pub fn from_scenario(
        scenario: &Scenario,
        coefficients: Coefficients,
    ) -> Result<Controller, MissingSection> {
        let c = &scenario.controller;
        let model = coefficients.nominal();
        let ts = scenario.timing.ts;
        let law = match (c.kind, &c.observer, &c.surface, &c.smc) {
            (ControllerKind::Smc, _, _, Some(gains)) => Law::Smc(Smc::new(*gains, model)),
            (kind, Some(obs), Some(surf), _) => {
                let tau = match kind {
                    ControllerKind::TsmcSaturated => c.tau,
                    _ => None,
                };
                let tsmc = Tsmc::new(
                    model,
                    DisturbanceObserver::new(*obs),
                    Surface::new(*surf, c.singularity_floor),
                    tau,
                    ts,
                );
                let state = tsmc.initial_state();
                Law::Tsmc(tsmc, state)
            }
            (ControllerKind::Smc, ..) => return Err(MissingSection("controller.smc")),
            (_, None, ..) => return Err(MissingSection("controller.observer")),
            (_, _, None, _) => return Err(MissingSection("controller.surface")),
        };
        Ok(Controller {
            law,
            safe_command: scenario.pipeline.safe_command,
            counters: ControllerCounters::default(),
        })
    }

    pub fn counters(&self) -> ControllerCounters {
        self.counters
    }

    #[inline]
    pub fn step(&mut self, est: &EstimateOut) -> CommandOut {
        let mut cmd = match &mut self.law {
            Law::Tsmc(law, state) => {
                let mut next = *state;
                let cmd = law.step(&mut next, est);
                if cmd.u.is_finite() && next.z.is_finite() {
                    *state = next;
                }
                cmd
            }
            Law::Smc(law) => law.step(est),
        };
        if cmd.flags & command_flags::SINGULARITY_FLOORED != 0 {
            self.counters.singularity_floored += 1;
        }
        if !cmd.u.is_finite() {
            cmd.u = self.safe_command;
            cmd.flags |= command_flags::NON_FINITE_REPLACED;
            self.counters.non_finite_replaced += 1;
        }
        cmd
    }
}
