//! The closed loop in one process: plant → estimator → controller at period
//! `Ts`, in the order the pipeline uses (measurement k, estimate k, command k
//! applied over `[t_k, t_{k+1})`). A step allocates nothing.

use nbeam_controller::{Controller, ControllerCounters, MissingSection};
use nbeam_estimator::{Estimator, MissingEkfSection};
use nbeam_logger::{Metrics, MetricsAccumulator, MetricsSpec};
use nbeam_plant::simulated::PlantCounters;
use nbeam_plant::SimulatedPlant;
use nbeam_shared::record::{CommandOut, EstimateOut, StepRecord};
use nbeam_shared::{Coefficients, Scenario, TrajectoryDigest};

/// A scenario whose stages could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Controller(#[from] MissingSection),
    #[error(transparent)]
    Estimator(#[from] MissingEkfSection),
}

/// The three stages wired together, with the metrics fed as it goes.
#[derive(Clone, Debug)]
pub struct ClosedLoop {
    pub coefficients: Coefficients,
    plant: SimulatedPlant,
    estimator: Estimator,
    controller: Controller,
    metrics: MetricsAccumulator,
    last_estimate: EstimateOut,
    last_command: CommandOut,
}

impl ClosedLoop {
    pub fn new(scenario: &Scenario) -> Result<ClosedLoop, BuildError> {
        let coefficients = crate::coefficients(scenario);
        Ok(ClosedLoop {
            coefficients,
            plant: SimulatedPlant::new(scenario, coefficients),
            estimator: Estimator::from_scenario(scenario, coefficients)?,
            controller: Controller::from_scenario(scenario, coefficients)?,
            metrics: MetricsAccumulator::new(MetricsSpec::for_scenario(
                scenario,
                Some(coefficients.k1),
            )),
            last_estimate: EstimateOut::default(),
            last_command: CommandOut::default(),
        })
    }

    /// One control period.
    #[inline]
    pub fn step(&mut self) -> StepRecord {
        let (measurement, truth) = self.plant.measure();
        let estimate = self.estimator.step(&measurement);
        let command = self.controller.step(&estimate);
        let applied = self.plant.advance(command.u);
        let record = StepRecord {
            seq: measurement.seq,
            t: measurement.t,
            x: truth.x,
            d: truth.d,
            y: measurement.y,
            x_hat: estimate.x_hat,
            k1_hat: estimate.k1_hat,
            u_c: command.u,
            u: applied.u,
            d_hat: command.d_hat,
            s: command.s,
            s2: command.s2,
        };
        self.metrics.push(&record);
        self.last_estimate = estimate;
        self.last_command = command;
        record
    }

    pub fn finish(&self) -> RunOutcome {
        let x = self.plant.state();
        RunOutcome {
            steps: self.metrics.samples(),
            metrics: self.metrics.finish(),
            digest: self.metrics.digest(),
            final_state: FinalState {
                x1: x[0],
                x2: x[1],
                k1_hat: self.last_estimate.k1_hat,
            },
            plant: self.plant.counters(),
            controller: self.controller.counters(),
        }
    }
}

/// The state after the last period, as the logger reports it too.
pub use nbeam_logger::process::FinalState;

/// Everything a run reports.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    pub steps: u64,
    pub metrics: Metrics,
    pub digest: TrajectoryDigest,
    pub final_state: FinalState,
    pub plant: PlantCounters,
    pub controller: ControllerCounters,
}

/// Run a scenario for its whole duration, handing each record to `observe`.
pub fn run_with(
    scenario: &Scenario,
    mut observe: impl FnMut(&StepRecord),
) -> Result<RunOutcome, BuildError> {
    let mut l = ClosedLoop::new(scenario)?;
    for _ in 0..scenario.timing.steps() {
        let r = l.step();
        observe(&r);
    }
    Ok(l.finish())
}

/// Run a scenario for its whole duration.
pub fn run(scenario: &Scenario) -> Result<RunOutcome, BuildError> {
    run_with(scenario, |_| {})
}

/// Run a scenario and keep its trajectory.
pub fn run_recorded(scenario: &Scenario) -> Result<(RunOutcome, Vec<StepRecord>), BuildError> {
    let mut records = Vec::with_capacity(scenario.timing.steps() as usize);
    let outcome = run_with(scenario, |r| records.push(*r))?;
    Ok((outcome, records))
}
