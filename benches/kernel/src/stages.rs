//! The real step of each stage around the samples a transport carries.

use anyhow::Context;

use nbeam_controller::Controller;
use nbeam_estimator::Estimator;
use nbeam_plant::SimulatedPlant;
use nbeam_shared::samples::{Command, Estimate, Measurement, FLAG_END};
use nbeam_shared::Scenario;

use crate::FLAG_PROBE;

/// The simulated beam: measurement `k` at tick `k`, then command `k` (or
/// the previous one, held) over the period.
pub struct PlantStage {
    plant: SimulatedPlant,
    held: f64,
    u_applied: f64,
}

impl PlantStage {
    pub fn new(scenario: &Scenario) -> anyhow::Result<PlantStage> {
        Ok(PlantStage {
            plant: SimulatedPlant::new(scenario, scenario.model.coefficients()),
            held: scenario.pipeline.safe_command,
            u_applied: 0.0,
        })
    }

    /// Measurement `k`, stamped `stamp_ns`.
    pub fn measurement(&mut self, stamp_ns: u64) -> Measurement {
        let (m, _) = self.plant.measure();
        Measurement {
            seq: m.seq,
            t: m.t,
            stamp_ns,
            y: m.y,
            x_measured: m.x_measured,
            u_applied: self.u_applied,
            flags: 0,
            _pad: 0,
        }
    }

    /// Apply `u` over this period, or hold the last command without one.
    pub fn apply(&mut self, u: Option<f64>) {
        if let Some(u) = u {
            self.held = u;
        }
        self.u_applied = self.plant.advance(self.held).u;
    }

    /// The end marker, at the first tick not run.
    pub fn end(&mut self, stamp_ns: u64) -> Measurement {
        Measurement {
            flags: FLAG_END,
            ..self.measurement(stamp_ns)
        }
    }
}

/// The scenario's estimator (the EKF of section 5 in the default).
pub struct EstimatorStage(Estimator);

impl EstimatorStage {
    pub fn new(scenario: &Scenario) -> anyhow::Result<EstimatorStage> {
        Estimator::from_scenario(scenario, scenario.model.coefficients())
            .map(EstimatorStage)
            .context("estimator")
    }

    /// Estimate `k` from measurement `k`; a probe or the end marker is
    /// passed on with its flags and nothing stepped.
    pub fn handle(&mut self, m: &Measurement, stamp_ns: u64) -> Estimate {
        if m.flags & (FLAG_PROBE | FLAG_END) != 0 {
            return Estimate {
                seq: m.seq,
                stamp_ns,
                flags: m.flags,
                ..Estimate::default()
            };
        }
        Estimate::from_output(&self.0.step(&m.to_input()), stamp_ns)
    }
}

/// The scenario's controller (the saturated TSMC of section 4 in the default).
pub struct ControllerStage(Controller);

impl ControllerStage {
    pub fn new(scenario: &Scenario) -> anyhow::Result<ControllerStage> {
        Controller::from_scenario(scenario, scenario.model.coefficients())
            .map(ControllerStage)
            .context("controller")
    }

    /// Command `k` from estimate `k`; a probe or the end marker is passed on.
    pub fn handle(&mut self, e: &Estimate, stamp_ns: u64) -> Command {
        if e.flags & (FLAG_PROBE | FLAG_END) != 0 {
            return Command {
                seq: e.seq,
                stamp_ns,
                flags: e.flags,
                ..Command::default()
            };
        }
        Command::from_output(&self.0.step(&e.to_output()), stamp_ns)
    }
}
