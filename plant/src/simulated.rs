//! The simulated beam as a plant stage: it produces measurement `k` at
//! `t_k = k Ts` and applies command `k` over `[t_k, t_{k+1})`.

use nbeam_shared::config::Scenario;
use nbeam_shared::record::MeasurementIn;
use nbeam_shared::Coefficients;

use crate::dynamics::integrate_period;
use crate::noise::Noise;
use crate::{Disturbance, Limits};

/// What only a simulation knows at `t_k`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Truth {
    pub seq: u64,
    pub t: f64,
    pub x: [f64; 2],
    pub d: f64,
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
    disturbance: Disturbance,
    limits: Limits,
    noise: Noise,
    ts: f64,
    substeps: u32,
    safe_command: f64,
    k: u64,
    x: [f64; 2],
    u_applied_prev: f64,
    counters: PlantCounters,
}

impl SimulatedPlant {
    pub fn new(scenario: &Scenario, coefficients: Coefficients) -> SimulatedPlant {
        let p = &scenario.plant;
        SimulatedPlant {
            coefficients,
            disturbance: Disturbance::new(&p.disturbance),
            limits: Limits::new(p.saturation.as_ref()),
            noise: Noise::new(&p.noise),
            ts: scenario.timing.ts,
            substeps: p.substeps,
            safe_command: scenario.pipeline.safe_command,
            k: 0,
            x: p.x0,
            u_applied_prev: 0.0,
            counters: PlantCounters::default(),
        }
    }

    pub fn seq(&self) -> u64 {
        self.k
    }

    pub fn time(&self) -> f64 {
        self.k as f64 * self.ts
    }

    pub fn state(&self) -> [f64; 2] {
        self.x
    }

    pub fn counters(&self) -> PlantCounters {
        self.counters
    }

    /// Measurement `k` (draws the measurement noise) and the truth beside it.
    pub fn measure(&mut self) -> (MeasurementIn, Truth) {
        let t = self.time();
        let y = self.x[0] + self.noise.measurement();
        let m = MeasurementIn {
            seq: self.k,
            t,
            y,
            x_measured: [y, self.x[1]],
            u_applied_prev: self.u_applied_prev,
        };
        let truth = Truth {
            seq: self.k,
            t,
            x: self.x,
            d: self.disturbance.at(t),
        };
        (m, truth)
    }

    /// Apply `u_c` over `[t_k, t_{k+1})` and move to `k + 1`.
    pub fn advance(&mut self, u_c: f64) -> Applied {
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
        let x = integrate_period(
            &self.coefficients,
            &self.disturbance,
            self.x,
            self.time(),
            self.ts,
            self.substeps,
            applied.u,
        );
        let w = self.noise.process();
        self.x = [x[0] + w[0], x[1] + w[1]];
        self.u_applied_prev = applied.u;
        self.k += 1;
        applied
    }
}
