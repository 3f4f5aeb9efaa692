//! The supervisor's library: building a scenario's stages, the in-process
//! closed loop that the tuner and the tests reuse, the embedded paper
//! scenarios, and the run summary.

pub mod inproc;
pub mod monte_carlo;
pub mod node_dispatch;
pub mod pipeline;
pub mod remote;
pub mod scenarios;
pub mod spillover;
pub mod summary;
pub mod table2;

use nbeam_shared::{Coefficients, Scenario};

/// The coefficients the plant and the nominal model use: stated, or computed
/// from beam parameters by (44)-(46).
pub fn coefficients(scenario: &Scenario) -> Coefficients {
    scenario.model.coefficients()
}
