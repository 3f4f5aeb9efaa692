//! Particle swarm optimisation of the observer and controller gains (the
//! paper's section 5 and Table 1), with the stabilisation time as the cost.
//!
//! * [`pso`]: the optimiser, generic over the cost, seeded and independent
//!   of the thread count;
//! * [`config`]: the `[tuning]` section of a scenario file and its validation;
//!   [`plan`]: the validated tuning the loop runs;
//! * [`space`]: which gains can be searched and how a point becomes a scenario;
//! * [`cost`]: the cost of a trial and its documented penalties;
//! * [`robust`]: a candidate's cost over noise seeds and plant stiffnesses;
//! * [`trial`]: one candidate in-process or as a whole lockstep pipeline;
//! * [`tune`]: the loop that joins them; [`output`]: what it writes.

pub mod config;
pub mod cost;
pub mod output;
pub mod plan;
pub mod pso;
pub mod resume;
pub mod robust;
pub mod slurm;
pub mod space;
pub mod trial;
pub mod tune;

pub use config::{LoadError, TuningConfig, TuningFile};
pub use cost::{CostModel, Evaluation, Status, Trial};
pub use plan::Plan;
pub use tune::{tune, Options, Report, TrialMode};

/// The example tuning file: section 7.1 with a search around the paper's gains.
pub const EXAMPLE: &str = include_str!("../../configs/tune-7.1-tsmc.toml");
/// Where [`EXAMPLE`] lives in the source tree.
pub const EXAMPLE_FILE: &str = "configs/tune-7.1-tsmc.toml";
