//! The samples exchanged through shared memory: the pipeline's ABI.
//!
//! Plain `#[repr(C)]` structs of 8-byte fields (and 4-byte flags with
//! explicit padding), no pointers, so that a C, C++ or Python process lays
//! them out byte for byte (see the tables in docs/pipeline.md). Each carries a stable
//! iceoryx2 type name; a peer must announce the same name, size and alignment
//! or iceoryx2 refuses the connection. Stamps are CLOCK_MONOTONIC
//! nanoseconds, comparable across the processes of one machine.

use iceoryx2::prelude::ZeroCopySend;

use crate::abi::{FlagDesc, SampleDesc, END_FLAG, INPUT_REJECTED_FLAG};
use crate::record::{command_flags, CommandOut, EstimateOut, MeasurementIn};
use crate::sample;

pub use crate::abi::{Described, ABI_VERSION};

/// Set on the last sample of a run on every topic: the producer stops after it.
pub const FLAG_END: u32 = 1 << END_FLAG.bit;

/// Set on an estimate or command that answers a rejected input (a non-finite
/// value, or a stamp earlier than the previous one): its values are not
/// computed from it, and a command so flagged carries the safe command.
pub const FLAG_INPUT_REJECTED: u32 = 1 << INPUT_REJECTED_FLAG.bit;

/// Bits of [`Measurement::flags`] below the end marker.
pub mod measurement_flags {
    /// The hardware's `read` failed or gave a non-finite value: `y` and
    /// `x_measured` are NaN and the estimator rejects the sample.
    pub const READ_FAULT: u32 = 1 << 0;
}

const MEASUREMENT_FLAGS: &[FlagDesc] = &[
    FlagDesc {
        bit: 0,
        name: "READ_FAULT",
        meaning: "the hardware's read failed or gave a non-finite value: y and x_measured are NaN",
    },
    END_FLAG,
];

sample! {
    /// Measurement `k`, published by the plant (or the actuator) at tick `k`.
    #[type_name("nbeam::Measurement")]
    #[topic("measurement")]
    #[flags(MEASUREMENT_FLAGS)]
    #[end_sample("seq = the number of periods run; the reading at that tick (the state the last command left); u_applied = the last command applied")]
    pub struct Measurement {
        /// Tick index `k`, from 0, +1 per period.
        #[unit("period k")]
        pub seq: u64,
        /// Plant time `t_k = k Ts`.
        #[unit("s")]
        pub t: f64,
        /// CLOCK_MONOTONIC when published.
        #[unit("ns")]
        pub stamp_ns: u64,
        /// Output `y = x1 + v`.
        #[unit("nondim.")]
        pub y: f64,
        /// Directly measured `[x1, x2]` where the rig measures them.
        #[unit("nondim.")]
        #[columns("x1_measured", "x2_measured")]
        pub x_measured: [f64; 2],
        /// The command the plant actually applied over `[t_{k-1}, t_k)`, after its limits (0 at k = 0).
        #[unit("nondim.")]
        pub u_applied: f64,
        /// `READ_FAULT` (bit 0), `FLAG_END` (bit 31).
        #[unit("bits")]
        pub flags: u32,
        /// Padding, 0.
        #[unit("")]
        pub _pad: u32,
    }
}

/// Bits of [`PlantTruth::flags`].
pub mod plant_flags {
    /// Command `k` missed its deadline; the previous command was held.
    pub const DEADLINE_MISSED: u32 = 1 << 0;
    /// Too many consecutive misses; the safe command was applied.
    pub const SAFE_COMMAND: u32 = 1 << 1;
    /// The saturation (18) limited the command.
    pub const SATURATED: u32 = 1 << 2;
    /// The command was not finite and was replaced.
    pub const NON_FINITE_REPLACED: u32 = 1 << 3;
}

const TRUTH_FLAGS: &[FlagDesc] = &[
    FlagDesc {
        bit: 0,
        name: "DEADLINE_MISSED",
        meaning: "command k missed its deadline: the previous command was held",
    },
    FlagDesc {
        bit: 1,
        name: "SAFE_COMMAND",
        meaning: "the safe command was applied (too many misses in a row, or a hardware fault)",
    },
    FlagDesc {
        bit: 2,
        name: "SATURATED",
        meaning: "the plant's limits changed the command",
    },
    FlagDesc {
        bit: 3,
        name: "NON_FINITE_REPLACED",
        meaning: "command k was not finite: the safe command was applied instead",
    },
    END_FLAG,
];

sample! {
    /// Truth at tick `k` (simulation only), published once command `k` is applied.
    #[type_name("nbeam::PlantTruth")]
    #[topic("truth")]
    #[flags(TRUTH_FLAGS)]
    #[end_sample("seq, t, x and d at the tick after the last period; u_applied = NaN, since no period follows it")]
    pub struct PlantTruth {
        /// Tick index `k`.
        #[unit("period k")]
        pub seq: u64,
        /// Plant time `t_k`.
        #[unit("s")]
        pub t: f64,
        /// CLOCK_MONOTONIC when published.
        #[unit("ns")]
        pub stamp_ns: u64,
        /// True `[x1, x2]` at `t_k`.
        #[unit("nondim.")]
        #[columns("x1", "x2")]
        pub x: [f64; 2],
        /// Disturbance `d(t_k)`.
        #[unit("nondim.")]
        pub d: f64,
        /// The command applied over `[t_k, t_{k+1})`, after the plant's limits.
        #[unit("nondim.")]
        pub u_applied: f64,
        /// `DEADLINE_MISSED` (1), `SAFE_COMMAND` (2), `SATURATED` (4), `NON_FINITE_REPLACED` (8), `FLAG_END` (bit 31).
        #[unit("bits")]
        pub flags: u32,
        /// How many modes the plant simulates (1 for the paper's beam): the valid entries of `q` and `q_dot`.
        #[unit("count")]
        pub modes: u32,
        /// Modal amplitudes `Q_1..Q_8` of `w(x, t) = Σ Q_n sin(nπx)` (`q[0]` = `x[0]`; 0 beyond `modes`).
        #[unit("nondim.")]
        #[columns("q1", "q2", "q3", "q4", "q5", "q6", "q7", "q8")]
        pub q: [f64; 8],
        /// Modal rates `Q̇_1..Q̇_8` (`q_dot[0]` = `x[1]`).
        #[unit("nondim.")]
        #[columns("q1_dot", "q2_dot", "q3_dot", "q4_dot", "q5_dot", "q6_dot", "q7_dot", "q8_dot")]
        pub q_dot: [f64; 8],
    }
}

// The truth's modal block holds every mode the plant can simulate.
const _: () = assert!(crate::config::MAX_MODES == 8);

const ESTIMATE_FLAGS: &[FlagDesc] = &[INPUT_REJECTED_FLAG, END_FLAG];

sample! {
    /// Estimate `k`, published by the estimator once measurement `k` is taken.
    #[type_name("nbeam::Estimate")]
    #[topic("estimate")]
    #[flags(ESTIMATE_FLAGS)]
    #[end_sample("seq = the end measurement's seq, stamp_ns, flags = FLAG_END; every other field 0")]
    pub struct Estimate {
        /// Tick index `k` of the measurement it answers.
        #[unit("period k")]
        pub seq: u64,
        /// CLOCK_MONOTONIC when published.
        #[unit("ns")]
        pub stamp_ns: u64,
        /// `[x̂1, x̂2]`.
        #[unit("nondim.")]
        #[columns("x1_hat", "x2_hat")]
        pub x_hat: [f64; 2],
        /// `K̂1`.
        #[unit("nondim.")]
        pub k1_hat: f64,
        /// Diagonal of the covariance `P` (zeros for measured states).
        #[unit("variance")]
        #[columns("p11", "p22", "p33")]
        pub p_diag: [f64; 3],
        /// `FLAG_INPUT_REJECTED` (bit 30), `FLAG_END` (bit 31).
        #[unit("bits")]
        pub flags: u32,
        /// Padding, 0.
        #[unit("")]
        pub _pad: u32,
    }
}

const COMMAND_FLAGS: &[FlagDesc] = &[
    FlagDesc {
        bit: command_flags::SINGULARITY_FLOORED.trailing_zeros(),
        name: "SINGULARITY_FLOORED",
        meaning: "the |x1| floor of the singular term acted (ERRATA 5)",
    },
    FlagDesc {
        bit: command_flags::NON_FINITE_REPLACED.trailing_zeros(),
        name: "NON_FINITE_REPLACED",
        meaning: "the law gave a non-finite value: the safe command was sent instead",
    },
    INPUT_REJECTED_FLAG,
    END_FLAG,
];

sample! {
    /// Command `k`, published by the controller once estimate `k` is taken.
    #[type_name("nbeam::Command")]
    #[topic("command")]
    #[flags(COMMAND_FLAGS)]
    #[end_sample("seq = the end measurement's seq, stamp_ns, flags = FLAG_END; every other field 0")]
    pub struct Command {
        /// Tick index `k` of the estimate it answers.
        #[unit("period k")]
        pub seq: u64,
        /// CLOCK_MONOTONIC when published.
        #[unit("ns")]
        pub stamp_ns: u64,
        /// Requested input `u_c` for `[t_k, t_{k+1})`, before the plant's limits.
        #[unit("nondim.")]
        pub u: f64,
        /// Disturbance estimate `d̂` (`D̂` in the saturated law).
        #[unit("nondim.")]
        pub d_hat: f64,
        /// Observer variable `s`.
        #[unit("nondim.")]
        pub s: f64,
        /// Sliding variable `s2` (SMC: its `s`).
        #[unit("nondim.")]
        pub s2: f64,
        /// `SINGULARITY_FLOORED` (1), `NON_FINITE_REPLACED` (2), `FLAG_INPUT_REJECTED` (bit 30), `FLAG_END` (bit 31).
        #[unit("bits")]
        pub flags: u32,
        /// Padding, 0.
        #[unit("")]
        pub _pad: u32,
    }
}

sample! {
    /// Progress of the plant, published about ten times a second (safe overflow in every mode: it never holds the plant back).
    #[type_name("nbeam::PlantStatus")]
    #[topic("status")]
    #[flags(&[])]
    #[end_sample("")]
    pub struct PlantStatus {
        /// The last period begun.
        #[unit("period k")]
        pub seq: u64,
        /// Its plant time.
        #[unit("s")]
        pub t: f64,
        /// Loop latency p99 so far.
        #[unit("ns")]
        pub loop_latency_p99_ns: u64,
        /// Deadline misses so far.
        #[unit("count")]
        pub deadline_misses: u64,
    }
}

/// `RunInfo::mode`.
pub mod run_modes {
    pub const LOCKSTEP: u32 = 0;
    pub const REALTIME: u32 = 1;
}

sample! {
    /// What a process joining a running pipeline needs to know, published by the supervisor before the start request and kept as history (`history_size = 1`): a late subscriber receives it on connecting.
    #[type_name("nbeam::RunInfo")]
    #[topic("run_info")]
    #[flags(&[])]
    #[end_sample("")]
    pub struct RunInfo {
        /// `ABI_VERSION` of the pipeline: the sample layouts and the actuator's C ABI.
        #[unit("version")]
        pub abi_version: u32,
        /// 0 lockstep, 1 real time.
        #[unit("mode")]
        pub mode: u32,
        /// The period `Ts`.
        #[unit("s")]
        pub ts: f64,
        /// Periods in the run (`timing.duration / Ts`).
        #[unit("periods")]
        pub steps: u64,
        /// Command `k` is due this long after tick `k` (real time).
        #[unit("ns")]
        pub deadline_ns: u64,
        /// Misses in a row before the safe command.
        #[unit("periods")]
        pub max_consecutive_misses: u32,
        /// 1 when the plant publishes `truth` (a simulation).
        #[unit("bool")]
        pub has_truth: u32,
        /// The safe command.
        #[unit("nondim.")]
        pub safe_command: f64,
    }
}

impl RunInfo {
    /// What a run of `scenario` is; `has_truth` when its plant is a simulation.
    pub fn of(scenario: &crate::Scenario, has_truth: bool) -> RunInfo {
        let p = &scenario.pipeline;
        let ts_ns = (scenario.timing.ts * 1e9).round();
        RunInfo {
            abi_version: ABI_VERSION,
            mode: match p.mode {
                crate::config::ClockMode::Lockstep => run_modes::LOCKSTEP,
                crate::config::ClockMode::Realtime => run_modes::REALTIME,
            },
            ts: scenario.timing.ts,
            steps: scenario.timing.steps(),
            deadline_ns: (p.deadline_fraction * ts_ns) as u64,
            max_consecutive_misses: p.max_consecutive_misses,
            has_truth: u32::from(has_truth),
            safe_command: p.safe_command,
        }
    }
}

const HEALTH_FLAGS: &[FlagDesc] = &[END_FLAG];

sample! {
    /// How one process is doing, published by every process of the run about once a second on `<prefix>/health/<role>` (history 1, safe overflow in every mode: a late subscriber receives the latest report, and a reader never holds the process back). The `*_window` fields and every percentile cover the last `window_ns`.
    #[type_name("nbeam::Health")]
    #[topic("health")]
    #[flags(HEALTH_FLAGS)]
    #[end_sample("the last report a process sends as it exits, flags = FLAG_END; its window runs from the previous report to the exit")]
    pub struct Health {
        /// Report number, from 0, +1 per report.
        #[unit("report")]
        pub seq: u64,
        /// CLOCK_MONOTONIC when published.
        #[unit("ns")]
        pub stamp_ns: u64,
        /// Length of the window that the `*_window` fields and all percentiles cover.
        #[unit("ns")]
        pub window_ns: u64,
        /// Samples handled since the process started.
        #[unit("count")]
        pub handled: u64,
        /// Samples handled in the window.
        #[unit("count")]
        pub handled_window: u64,
        /// Handling time (input taken to output published) p50 in the window; 0 when nothing was handled.
        #[unit("ns")]
        pub handling_p50_ns: u64,
        /// Handling time p99 in the window; 0 when nothing was handled.
        #[unit("ns")]
        pub handling_p99_ns: u64,
        /// The process's CPU time since it started (CLOCK_PROCESS_CPUTIME_ID).
        #[unit("ns")]
        pub cpu_ns: u64,
        /// Plant: periods run so far; 0 for the other roles.
        #[unit("periods")]
        pub periods: u64,
        /// Plant: loop latency (command `k` received minus measurement `k` sent) p50 in the window; 0 otherwise.
        #[unit("ns")]
        pub loop_latency_p50_ns: u64,
        /// Plant: loop latency p99 in the window; 0 otherwise.
        #[unit("ns")]
        pub loop_latency_p99_ns: u64,
        /// Plant: tick lateness (actual minus scheduled tick, real time) p99 in the window; 0 otherwise.
        #[unit("ns")]
        pub tick_lateness_p99_ns: u64,
        /// Plant: deadline misses so far; 0 otherwise.
        #[unit("count")]
        pub deadline_misses: u64,
        /// Plant: deadline misses in the window; 0 otherwise.
        #[unit("count")]
        pub deadline_misses_window: u64,
        /// How many times the supervisor restarted this role in this run.
        #[unit("count")]
        pub restarts: u32,
        /// The role: 0 plant, 1 estimator, 2 controller, 3 logger.
        #[unit("role")]
        pub role: u32,
        /// `FLAG_END` (bit 31) on the last report.
        #[unit("bits")]
        pub flags: u32,
        /// Padding, 0.
        #[unit("")]
        pub _pad: u32,
    }
}

/// Every sample type of the pipeline, in the order the tables list them.
pub const DESCRIPTIONS: [SampleDesc; 7] = [
    Measurement::DESC,
    PlantTruth::DESC,
    Estimate::DESC,
    Command::DESC,
    PlantStatus::DESC,
    RunInfo::DESC,
    Health::DESC,
];

impl Measurement {
    pub fn to_input(&self) -> MeasurementIn {
        MeasurementIn {
            seq: self.seq,
            t: self.t,
            y: self.y,
            x_measured: self.x_measured,
            u_applied_prev: self.u_applied,
        }
    }
}

impl Estimate {
    pub fn from_output(e: &EstimateOut, stamp_ns: u64) -> Estimate {
        Estimate {
            seq: e.seq,
            stamp_ns,
            x_hat: e.x_hat,
            k1_hat: e.k1_hat,
            p_diag: e.p_diag,
            flags: 0,
            _pad: 0,
        }
    }

    pub fn to_output(&self) -> EstimateOut {
        EstimateOut {
            seq: self.seq,
            x_hat: self.x_hat,
            k1_hat: self.k1_hat,
            p_diag: self.p_diag,
        }
    }
}

impl Command {
    pub fn from_output(c: &CommandOut, stamp_ns: u64) -> Command {
        Command {
            seq: c.seq,
            stamp_ns,
            u: c.u,
            d_hat: c.d_hat,
            s: c.s,
            s2: c.s2,
            flags: c.flags,
            _pad: 0,
        }
    }
}

#[cfg(test)]
mod tests;
