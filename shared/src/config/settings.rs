//! Each role's settings, resolved once from the scenario: defaults filled in
//! by mode and role, so that no process re-derives them from its name.

use super::*;
use crate::role::Role;
use crate::wait::WaitPolicy;

/// `(max_restarts, first backoff)` of a role restarted on failure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestartRule {
    pub max_restarts: u32,
    /// Seconds before the first restart, doubled for each later one.
    pub backoff_s: f64,
}

/// Everything a role's process and its supervisor need to know about it.
#[derive(Debug, Clone, PartialEq)]
pub struct RoleSettings {
    pub role: Role,
    /// A foreign program replacing the project's own process.
    pub command: Option<Vec<String>>,
    pub wait: WaitPolicy,
    /// A polling role's time between looks at its inputs.
    pub poll_ns: u64,
    /// The real-time options to apply, timer slack defaulted for processes
    /// that sleep to deadlines in real time.
    pub realtime: Option<ProcessConfig>,
    /// Seconds without input after which the role gives up on its producer.
    pub input_timeout_s: f64,
    pub restart: Option<RestartRule>,
}

fn us_to_ns(us: f64) -> u64 {
    (us * 1000.0) as u64
}

impl ProcessesConfig {
    pub fn get(&self, role: Role) -> Option<&ProcessConfig> {
        match role {
            Role::Plant => self.plant.as_ref(),
            Role::Estimator => self.estimator.as_ref(),
            Role::Controller => self.controller.as_ref(),
            Role::Logger => self.logger.as_ref(),
        }
    }
}

/// The wait strategy a role uses when its section names none.
/// The real-time profile's SCHED_FIFO priority of a loop process, highest
/// for the plant, which keeps the clock; `None` for the logger, which is
/// off the loop.
pub fn profile_priority(role: Role) -> Option<u8> {
    match role {
        Role::Plant => Some(50),
        Role::Estimator => Some(49),
        Role::Controller => Some(48),
        Role::Logger => None,
    }
}

pub fn default_wait(role: Role, mode: ClockMode) -> WaitStrategy {
    match (role, mode) {
        // A polling logger keeps its wake-ups off the loop's path: each
        // publish then wakes only the next stage, and the logger takes what
        // came in one batch every `poll_us`. Waking on every sample cost
        // the logger 30-45 µs of CPU a period in lockstep (four wake-ups);
        // polling, its whole work is 7-11 µs, with no loss of lockstep
        // throughput measured side by side (docs/performance.md).
        (Role::Logger, _) => WaitStrategy::Poll,
        (_, ClockMode::Realtime) => WaitStrategy::Hybrid,
        (_, ClockMode::Lockstep) => WaitStrategy::Event,
    }
}

impl Scenario {
    /// The settings of `role`, defaults resolved.
    pub fn settings(&self, role: Role) -> RoleSettings {
        let cfg = self.processes.get(role);
        let strategy = cfg
            .and_then(|p| p.wait)
            .unwrap_or_else(|| self.default_wait(role));
        let wait = WaitPolicy {
            strategy,
            prewake_ns: us_to_ns(cfg.and_then(|c| c.prewake_us).unwrap_or(DEFAULT_PREWAKE_US)),
            spin_ns: us_to_ns(cfg.and_then(|c| c.spin_us).unwrap_or(DEFAULT_SPIN_US)),
        };
        RoleSettings {
            role,
            command: cfg.and_then(|p| p.command.clone()),
            wait,
            poll_ns: us_to_ns(cfg.and_then(|c| c.poll_us).unwrap_or(DEFAULT_POLL_US)),
            realtime: self.realtime_options(role, cfg, strategy),
            input_timeout_s: cfg
                .and_then(|p| p.input_timeout)
                .unwrap_or(self.pipeline.input_timeout),
            restart: cfg
                .filter(|p| p.restart == RestartPolicy::OnFailure)
                .map(|p| RestartRule {
                    max_restarts: p.max_restarts,
                    backoff_s: p.restart_backoff,
                }),
        }
    }

    /// A role's wait when its section names none. Across hosts the loop's
    /// stages block on their input's event: an input comes when the link
    /// brings it, not when the clock says, so a hybrid wait would spin its
    /// whole window at a real-time priority on the cores the bridge and
    /// Zenoh need (loop p50 730 µs against 229 µs with events, measured
    /// side by side across two namespaces).
    pub fn default_wait(&self, role: Role) -> WaitStrategy {
        let base = default_wait(role, self.pipeline.mode);
        if self.spans_hosts() && base == WaitStrategy::Hybrid {
            WaitStrategy::Event
        } else {
            base
        }
    }

    /// A process that sleeps to deadlines in real time gets a small timer
    /// slack unless it names one: the normal 50 µs would eat most of the
    /// pre-wake margin.
    fn realtime_options(
        &self,
        role: Role,
        cfg: Option<&ProcessConfig>,
        strategy: WaitStrategy,
    ) -> Option<ProcessConfig> {
        let mut cfg = cfg.cloned();
        let realtime = self.pipeline.mode == ClockMode::Realtime;
        let sleeps_to_deadlines = matches!(strategy, WaitStrategy::Hybrid | WaitStrategy::Spin);
        if realtime && sleeps_to_deadlines {
            let c = cfg.get_or_insert_with(Default::default);
            c.timer_slack_ns = c.timer_slack_ns.or(Some(DEFAULT_TIMER_SLACK_NS));
        }
        if let (true, Some(priority)) = (realtime, profile_priority(role)) {
            if self.pipeline.rt_profile.enabled() {
                let c = cfg.get_or_insert_with(Default::default);
                c.fifo_priority = c.fifo_priority.or(Some(priority));
                c.cpu_dma_latency_us = c.cpu_dma_latency_us.or(Some(0));
                c.mlockall = true;
            }
        }
        cfg
    }

    /// Whether the plant is the project's simulated beam (which publishes truth).
    pub fn simulated_plant(&self) -> bool {
        self.processes
            .plant
            .as_ref()
            .is_none_or(|p| p.command.is_none())
    }
}
