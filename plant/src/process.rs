//! The simulated beam as the pipeline's plant process: the actuator library
//! (`nbeam-actuator`) around [`SimulatedBeam`], so the simulation follows
//! the one implementation of the actuator contract that drivers of real
//! hardware use.

use nbeam_actuator::{Hardware, HardwareError, Reading, Truth};
use nbeam_shared::node::NodeArgs;
use nbeam_shared::Scenario;

use crate::SimulatedPlant;

pub use nbeam_actuator::ROLE;

/// The simulated beam as a piece of hardware: `read` measures (drawing the
/// measurement noise), `write` integrates one period with the command
/// after the saturation (18).
pub struct SimulatedBeam {
    plant: SimulatedPlant,
    truth: Truth,
}

impl SimulatedBeam {
    pub fn new(scenario: &Scenario) -> SimulatedBeam {
        SimulatedBeam {
            plant: SimulatedPlant::new(scenario, scenario.model.coefficients()),
            truth: Truth::default(),
        }
    }
}

impl Hardware for SimulatedBeam {
    fn name(&self) -> &str {
        "simulated beam"
    }

    fn read(&mut self, _k: u64, _t: f64) -> Result<Reading, HardwareError> {
        let (m, truth) = self.plant.measure();
        self.truth = Truth {
            x: truth.x,
            d: truth.d,
            q: truth.modal.q,
            q_dot: truth.modal.v,
            modes: truth.modes as u32,
        };
        Ok(Reading {
            y: m.y,
            x_measured: m.x_measured,
        })
    }

    fn write(&mut self, u: f64) -> Result<f64, HardwareError> {
        Ok(self.plant.advance(u).u)
    }

    fn truth(&self) -> Option<Truth> {
        Some(self.truth)
    }

    fn has_truth(&self) -> bool {
        true
    }
}

/// The plant process: the simulated beam in the actuator's loop.
pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    nbeam_actuator::run_process(args, |scenario| Ok(SimulatedBeam::new(scenario)))
}
