//! The deployment sections of a scenario: the pipeline's clock and
//! deadlines, and each process's command line, wait and real-time options.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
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
    /// The logger also writes the per-topic CSV files and `trajectory.csv`
    /// as the run goes (else `supervisor export RUN --csv` makes them from
    /// `run.mcap` afterwards).
    #[serde(default)]
    pub csv: bool,
    /// The live stream (`[pipeline.live]`); absent: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveConfig>,
    /// The real-time profile of the loop processes in real time (see
    /// [`RtProfile`]).
    #[serde(default)]
    pub rt_profile: RtProfile,
    /// The leader's own host in `[hosts]`, when the run spans hosts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

/// The measured best set of real-time options for the plant, estimator and
/// controller in real time: SCHED_FIFO priorities 50, 49, 48, a
/// `/dev/cpu_dma_latency` request of 0 µs, locked memory and the short
/// timer slack. A role's own `[processes.<role>]` keys win over it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RtProfile {
    /// On where the process may use it (effective user root), else off.
    #[default]
    Auto,
    On,
    Off,
}

impl RtProfile {
    pub fn as_str(&self) -> &'static str {
        match self {
            RtProfile::Auto => "auto",
            RtProfile::On => "on",
            RtProfile::Off => "off",
        }
    }

    /// Whether the profile applies in this process.
    pub fn enabled(&self) -> bool {
        match self {
            RtProfile::On => true,
            RtProfile::Off => false,
            // SAFETY: geteuid has no preconditions and cannot fail.
            RtProfile::Auto => (unsafe { libc::geteuid() }) == 0,
        }
    }
}

/// The logger's Foxglove WebSocket server (docs/live.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveConfig {
    /// `host:port` to listen on. Loopback by default: any other address
    /// lets whoever reaches it read every sample of the run.
    #[serde(default = "default_live_listen")]
    pub listen: String,
    /// Messages queued per client; when it is full, new messages are
    /// dropped for that client and counted: a client that stalls never
    /// holds the logger back.
    #[serde(default = "default_live_backlog")]
    pub backlog: usize,
}

/// Where `supervisor run --live` listens when given no address.
pub const DEFAULT_LIVE_LISTEN: &str = "127.0.0.1:8765";

fn default_live_listen() -> String {
    DEFAULT_LIVE_LISTEN.to_string()
}
fn default_live_backlog() -> usize {
    4096
}

impl Default for LiveConfig {
    fn default() -> Self {
        LiveConfig {
            listen: default_live_listen(),
            backlog: default_live_backlog(),
        }
    }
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
            csv: false,
            live: None,
            rt_profile: RtProfile::default(),
            host: None,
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
    /// The host in `[hosts]` this process runs on (default: the leader's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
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
            host: None,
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
