//! The simulated beam as a plant stage: it produces measurement `k` at
//! `t_k = k Ts` and applies command `k` over `[t_k, t_{k+1})`.

use nbeam_shared::config::Scenario;
use nbeam_shared::record::MeasurementIn;
use nbeam_shared::Coefficients;

use nbeam_shared::galerkin::ModalCoefficients;

use crate::disturbance::Grid;
use crate::dynamics::integrate_period;
use crate::modal::{self, ModalState};
use crate::noise::Noise;
use crate::{Disturbance, Limits};

/// What only a simulation knows at `t_k`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Truth {
    pub seq: u64,
    pub t: f64,
    /// Mode 1's `[Q_1, Q̇_1]`, the paper's `[x1, x2]`.
    pub x: [f64; 2],
    pub d: f64,
    /// Every simulated mode (mode 1 repeated), `modes` of them.
    pub modal: ModalState,
    pub modes: usize,
}

/// The command the plant applied for one period, after its own limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Applied {
    pub u: f64,
    /// The saturation (18) acted.
    pub limited: bool,
    /// The request was not a finite number; the safe command was applied.
    pub replaced: bool,
}

/// Counts of what the plant corrected.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlantCounters {
    pub saturated: u64,
    pub non_finite_replaced: u64,
}

#[derive(Clone, Debug)]
pub struct SimulatedPlant {
    coefficients: Coefficients,
    /// `None` for the paper's beam, (47) itself.
    modal: Option<ModalCoefficients>,
    disturbance: Disturbance,
    limits: Limits,
    noise: Noise,
    ts: f64,
    substeps: u32,
    safe_command: f64,
    k: u64,
    x: ModalState,
    u_applied_prev: f64,
    counters: PlantCounters,
    /// `d` of the current period when it is not tabulated.
    scratch: Vec<f64>,
}

impl SimulatedPlant {
    /// The beam of `scenario`, its disturbance read from the process's
    /// shared table for the scenario's run (see [`Disturbance::tabulated`]).
    pub fn new(scenario: &Scenario, coefficients: Coefficients) -> SimulatedPlant {
        let p = &scenario.plant;
        SimulatedPlant::with_disturbance(
            scenario,
            coefficients,
            Disturbance::tabulated(&p.disturbance, Grid::of_run(scenario)),
        )
    }

    /// The beam of `scenario` with `d(t)` given; [`SimulatedPlant::new`]
    /// with `Disturbance::new` evaluates it directly, with the same bits.
    pub fn with_disturbance(
        scenario: &Scenario,
        coefficients: Coefficients,
        disturbance: Disturbance,
    ) -> SimulatedPlant {
        let p = &scenario.plant;
        let mut scratch = vec![0.0; 1 + 2 * p.substeps as usize];
        disturbance.fill_period(0.0, scenario.timing.ts, p.substeps, &mut scratch);
        // Mode 1 is the plant's own coefficients (a robust trial's K1 among
        // them); the higher modes scale from it with the beam's shape.
        let modal = (!p.beam.is_paper())
            .then(|| ModalCoefficients::new(&coefficients, &scenario.model.shape(), &p.beam));
        SimulatedPlant {
            coefficients,
            modal,
            disturbance,
            limits: Limits::new(p.saturation.as_ref()),
            noise: Noise::new(&p.noise),
            ts: scenario.timing.ts,
            substeps: p.substeps,
            safe_command: scenario.pipeline.safe_command,
            k: 0,
            x: ModalState::mode1(p.x0),
            u_applied_prev: 0.0,
            counters: PlantCounters::default(),
            scratch,
        }
    }

    pub fn seq(&self) -> u64 {
        self.k
    }

    pub fn time(&self) -> f64 {
        self.k as f64 * self.ts
    }

    /// Mode 1's `[x1, x2]`.
    pub fn state(&self) -> [f64; 2] {
        self.x.x()
    }

    /// Every mode.
    pub fn modal_state(&self) -> ModalState {
        self.x
    }

    /// The N-mode beam, `None` for the paper's (47).
    pub fn modal(&self) -> Option<&ModalCoefficients> {
        self.modal.as_ref()
    }

    /// How many modes are simulated.
    pub fn modes(&self) -> usize {
        self.modal.as_ref().map_or(1, |m| m.modes)
    }

    pub fn counters(&self) -> PlantCounters {
        self.counters
    }

    pub fn coefficients(&self) -> &Coefficients {
        &self.coefficients
    }

    pub fn ts(&self) -> f64 {
        self.ts
    }

    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// `d` at `t_k`, tabulated or evaluated.
    fn d_now(&self) -> f64 {
        match self.disturbance.table_period(self.k) {
            Some(d) => d[0],
            None => self.disturbance.at(self.time()),
        }
    }

    /// `d` where this period's RK4 samples it.
    #[inline]
    pub fn period_disturbance(&mut self) -> &[f64] {
        let t = self.time();
        disturbance_of(
            &self.disturbance,
            &mut self.scratch,
            self.k,
            t,
            self.ts,
            self.substeps,
        )
    }

    /// Measurement `k` (draws the measurement noise) and the truth beside it.
    pub fn measure(&mut self) -> (MeasurementIn, Truth) {
        let t = self.time();
        let sensed = match &self.modal {
            None => self.x.x(),
            Some(c) => modal::sensed(c, &self.x),
        };
        let y = sensed[0] + self.noise.measurement();
        let m = MeasurementIn {
            seq: self.k,
            t,
            y,
            x_measured: [y, sensed[1]],
            u_applied_prev: self.u_applied_prev,
        };
        let truth = Truth {
            seq: self.k,
            t,
            x: self.x.x(),
            d: self.d_now(),
            modal: self.x,
            modes: self.modes(),
        };
        (m, truth)
    }

    /// Apply `u_c` over `[t_k, t_{k+1})` and move to `k + 1`.
    #[inline]
    pub fn advance(&mut self, u_c: f64) -> Applied {
        let applied = self.limit(u_c);
        let x = self.integrate(applied.u);
        self.complete(x, applied);
        applied
    }

    /// The state one period on with `u` applied, the plant left where it is.
    #[inline]
    pub fn integrate(&mut self, u: f64) -> ModalState {
        let (x, ts, n, t) = (self.x, self.ts, self.substeps, self.time());
        let d = disturbance_of(&self.disturbance, &mut self.scratch, self.k, t, ts, n);
        match &self.modal {
            None => ModalState::mode1(integrate_period(&self.coefficients, x.x(), ts, n, u, d)),
            Some(m) => modal::integrate_period(m, x, ts, n, u, d),
        }
    }

    /// The input the plant applies for a request `u_c`: saturated, or the
    /// safe command for a non-finite request; counted.
    #[inline]
    pub fn limit(&mut self, u_c: f64) -> Applied {
        let applied = if u_c.is_finite() {
            let (u, limited) = self.limits.apply(u_c);
            Applied {
                u,
                limited,
                replaced: false,
            }
        } else {
            Applied {
                u: self.limits.apply(self.safe_command).0,
                limited: false,
                replaced: true,
            }
        };
        self.counters.saturated += u64::from(applied.limited);
        self.counters.non_finite_replaced += u64::from(applied.replaced);
        applied
    }

    /// End the period with the integrated state `x`: add the process noise
    /// and move to `k + 1`.
    #[inline]
    pub fn complete(&mut self, mut x: ModalState, applied: Applied) {
        let w = self.noise.process();
        x.q[0] += w[0];
        x.v[0] += w[1];
        self.x = x;
        self.u_applied_prev = applied.u;
        self.k += 1;
    }
}

/// `d` of period `k` (from `t`) where RK4 samples it: tabulated, or
/// evaluated into `scratch`.
#[inline]
fn disturbance_of<'a>(
    disturbance: &'a Disturbance,
    scratch: &'a mut [f64],
    k: u64,
    t: f64,
    ts: f64,
    substeps: u32,
) -> &'a [f64] {
    match disturbance.table_period(k) {
        Some(d) => d,
        // Without terms the scratch was filled once, at construction.
        None if disturbance.is_zero() => scratch,
        None => {
            disturbance.fill_period(t, ts, substeps, scratch);
            scratch
        }
    }
}
