//! The scenario file: one TOML document describing the plant, the estimator,
//! the controller, timing and metrics. Parsing is strict (unknown keys are
//! errors) and [`Scenario::validate`] reports every broken rule at once, each
//! naming its key path.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::model::Coefficients;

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
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Control period `Ts` in (dimensionless) seconds.
    pub ts: f64,
    /// Simulated time to run.
    pub duration: f64,
}

impl Timing {
    /// Number of control periods in `duration` (rounded to the nearest period).
    pub fn steps(&self) -> u64 {
        (self.duration / self.ts).round() as u64
    }
}

/// Either the paper's stated coefficients (the default) or the beam parameters
/// from which (44)-(46) compute them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k2: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub g: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beam: Option<BeamParameters>,
}

/// Dimensionless parameters of the nonlocal strain gradient beam (37)-(38).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamParameters {
    /// Nonlocal parameter `α = ea / L`.
    pub alpha: f64,
    /// Strain gradient parameter `β = l_m / L`.
    pub beta: f64,
    /// Load scale `λ = 12 L^3 / (E A h^2 r)`.
    pub lambda: f64,
}

impl ModelConfig {
    /// The coefficients given directly, with the paper's value for any left out.
    /// `None` when the model is given as beam parameters.
    pub fn stated_coefficients(&self) -> Option<Coefficients> {
        if self.beam.is_some() {
            return None;
        }
        let p = Coefficients::PAPER;
        Some(Coefficients {
            k1: self.k1.unwrap_or(p.k1),
            k2: self.k2.unwrap_or(p.k2),
            g: self.g.unwrap_or(p.g),
        })
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Initial state `[x1, x2]`.
    pub x0: [f64; 2],
    /// RK4 substeps per control period; the command is held over all of them.
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// The disturbance `d(t)` as a sum of terms.
    #[serde(default)]
    pub disturbance: Vec<DisturbanceTerm>,
    /// Non-symmetric input saturation (18); absent means no limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturation: Option<Saturation>,
    #[serde(default)]
    pub noise: NoiseConfig,
}

fn default_substeps() -> u32 {
    10
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceShape {
    /// `a sin(ω t)`
    Sin,
    /// `a sin(ω sqrt(t + 1))`
    SinSqrt,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceTerm {
    pub shape: DisturbanceShape,
    pub amplitude: f64,
    pub omega: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Saturation {
    pub u_min: f64,
    pub u_max: f64,
}

/// Simulated noise (our reading of (54)-(55), see README): per sample,
/// `y = x1 + v` with `v ~ N(0, measurement_std²)`, and after each period the
/// state receives `w_i ~ N(0, process_std[i]²)` on `x1` and on `x2`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    #[serde(default)]
    pub measurement_std: f64,
    #[serde(default)]
    pub process_std: [f64; 2],
    #[serde(default)]
    pub seed: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// The states are measured; `K1` is taken as known.
    Measured,
    /// Extended Kalman filter on `[x1, x2, K1]` from the noisy output.
    Ekf,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorConfig {
    pub kind: EstimatorKind,
    /// `measured` only: the stiffness the controller assumes (default: the model's K1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ekf: Option<EkfConfig>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfConfig {
    /// Initial estimate `[x1, x2, K1]`.
    pub x0: [f64; 3],
    /// Diagonal of the initial covariance `P0`.
    pub p0: [f64; 3],
    /// Diagonal of the process covariance `Q`.
    pub q: [f64; 3],
    /// Measurement variance `R`.
    pub r: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Observer (6)-(8) with the nonsingular TSMC (15).
    Tsmc,
    /// Compound-disturbance observer (21)-(23) with the saturated law (19) + (24).
    TsmcSaturated,
    /// Conventional SMC (57)-(60).
    Smc,
}

impl ControllerKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::Tsmc => "tsmc",
            ControllerKind::TsmcSaturated => "tsmc_saturated",
            ControllerKind::Smc => "smc",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub kind: ControllerKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<ObserverGains>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<SurfaceGains>,
    /// `tsmc_saturated` only: `τ` of (19).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smc: Option<SmcGains>,
    /// Floor on `|x1|` in the singular term `β1 d/dt sig(x1)^(p1/q1)` (ERRATA 5);
    /// 0 disables it.
    #[serde(default = "default_singularity_floor")]
    pub singularity_floor: f64,
}

fn default_singularity_floor() -> f64 {
    1e-6
}

/// Disturbance observer gains of (6)-(8) / (21)-(23).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverGains {
    pub k: f64,
    pub beta0: f64,
    pub epsilon: f64,
    pub p0: u32,
    pub q0: u32,
    /// Initial value of the observer's internal state `z` (the paper leaves it open).
    #[serde(default)]
    pub z0: f64,
}

/// Sliding surface and reaching law gains of (13), (15).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceGains {
    pub alpha1: f64,
    pub beta1: f64,
    pub delta: f64,
    pub mu: f64,
    pub p1: u32,
    pub q1: u32,
    pub p2: u32,
    pub q2: u32,
}

/// Conventional SMC gains of (57)-(60).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcGains {
    /// `Υ` of the surface `s = ė + Υ e`.
    pub upsilon: f64,
    /// Switching gain `K` (≥ η > 0).
    pub k: f64,
    /// Lower bound `K1min` of the uncertain stiffness.
    pub k1_min: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsConfig {
    /// `t_s` is the first sample time after which `|x1|` stays within this band.
    #[serde(default = "default_settling_band")]
    pub settling_band: f64,
    /// Band within which a sliding variable (`s`, `s2`) counts as having reached zero.
    #[serde(default = "default_sliding_band")]
    pub sliding_band: f64,
}

fn default_settling_band() -> f64 {
    1e-3
}

fn default_sliding_band() -> f64 {
    1e-2
}

impl Default for MetricsConfig {
    fn default() -> Self {
        MetricsConfig {
            settling_band: default_settling_band(),
            sliding_band: default_sliding_band(),
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// The plant ticks on an absolute CLOCK_MONOTONIC schedule at `Ts`.
    #[default]
    Realtime,
    /// No sleeping: the plant goes on as soon as command `k` arrives.
    Lockstep,
}

impl ClockMode {
    pub fn as_str(&self) -> &'static str {
        match self {
            ClockMode::Realtime => "realtime",
            ClockMode::Lockstep => "lockstep",
        }
    }
}

/// How the multi-process pipeline runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    #[serde(default)]
    pub mode: ClockMode,
    /// Real time: command `k` must arrive within this fraction of a period
    /// after measurement `k` is due; later commands count as deadline misses.
    #[serde(default = "default_deadline_fraction")]
    pub deadline_fraction: f64,
    /// After this many consecutive misses the plant applies `safe_command`.
    #[serde(default = "default_max_misses")]
    pub max_consecutive_misses: u32,
    /// The command a plant applies when it cannot trust the controller.
    #[serde(default)]
    pub safe_command: f64,
    /// Seconds every process waits for the others to connect.
    #[serde(default = "default_startup_timeout")]
    pub startup_timeout: f64,
    /// Seconds a stage waits for its input before it reports the run as hung.
    #[serde(default = "default_input_timeout")]
    pub input_timeout: f64,
    /// The logger flushes its files at least this often (seconds).
    #[serde(default = "default_flush_interval")]
    pub flush_interval: f64,
}

fn default_deadline_fraction() -> f64 {
    1.0
}
fn default_max_misses() -> u32 {
    10
}
fn default_startup_timeout() -> f64 {
    10.0
}
fn default_input_timeout() -> f64 {
    5.0
}
fn default_flush_interval() -> f64 {
    0.1
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            mode: ClockMode::default(),
            deadline_fraction: default_deadline_fraction(),
            max_consecutive_misses: default_max_misses(),
            safe_command: 0.0,
            startup_timeout: default_startup_timeout(),
            input_timeout: default_input_timeout(),
            flush_interval: default_flush_interval(),
        }
    }
}

/// Per-role settings: the command line (absent: the project's own process; a
/// real actuator replaces `plant` by naming its executable), how the process
/// waits for its input, and the real-time options it applies to itself.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessesConfig {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<ProcessConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<ProcessConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<ProcessConfig>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub logger: Option<ProcessConfig>,
}

impl ProcessesConfig {
    pub fn get(&self, role: &str) -> Option<&ProcessConfig> {
        match role {
            "plant" => self.plant.as_ref(),
            "estimator" => self.estimator.as_ref(),
            "controller" => self.controller.as_ref(),
            "logger" => self.logger.as_ref(),
            _ => None,
        }
    }
}

/// What the supervisor does when a process fails.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// The run stops (the default).
    #[default]
    Never,
    /// Start it again, at most `max_restarts` times, after `restart_backoff`
    /// doubling with each restart. Estimator and controller in real time
    /// only: their state starts afresh and the plant's watchdog covers the gap.
    OnFailure,
}

/// How a process waits for its next input.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WaitStrategy {
    /// Block on the input's event (a wake-up costs a context switch).
    Event,
    /// Poll without sleeping: lowest latency, one core per process.
    Spin,
    /// Sleep on an absolute deadline until `prewake_us` before the input is
    /// due, poll for at most `spin_us`, then block on the event.
    Hybrid,
    /// The logger only: sleep `poll_us` between looks at every input, with
    /// no listeners, so the loop's notifications never wake it.
    Poll,
}

impl WaitStrategy {
    pub fn as_str(&self) -> &'static str {
        match self {
            WaitStrategy::Event => "event",
            WaitStrategy::Spin => "spin",
            WaitStrategy::Hybrid => "hybrid",
            WaitStrategy::Poll => "poll",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessConfig {
    /// Program and arguments; the supervisor appends the node arguments.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
    /// Default: `hybrid` in real time, `event` in lockstep; the logger's
    /// `poll` in real time, `event` in lockstep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wait: Option<WaitStrategy>,
    /// Hybrid: wake this long before the input is due (µs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prewake_us: Option<f64>,
    /// Hybrid: poll at most this long before blocking (µs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spin_us: Option<f64>,
    /// Poll: the time between looks at the inputs (µs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poll_us: Option<f64>,
    /// CPU affinity: the CPUs this process may run on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cpus: Vec<usize>,
    /// SCHED_FIFO priority 1..=99 (needs CAP_SYS_NICE).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fifo_priority: Option<u8>,
    /// Lock all pages in memory (`mlockall`).
    #[serde(default)]
    pub mlockall: bool,
    /// `PR_SET_TIMERSLACK` in ns (the default of a normal task is 50 000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timer_slack_ns: Option<u64>,
    /// Hold a PM QoS request on `/dev/cpu_dma_latency` for this wake-up
    /// latency (µs) while the process runs; 0 keeps idle CPUs polling
    /// instead of halting. Machine-wide, needs root.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_dma_latency_us: Option<u32>,
    /// What the supervisor does when this process fails.
    #[serde(default)]
    pub restart: RestartPolicy,
    /// With `restart = "on-failure"`: restarts allowed in one run.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// With `restart = "on-failure"`: seconds before the first restart,
    /// doubled for each later one.
    #[serde(default = "default_restart_backoff")]
    pub restart_backoff: f64,
    /// Seconds without input after which this process treats its producer
    /// as dead or hung (default `pipeline.input_timeout`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_timeout: Option<f64>,
}

fn default_max_restarts() -> u32 {
    3
}
fn default_restart_backoff() -> f64 {
    0.05
}

impl Default for ProcessConfig {
    fn default() -> ProcessConfig {
        ProcessConfig {
            command: None,
            wait: None,
            prewake_us: None,
            spin_us: None,
            poll_us: None,
            cpus: Vec::new(),
            fifo_priority: None,
            mlockall: false,
            timer_slack_ns: None,
            cpu_dma_latency_us: None,
            restart: RestartPolicy::Never,
            max_restarts: default_max_restarts(),
            restart_backoff: default_restart_backoff(),
            input_timeout: None,
        }
    }
}

/// Hybrid defaults.
pub const DEFAULT_PREWAKE_US: f64 = 60.0;
pub const DEFAULT_SPIN_US: f64 = 250.0;
/// The logger's default `poll_us`: a few wake-ups per 10 ms, far inside
/// what a subscriber's buffer holds at any rate the loop runs.
pub const DEFAULT_POLL_US: f64 = 2000.0;
/// Timer slack of a real-time process that sleeps to a deadline (hybrid
/// waits, the plant's ticks) when `timer_slack_ns` is not given: the normal
/// 50 µs slack would eat most of the pre-wake margin.
pub const DEFAULT_TIMER_SLACK_NS: u64 = 1000;

impl Scenario {
    /// Seconds without input after which `role` gives up on its producer.
    pub fn input_timeout(&self, role: &str) -> f64 {
        self.processes
            .get(role)
            .and_then(|p| p.input_timeout)
            .unwrap_or(self.pipeline.input_timeout)
    }

    /// `(max_restarts, first backoff)` when `role` is restarted on failure.
    pub fn restart_of(&self, role: &str) -> Option<(u32, f64)> {
        self.processes
            .get(role)
            .filter(|p| p.restart == RestartPolicy::OnFailure)
            .map(|p| (p.max_restarts, p.restart_backoff))
    }

    /// Whether the plant is the project's simulated beam (which publishes truth).
    pub fn simulated_plant(&self) -> bool {
        self.processes
            .plant
            .as_ref()
            .is_none_or(|p| p.command.is_none())
    }

    /// The wait strategy of a role.
    pub fn wait_strategy(&self, role: &str) -> WaitStrategy {
        self.processes
            .get(role)
            .and_then(|p| p.wait)
            .unwrap_or(match (role, self.pipeline.mode) {
                // In real time a polling logger keeps its wake-ups off the
                // loop's path (each publish then wakes only the next stage).
                // In lockstep the logger waking on every sample keeps both
                // vCPUs out of their idle halt, which makes every hand-off
                // cheaper: a polling logger there halved the throughput.
                ("logger", ClockMode::Realtime) => WaitStrategy::Poll,
                (_, ClockMode::Realtime) => WaitStrategy::Hybrid,
                (_, ClockMode::Lockstep) => WaitStrategy::Event,
            })
    }

    /// A polling role's interval between looks at its inputs (µs).
    pub fn poll_us(&self, role: &str) -> f64 {
        self.processes
            .get(role)
            .and_then(|p| p.poll_us)
            .unwrap_or(DEFAULT_POLL_US)
    }
}

/// One broken rule, naming the key it concerns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    pub key: String,
    pub rule: String,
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
    #[error("{origin}: invalid scenario:\n{}", list(problems))]
    Invalid {
        origin: String,
        problems: Vec<Problem>,
    },
}

fn list(problems: &[Problem]) -> String {
    problems
        .iter()
        .map(|p| format!("  - {p}"))
        .collect::<Vec<_>>()
        .join("\n")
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

    /// Every rule this scenario breaks, one entry per problem.
    pub fn validate(&self) -> Vec<Problem> {
        let mut v = Validator::default();
        if self.name.trim().is_empty() {
            v.problem("name", "must not be empty");
        } else if !self
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
        {
            v.problem(
                "name",
                "may hold only ASCII letters, digits, '_', '-' and '.'",
            );
        }
        self.validate_timing(&mut v);
        self.validate_model(&mut v);
        self.validate_plant(&mut v);
        self.validate_estimator(&mut v);
        self.validate_controller(&mut v);
        v.positive("metrics.settling_band", self.metrics.settling_band);
        v.positive("metrics.sliding_band", self.metrics.sliding_band);
        self.validate_pipeline(&mut v);
        v.problems
    }

    fn validate_pipeline(&self, v: &mut Validator) {
        let p = &self.pipeline;
        if v.positive("pipeline.deadline_fraction", p.deadline_fraction)
            && p.deadline_fraction > 1.0
        {
            v.problem(
                "pipeline.deadline_fraction",
                "must not exceed 1 (command k is due before tick k + 1)",
            );
        }
        if p.max_consecutive_misses == 0 {
            v.problem("pipeline.max_consecutive_misses", "must be at least 1");
        }
        v.finite("pipeline.safe_command", p.safe_command);
        if let Some(s) = &self.plant.saturation {
            if p.safe_command.is_finite() && !(s.u_min..=s.u_max).contains(&p.safe_command) {
                v.problem(
                    "pipeline.safe_command",
                    "must lie within plant.saturation [u_min, u_max]",
                );
            }
        }
        v.positive("pipeline.startup_timeout", p.startup_timeout);
        v.positive("pipeline.input_timeout", p.input_timeout);
        v.positive("pipeline.flush_interval", p.flush_interval);
        let roles = [
            ("plant", &self.processes.plant),
            ("estimator", &self.processes.estimator),
            ("controller", &self.processes.controller),
            ("logger", &self.processes.logger),
        ];
        for (role, process) in roles {
            let Some(p) = process else { continue };
            if let Some(cmd) = &p.command {
                if cmd.first().is_none_or(|c| c.trim().is_empty()) {
                    v.problem(
                        &format!("processes.{role}.command"),
                        "must name a program as its first element",
                    );
                }
            }
            if let Some(t) = p.input_timeout {
                v.positive(&format!("processes.{role}.input_timeout"), t);
            }
            if p.restart == RestartPolicy::OnFailure {
                let key = format!("processes.{role}.restart");
                if !matches!(role, "estimator" | "controller") {
                    v.problem(
                        &key,
                        &format!("\"on-failure\" is for the estimator and the controller; the {role} cannot be restarted within a run (the plant is the clock, the logger the record)"),
                    );
                } else if self.pipeline.mode != ClockMode::Realtime {
                    v.problem(
                        &key,
                        "\"on-failure\" needs pipeline.mode = \"realtime\": in lockstep the period in flight is lost with the process and the plant waits for it forever",
                    );
                }
                if p.max_restarts == 0 {
                    v.problem(
                        &format!("processes.{role}.max_restarts"),
                        "must be at least 1 with restart = \"on-failure\"",
                    );
                }
                let b = p.restart_backoff;
                if !(b.is_finite() && (0.0..=60.0).contains(&b)) {
                    v.problem(
                        &format!("processes.{role}.restart_backoff"),
                        &format!("must be between 0 and 60 s (got {b})"),
                    );
                }
            }
            match (role, p.wait) {
                ("logger", Some(WaitStrategy::Hybrid | WaitStrategy::Spin)) => v.problem(
                    &format!("processes.{role}.wait"),
                    "the logger waits by \"poll\" or \"event\" (it has no schedule to wake for)",
                ),
                (r, Some(WaitStrategy::Poll)) if r != "logger" => v.problem(
                    &format!("processes.{role}.wait"),
                    "\"poll\" is the logger's: a loop stage waits by \"event\", \"hybrid\" or \"spin\"",
                ),
                _ => {}
            }
            if let Some(x) = p.poll_us {
                let key = format!("processes.{role}.poll_us");
                if v.positive(&key, x) && x > 100_000.0 {
                    v.problem(
                        &key,
                        "must be at most 100 000 µs (a subscriber's buffer holds 4096 samples)",
                    );
                }
            }
            for (key, value) in [("prewake_us", p.prewake_us), ("spin_us", p.spin_us)] {
                if let Some(x) = value {
                    if v.non_negative(&format!("processes.{role}.{key}"), x)
                        && x * 1e-6 > self.timing.ts
                    {
                        v.problem(
                            &format!("processes.{role}.{key}"),
                            "must not exceed one period timing.ts",
                        );
                    }
                }
            }
            if let Some(prio) = p.fifo_priority {
                if !(1..=99).contains(&prio) {
                    v.problem(
                        &format!("processes.{role}.fifo_priority"),
                        &format!("must be between 1 and 99 (got {prio})"),
                    );
                }
            }
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            for &cpu in &p.cpus {
                if cpu >= cores {
                    v.problem(
                        &format!("processes.{role}.cpus"),
                        &format!("CPU {cpu} does not exist (this machine has {cores})"),
                    );
                }
            }
        }
    }

    fn validate_timing(&self, v: &mut Validator) {
        let t = &self.timing;
        let ts_ok = v.positive("timing.ts", t.ts);
        let dur_ok = v.positive("timing.duration", t.duration);
        if ts_ok && dur_ok {
            if t.duration < t.ts {
                v.problem("timing.duration", "must be at least one period timing.ts");
            } else if t.duration / t.ts > 1e9 {
                v.problem(
                    "timing.duration",
                    "timing.duration / timing.ts must not exceed 1e9 periods",
                );
            }
        }
    }

    fn validate_model(&self, v: &mut Validator) {
        let m = &self.model;
        match &m.beam {
            Some(b) => {
                for (key, given) in [("k1", m.k1), ("k2", m.k2), ("g", m.g)] {
                    if given.is_some() {
                        v.problem(
                            &format!("model.{key}"),
                            "give either the coefficients k1, k2, g or [model.beam], not both",
                        );
                    }
                }
                v.non_negative("model.beam.alpha", b.alpha);
                v.non_negative("model.beam.beta", b.beta);
                v.nonzero("model.beam.lambda", b.lambda);
            }
            None => {
                let c = m.stated_coefficients().unwrap_or(Coefficients::PAPER);
                v.finite("model.k1", c.k1);
                v.finite("model.k2", c.k2);
                v.nonzero("model.g", c.g);
            }
        }
    }

    fn validate_plant(&self, v: &mut Validator) {
        let p = &self.plant;
        v.finite("plant.x0[0]", p.x0[0]);
        v.finite("plant.x0[1]", p.x0[1]);
        if p.substeps == 0 || p.substeps > 10_000 {
            v.problem("plant.substeps", "must be between 1 and 10000");
        }
        for (i, term) in p.disturbance.iter().enumerate() {
            v.finite(&format!("plant.disturbance[{i}].amplitude"), term.amplitude);
            v.finite(&format!("plant.disturbance[{i}].omega"), term.omega);
        }
        if let Some(s) = &p.saturation {
            let a = v.finite("plant.saturation.u_min", s.u_min);
            let b = v.finite("plant.saturation.u_max", s.u_max);
            if a && b && s.u_min >= s.u_max {
                v.problem(
                    "plant.saturation",
                    "u_min must be less than u_max (rule (18))",
                );
            }
        }
        v.non_negative("plant.noise.measurement_std", p.noise.measurement_std);
        v.non_negative("plant.noise.process_std[0]", p.noise.process_std[0]);
        v.non_negative("plant.noise.process_std[1]", p.noise.process_std[1]);
    }

    fn validate_estimator(&self, v: &mut Validator) {
        let e = &self.estimator;
        match e.kind {
            EstimatorKind::Measured => {
                if e.ekf.is_some() {
                    v.problem(
                        "estimator.ekf",
                        "is used only with estimator.kind = \"ekf\"; remove it or change the kind",
                    );
                }
                if let Some(k1) = e.k1 {
                    v.finite("estimator.k1", k1);
                }
            }
            EstimatorKind::Ekf => {
                if e.k1.is_some() {
                    v.problem(
                        "estimator.k1",
                        "is used only with estimator.kind = \"measured\"; the EKF starts from estimator.ekf.x0",
                    );
                }
                match &e.ekf {
                    None => v.problem(
                        "estimator.ekf",
                        "is required when estimator.kind = \"ekf\" (x0, p0, q, r)",
                    ),
                    Some(k) => {
                        for i in 0..3 {
                            v.finite(&format!("estimator.ekf.x0[{i}]"), k.x0[i]);
                            v.positive(&format!("estimator.ekf.p0[{i}]"), k.p0[i]);
                            v.non_negative(&format!("estimator.ekf.q[{i}]"), k.q[i]);
                        }
                        v.positive("estimator.ekf.r", k.r);
                    }
                }
            }
        }
    }

    fn validate_controller(&self, v: &mut Validator) {
        let c = &self.controller;
        let kind = c.kind.as_str();
        let needs_tsmc = matches!(c.kind, ControllerKind::Tsmc | ControllerKind::TsmcSaturated);
        let require = |v: &mut Validator, present: bool, needed: bool, key: &str| {
            if needed && !present {
                v.problem(
                    key,
                    &format!("is required when controller.kind = \"{kind}\""),
                );
            } else if !needed && present {
                v.problem(
                    key,
                    &format!("is not used when controller.kind = \"{kind}\"; remove it"),
                );
            }
        };
        require(v, c.observer.is_some(), needs_tsmc, "controller.observer");
        require(v, c.surface.is_some(), needs_tsmc, "controller.surface");
        require(
            v,
            c.tau.is_some(),
            c.kind == ControllerKind::TsmcSaturated,
            "controller.tau",
        );
        require(
            v,
            c.smc.is_some(),
            c.kind == ControllerKind::Smc,
            "controller.smc",
        );
        v.non_negative("controller.singularity_floor", c.singularity_floor);

        if let Some(o) = &c.observer {
            v.positive("controller.observer.k", o.k);
            v.positive("controller.observer.beta0", o.beta0);
            v.positive("controller.observer.epsilon", o.epsilon);
            v.odd_fraction("controller.observer", "p0", "q0", o.p0, o.q0);
            v.finite("controller.observer.z0", o.z0);
        }
        if let Some(s) = &c.surface {
            v.positive("controller.surface.alpha1", s.alpha1);
            v.positive("controller.surface.beta1", s.beta1);
            v.positive("controller.surface.delta", s.delta);
            v.positive("controller.surface.mu", s.mu);
            if v.odd_fraction("controller.surface", "p1", "q1", s.p1, s.q1) && 2 * s.p1 <= s.q1 {
                v.problem(
                    "controller.surface.p1",
                    &format!(
                        "p1/q1 = {}/{} must exceed 1/2 (Lemma 2, condition (50)) or the law is singular at x1 = 0",
                        s.p1, s.q1
                    ),
                );
            }
            v.odd_fraction("controller.surface", "p2", "q2", s.p2, s.q2);
        }
        if let Some(tau) = c.tau {
            v.positive("controller.tau", tau);
        }
        if let Some(s) = &c.smc {
            v.positive("controller.smc.upsilon", s.upsilon);
            v.positive("controller.smc.k", s.k);
            v.finite("controller.smc.k1_min", s.k1_min);
        }
    }
}

#[derive(Default)]
struct Validator {
    problems: Vec<Problem>,
}

impl Validator {
    fn problem(&mut self, key: &str, rule: &str) {
        self.problems.push(Problem {
            key: key.to_string(),
            rule: rule.to_string(),
        });
    }

    fn finite(&mut self, key: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.problem(key, &format!("must be a finite number (got {x})"));
            false
        }
    }

    fn positive(&mut self, key: &str, x: f64) -> bool {
        if !self.finite(key, x) {
            return false;
        }
        if x > 0.0 {
            true
        } else {
            self.problem(key, &format!("must be greater than 0 (got {x})"));
            false
        }
    }

    fn non_negative(&mut self, key: &str, x: f64) -> bool {
        if !self.finite(key, x) {
            return false;
        }
        if x >= 0.0 {
            true
        } else {
            self.problem(key, &format!("must not be negative (got {x})"));
            false
        }
    }

    fn nonzero(&mut self, key: &str, x: f64) -> bool {
        if !self.finite(key, x) {
            return false;
        }
        if x != 0.0 {
            true
        } else {
            self.problem(key, "must not be 0");
            false
        }
    }

    /// Odd positive integers `p < q` (section 3).
    fn odd_fraction(&mut self, section: &str, pk: &str, qk: &str, p: u32, q: u32) -> bool {
        let mut ok = true;
        for (k, x) in [(pk, p), (qk, q)] {
            if x == 0 || x % 2 == 0 {
                self.problem(
                    &format!("{section}.{k}"),
                    &format!("must be an odd positive integer (got {x})"),
                );
                ok = false;
            }
        }
        if ok && p >= q {
            self.problem(
                &format!("{section}.{pk}"),
                &format!("{pk} must be less than {qk} (got {p}/{q})"),
            );
            ok = false;
        }
        ok
    }
}

#[cfg(test)]
mod tests;
