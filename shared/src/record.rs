//! What the three stages exchange within one control period, and the record
//! of one period that the logger keeps. The in-process simulator and the
//! pipeline produce the same records, so metrics and the trajectory digest are
//! computed by one piece of code for both.

/// Measurement `k`: what the plant (or a real actuator) reports at `t_k`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeasurementIn {
    pub seq: u64,
    pub t: f64,
    /// Output `y = x1 + v`.
    pub y: f64,
    /// Directly measured states, where the rig measures them (sections 7.1, 7.2, 7.4).
    pub x_measured: [f64; 2],
    /// The command the plant actually applied over `[t_{k-1}, t_k)`, after its limits.
    pub u_applied_prev: f64,
}

/// Estimate `k` of the states and the unknown stiffness.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimateOut {
    pub seq: u64,
    pub x_hat: [f64; 2],
    pub k1_hat: f64,
    /// Diagonal of the estimator's covariance (zeros for measured states).
    pub p_diag: [f64; 3],
}

/// Flags raised by the controller on a command.
pub mod command_flags {
    /// The `|x1|` floor of the singular term acted in this step (ERRATA 5).
    pub const SINGULARITY_FLOORED: u32 = 1 << 0;
    /// The law produced a non-finite value and the safe command was sent instead.
    pub const NON_FINITE_REPLACED: u32 = 1 << 1;
}

/// Command `k`: the controller's request for `[t_k, t_{k+1})`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandOut {
    pub seq: u64,
    /// The requested (unsaturated) input `u_c`.
    pub u: f64,
    /// The disturbance observer's estimate `d̂` (or `D̂` in the saturated law).
    pub d_hat: f64,
    /// The observer's auxiliary variable `s = z - x2`.
    pub s: f64,
    /// The terminal sliding variable `s2` (or SMC's `s`).
    pub s2: f64,
    pub flags: u32,
}

/// How many values of a record the trajectory digest takes.
pub const DIGEST_FIELDS: usize = 13;

/// One control period as logged: truth at `t_k` (NaN where no truth exists,
/// e.g. with a real actuator), the measurement, the estimate, and the command.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepRecord {
    pub seq: u64,
    pub t: f64,
    pub x: [f64; 2],
    pub d: f64,
    pub y: f64,
    pub x_hat: [f64; 2],
    pub k1_hat: f64,
    /// Requested command `u_c`.
    pub u_c: f64,
    /// Applied command `u` over `[t_k, t_{k+1})`.
    pub u: f64,
    pub d_hat: f64,
    pub s: f64,
    pub s2: f64,
}

impl StepRecord {
    /// Every value that the trajectory digest covers, in a fixed order.
    pub fn digest_fields(&self) -> [f64; DIGEST_FIELDS] {
        [
            self.t,
            self.x[0],
            self.x[1],
            self.d,
            self.y,
            self.x_hat[0],
            self.x_hat[1],
            self.k1_hat,
            self.u_c,
            self.u,
            self.d_hat,
            self.s,
            self.s2,
        ]
    }
}
