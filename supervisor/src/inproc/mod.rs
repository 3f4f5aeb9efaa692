//! The closed loop in one process: plant → estimator → controller at period
//! `Ts`, in the order the pipeline uses (measurement k, estimate k, command k
//! applied over `[t_k, t_{k+1})`). A step allocates nothing. [`lanes`] runs
//! several trials of one scenario side by side with the same bits.

pub mod lanes;

use nbeam_controller::{Controller, ControllerCounters, MissingSection};
use nbeam_estimator::{Estimator, MissingEkfSection};
use nbeam_logger::{Metrics, MetricsAccumulator, MetricsSpec};
use nbeam_plant::modal::ModalState;
use nbeam_plant::simulated::{PlantCounters, Truth};
use nbeam_plant::{Applied, SimulatedPlant};
use nbeam_shared::record::{CommandOut, EstimateOut, MeasurementIn, StepRecord};
use nbeam_shared::{Coefficients, Scenario, TrajectoryDigest};

/// A scenario whose stages could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Controller(#[from] MissingSection),
    #[error(transparent)]
    Estimator(#[from] MissingEkfSection),
}

/// What a period decided before its integration.
#[derive(Clone, Copy, Debug)]
struct Period {
    measurement: MeasurementIn,
    truth: Truth,
    estimate: EstimateOut,
    command: CommandOut,
    applied: Applied,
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
        let period = self.decide();
        let x = self.plant.integrate(period.applied.u);
        self.conclude(period, x)
    }

    /// The plant, for what only it knows (every mode of a multi-mode beam).
    pub fn plant(&self) -> &SimulatedPlant {
        &self.plant
    }

    /// The period up to the integration: measurement, estimate, command and
    /// the input the plant applies.
    #[inline]
    fn decide(&mut self) -> Period {
        let (measurement, truth) = self.plant.measure();
        let estimate = self.estimator.step(&measurement);
        let command = self.controller.step(&estimate);
        let applied = self.plant.limit(command.u);
        Period {
            measurement,
            truth,
            estimate,
            command,
            applied,
        }
    }

    /// The period after the integration to `x`: the plant moves on and the
    /// record is fed to the metrics and the digest.
    #[inline]
    fn conclude(&mut self, p: Period, x: ModalState) -> StepRecord {
        let record = self.conclude_undigested(p, x);
        self.metrics.digest_mut().push(&record);
        record
    }

    /// [`ClosedLoop::conclude`] but for the digest.
    #[inline]
    fn conclude_undigested(&mut self, p: Period, x: ModalState) -> StepRecord {
        self.plant.complete(x, p.applied);
        let record = StepRecord {
            seq: p.measurement.seq,
            t: p.measurement.t,
            x: p.truth.x,
            d: p.truth.d,
            y: p.measurement.y,
            x_hat: p.estimate.x_hat,
            k1_hat: p.estimate.k1_hat,
            u_c: p.command.u,
            u: p.applied.u,
            d_hat: p.command.d_hat,
            s: p.command.s,
            s2: p.command.s2,
        };
        self.metrics.push_except_digest(&record);
        self.last_estimate = p.estimate;
        self.last_command = p.command;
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
