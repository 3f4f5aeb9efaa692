//! Estimation stage: from measurement `k` to estimate `k`.

pub mod ekf;
pub mod measured;
pub mod process;

use nbeam_shared::config::{EstimatorKind, Scenario};
use nbeam_shared::record::{EstimateOut, MeasurementIn};
use nbeam_shared::Coefficients;

pub use ekf::Ekf;
pub use measured::Measured;

/// `estimator.kind = "ekf"` without its section.
#[derive(Debug, thiserror::Error)]
#[error("estimator.ekf is required when estimator.kind = \"ekf\"; validate the scenario first")]
pub struct MissingEkfSection;

/// The estimator chosen by a scenario.
#[derive(Clone, Debug)]
pub enum Estimator {
    Measured(Measured),
    Ekf(Ekf),
}

impl Estimator {
    /// Build the estimator a scenario names. Fails only for a scenario that
    /// skipped validation and lacks `[estimator.ekf]`.
    pub fn from_scenario(
        scenario: &Scenario,
        coefficients: Coefficients,
    ) -> Result<Estimator, MissingEkfSection> {
        let e = &scenario.estimator;
        match (e.kind, &e.ekf) {
            (EstimatorKind::Ekf, Some(cfg)) => Ok(Estimator::Ekf(Ekf::new(
                cfg,
                coefficients.nominal(),
                scenario.timing.ts,
            ))),
            (EstimatorKind::Ekf, None) => Err(MissingEkfSection),
            (EstimatorKind::Measured, _) => Ok(Estimator::Measured(Measured::new(
                e.k1.unwrap_or(coefficients.k1),
            ))),
        }
    }

    #[inline]
    pub fn step(&mut self, m: &MeasurementIn) -> EstimateOut {
        match self {
            Estimator::Measured(e) => e.step(m),
            Estimator::Ekf(e) => e.step(m),
        }
    }
}
