//! The science sections of a scenario: timing, the model, the plant, the
//! estimator, the controller and the metrics, as the paper states them.

use serde::{Deserialize, Serialize};

use crate::model::Coefficients;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    /// Control period `Ts` in (dimensionless) seconds.
    pub ts: f64,
    /// Simulated time to run.
    pub duration: f64,
}

impl Timing {
    /// Number of control periods in `duration` (rounded to the nearest period).
    pub fn steps(&self) -> u64 {
        (self.duration / self.ts).round() as u64
    }
}

/// Either the paper's stated coefficients (the default) or the beam parameters
/// from which (44)-(46) compute them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k2: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub g: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beam: Option<BeamParameters>,
}

/// Dimensionless parameters of the nonlocal strain gradient beam (37)-(38).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamParameters {
    /// Nonlocal parameter `α = ea / L`.
    pub alpha: f64,
    /// Strain gradient parameter `β = l_m / L`.
    pub beta: f64,
    /// Load scale `λ = 12 L^3 / (E A h^2 r)`.
    pub lambda: f64,
}

impl ModelConfig {
    /// The coefficients given directly, with the paper's value for any left out.
    /// `None` when the model is given as beam parameters.
    pub fn stated_coefficients(&self) -> Option<Coefficients> {
        if self.beam.is_some() {
            return None;
        }
        let p = Coefficients::PAPER;
        Some(Coefficients {
            k1: self.k1.unwrap_or(p.k1),
            k2: self.k2.unwrap_or(p.k2),
            g: self.g.unwrap_or(p.g),
        })
    }

    /// The beam's shape for scaling mode 1 to other modes: its parameters,
    /// or the local beam (`α = β = 0`) when the coefficients are stated.
    pub fn shape(&self) -> BeamParameters {
        self.beam.unwrap_or(BeamParameters {
            alpha: 0.0,
            beta: 0.0,
            lambda: 1.0,
        })
    }

    /// The N-mode plant of `modes`, mode 1 being [`ModelConfig::coefficients`].
    pub fn modal(&self, modes: &BeamModes) -> crate::galerkin::ModalCoefficients {
        crate::galerkin::ModalCoefficients::new(&self.coefficients(), &self.shape(), modes)
    }

    /// The coefficients the plant and the nominal model use: stated, or
    /// computed from beam parameters by (44)-(46).
    pub fn coefficients(&self) -> Coefficients {
        match &self.beam {
            Some(beam) => crate::galerkin::coefficients(beam),
            None => self.stated_coefficients().unwrap_or(Coefficients::PAPER),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Initial state `[x1, x2]`.
    pub x0: [f64; 2],
    /// RK4 substeps per control period; the command is held over all of them.
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// The disturbance `d(t)` as a sum of terms.
    #[serde(default)]
    pub disturbance: Vec<DisturbanceTerm>,
    /// Non-symmetric input saturation (18); absent means no limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saturation: Option<Saturation>,
    #[serde(default)]
    pub noise: NoiseConfig,
    /// How much of the beam the plant simulates: the paper's one mode, or
    /// more (issue of spillover); absent means the paper's (47).
    #[serde(default)]
    pub beam: BeamModes,
}

fn default_substeps() -> u32 {
    10
}

/// The most modes the plant simulates (the truth sample's modal block).
pub const MAX_MODES: usize = 8;

/// The plant's Galerkin expansion `w(x, t) = Σ Q_n(t) sin(nπx)`, `n = 1..=modes`,
/// with the force at `actuator_at` and the sensor at `sensor_at` (fractions
/// of the span). Estimator and controller stay designed on mode 1.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamModes {
    /// Number of modes, 1 to [`MAX_MODES`].
    #[serde(default = "one_mode")]
    pub modes: usize,
    /// Where the force acts, in (0, 1); the paper's mid-span is 0.5.
    #[serde(default = "mid_span")]
    pub actuator_at: f64,
    /// Where the deflection is measured, in (0, 1).
    #[serde(default = "mid_span")]
    pub sensor_at: f64,
    /// What the plant reports as `y`.
    #[serde(default)]
    pub output: BeamOutput,
}

/// The measured output of a multi-mode beam.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeamOutput {
    /// The deflection `w(sensor_at)` (and its rate as `x2`): what a sensor sees.
    #[default]
    Deflection,
    /// Mode 1's amplitude `Q_1` (and `Q̇_1`): the paper's `y = x1` taken literally.
    Mode1,
}

fn one_mode() -> usize {
    1
}

fn mid_span() -> f64 {
    0.5
}

impl Default for BeamModes {
    fn default() -> Self {
        BeamModes {
            modes: one_mode(),
            actuator_at: mid_span(),
            sensor_at: mid_span(),
            output: BeamOutput::default(),
        }
    }
}

impl BeamModes {
    /// The paper's one mode with force and sensor at mid-span: today's (47).
    pub fn is_paper(&self) -> bool {
        *self == BeamModes::default()
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceShape {
    /// `a sin(ω t)`
    Sin,
    /// `a sin(ω sqrt(t + 1))`
    SinSqrt,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceTerm {
    pub shape: DisturbanceShape,
    pub amplitude: f64,
    pub omega: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Saturation {
    pub u_min: f64,
    pub u_max: f64,
}

/// Simulated noise (our reading of (54)-(55), see README): per sample,
/// `y = x1 + v` with `v ~ N(0, measurement_std²)`, and after each period the
/// state receives `w_i ~ N(0, process_std[i]²)` on `x1` and on `x2`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    #[serde(default)]
    pub measurement_std: f64,
    #[serde(default)]
    pub process_std: [f64; 2],
    #[serde(default)]
    pub seed: u64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// The states are measured; `K1` is taken as known.
    Measured,
    /// Extended Kalman filter on `[x1, x2, K1]` from the noisy output.
    Ekf,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorConfig {
    pub kind: EstimatorKind,
    /// `measured` only: the stiffness the controller assumes (default: the model's K1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ekf: Option<EkfConfig>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EkfConfig {
    /// Initial estimate `[x1, x2, K1]`.
    pub x0: [f64; 3],
    /// Diagonal of the initial covariance `P0`.
    pub p0: [f64; 3],
    /// Diagonal of the process covariance `Q`.
    pub q: [f64; 3],
    /// Measurement variance `R`.
    pub r: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Observer (6)-(8) with the nonsingular TSMC (15).
    Tsmc,
    /// Compound-disturbance observer (21)-(23) with the saturated law (19) + (24).
    TsmcSaturated,
    /// Conventional SMC (57)-(60).
    Smc,
}

impl ControllerKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            ControllerKind::Tsmc => "tsmc",
            ControllerKind::TsmcSaturated => "tsmc_saturated",
            ControllerKind::Smc => "smc",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub kind: ControllerKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<ObserverGains>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface: Option<SurfaceGains>,
    /// `tsmc_saturated` only: `τ` of (19).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tau: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smc: Option<SmcGains>,
    /// Floor on `|x1|` in the singular term `β1 d/dt sig(x1)^(p1/q1)` (ERRATA 5);
    /// 0 disables it.
    #[serde(default = "default_singularity_floor")]
    pub singularity_floor: f64,
}

fn default_singularity_floor() -> f64 {
    1e-6
}

/// Disturbance observer gains of (6)-(8) / (21)-(23).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserverGains {
    pub k: f64,
    pub beta0: f64,
    pub epsilon: f64,
    pub p0: u32,
    pub q0: u32,
    /// Initial value of the observer's internal state `z` (the paper leaves it open).
    #[serde(default)]
    pub z0: f64,
}

/// Sliding surface and reaching law gains of (13), (15).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SurfaceGains {
    pub alpha1: f64,
    pub beta1: f64,
    pub delta: f64,
    pub mu: f64,
    pub p1: u32,
    pub q1: u32,
    pub p2: u32,
    pub q2: u32,
}

/// Conventional SMC gains of (57)-(60).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcGains {
    /// `Υ` of the surface `s = ė + Υ e`.
    pub upsilon: f64,
    /// Switching gain `K` (≥ η > 0).
    pub k: f64,
    /// Lower bound `K1min` of the uncertain stiffness.
    pub k1_min: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsConfig {
    /// `t_s` is the first sample time after which `|x1|` stays within this band.
    #[serde(default = "default_settling_band")]
    pub settling_band: f64,
    /// Band within which a sliding variable (`s`, `s2`) counts as having reached zero.
    #[serde(default = "default_sliding_band")]
    pub sliding_band: f64,
    /// Noise seeds of a noisy scenario's Monte Carlo in `supervisor table2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monte_carlo: Option<u64>,
}

fn default_settling_band() -> f64 {
    1e-3
}

fn default_sliding_band() -> f64 {
    1e-2
}

impl Default for MetricsConfig {
    fn default() -> Self {
        MetricsConfig {
            settling_band: default_settling_band(),
            sliding_band: default_sliding_band(),
            monte_carlo: None,
        }
    }
}
