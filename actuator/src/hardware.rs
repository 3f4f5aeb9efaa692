//! What a piece of hardware supplies: a reading at each tick and a way to
//! apply a command. Everything else about the loop is the library's.

use nbeam_shared::config::MAX_MODES;
use nbeam_shared::samples::RunInfo;

/// What the hardware read at tick `k`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    /// The output `y`.
    pub y: f64,
    /// The measured `[x1, x2]` (a rig that measures only `y` repeats it
    /// as `x1` and gives its best `x2`).
    pub x_measured: [f64; 2],
}

impl Reading {
    /// Every value finite: anything else is a faulty reading.
    pub fn is_valid(&self) -> bool {
        self.y.is_finite() && self.x_measured.iter().all(|v| v.is_finite())
    }
}

/// What only a simulation knows at tick `k`: the true state and the
/// disturbance. Real hardware has none.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Mode 1's `[Q_1, Q̇_1]`, the paper's `[x1, x2]`.
    pub x: [f64; 2],
    pub d: f64,
    /// Every simulated mode's amplitude and rate; `modes` 0 means the
    /// paper's one mode, given by `x` alone.
    pub q: [f64; MAX_MODES],
    pub q_dot: [f64; MAX_MODES],
    pub modes: u32,
}

impl Truth {
    /// The modal block as published: `x` as mode 1 when no modes are given.
    pub fn modal_block(&self) -> (u32, [f64; MAX_MODES], [f64; MAX_MODES]) {
        if self.modes == 0 {
            let (mut q, mut q_dot) = ([0.0; MAX_MODES], [0.0; MAX_MODES]);
            q[0] = self.x[0];
            q_dot[0] = self.x[1];
            (1, q, q_dot)
        } else {
            (self.modes, self.q, self.q_dot)
        }
    }
}

/// A hardware call that failed: the driver's own words, or the status a C
/// callback returned.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct HardwareError(pub String);

impl HardwareError {
    pub fn new(message: impl Into<String>) -> HardwareError {
        HardwareError(message.into())
    }
}

/// The hardware side of the actuator, in the manner of ros2_control's
/// hardware interface: the library runs the loop and calls `read` at every
/// tick and `write` once per period; it never calls them concurrently.
pub trait Hardware {
    /// Named in messages and in the report.
    fn name(&self) -> &str;

    /// Called once, after the pipeline's start request and before tick 0.
    fn start(&mut self, _run: &RunInfo) -> Result<(), HardwareError> {
        Ok(())
    }

    /// The measurement at tick `k` (`t = k Ts`).
    fn read(&mut self, k: u64, t: f64) -> Result<Reading, HardwareError>;

    /// Apply `u` (finite: the library replaces anything else) over the
    /// coming period; returns what was actually applied after the
    /// hardware's own limits.
    fn write(&mut self, u: f64) -> Result<f64, HardwareError>;

    /// Apply the safe command: when commands stop coming, a command is not
    /// finite, or the hardware itself faulted. By default, `write(u_safe)`.
    fn safe(&mut self, u_safe: f64) -> Result<f64, HardwareError> {
        self.write(u_safe)
    }

    /// Called once at the end: after the last period, on the stop request,
    /// on SIGTERM/SIGINT, and before a failed run returns.
    fn stop(&mut self) {}

    /// A simulation's truth at the tick last read; `None` for real
    /// hardware, which then publishes no `truth` topic.
    fn truth(&self) -> Option<Truth> {
        None
    }

    /// Whether [`truth`](Hardware::truth) gives anything: decided once, as
    /// it decides which topics exist.
    fn has_truth(&self) -> bool {
        false
    }
}
