//! Seeded measurement and process noise. ChaCha8 is used because its stream
//! for a given seed is fixed by its specification, unlike `StdRng`, so a seed
//! reproduces a run across platforms and releases.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use nbeam_shared::config::NoiseConfig;

#[derive(Clone, Debug)]
pub struct Noise {
    rng: ChaCha8Rng,
    measurement_std: f64,
    process_std: [f64; 2],
}

impl Noise {
    pub fn new(cfg: &NoiseConfig) -> Noise {
        Noise {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            measurement_std: cfg.measurement_std,
            process_std: cfg.process_std,
        }
    }

    #[inline]
    fn draw(&mut self, std: f64) -> f64 {
        if std == 0.0 {
            0.0
        } else {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            std * z
        }
    }

    /// `v` for one measurement.
    #[inline]
    pub fn measurement(&mut self) -> f64 {
        self.draw(self.measurement_std)
    }

    /// `w` for one period, on `x1` and `x2`.
    #[inline]
    pub fn process(&mut self) -> [f64; 2] {
        let a = self.draw(self.process_std[0]);
        let b = self.draw(self.process_std[1]);
        [a, b]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_the_right_spread() {
        let cfg = NoiseConfig {
            measurement_std: 0.5,
            process_std: [0.0; 2],
            seed: 11,
        };
        let (mut a, mut b) = (Noise::new(&cfg), Noise::new(&cfg));
        let n = 20_000;
        let mut sum_sq = 0.0;
        for _ in 0..n {
            let (x, y) = (a.measurement(), b.measurement());
            assert_eq!(x.to_bits(), y.to_bits());
            sum_sq += x * x;
        }
        let std = (sum_sq / n as f64).sqrt();
        assert!((std - 0.5).abs() < 0.02, "sample std {std}");
        assert_eq!(a.process(), [0.0, 0.0]);
    }
}
