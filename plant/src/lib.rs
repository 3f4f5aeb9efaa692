//! The truth side of the loop: what only a simulated beam has. Integration,
//! disturbance, input saturation and noise live here, never in the estimator
//! or the controller.

pub mod disturbance;
pub mod dynamics;
pub mod lanes;
pub mod modal;
pub mod noise;
pub mod process;
pub mod saturation;
pub mod simulated;

pub use disturbance::Disturbance;
pub use saturation::Limits;
pub use simulated::{Applied, SimulatedPlant};
