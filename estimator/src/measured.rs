//! Pass-through for rigs that measure both states (sections 7.1, 7.2, 7.4).

use nbeam_shared::record::{EstimateOut, MeasurementIn};

#[derive(Clone, Copy, Debug)]
pub struct Measured {
    k1: f64,
}

impl Measured {
    pub fn new(k1: f64) -> Measured {
        Measured { k1 }
    }

    #[inline]
    pub fn step(&mut self, m: &MeasurementIn) -> EstimateOut {
        EstimateOut {
            seq: m.seq,
            x_hat: m.x_measured,
            k1_hat: self.k1,
            p_diag: [0.0; 3],
        }
    }
}
