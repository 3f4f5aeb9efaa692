//! A noisy scenario's metrics as a Monte Carlo over noise seeds: one seed is
//! one draw of a random variable, so a noisy row of Table 2 is given as the
//! mean, standard deviation and 5 % / 95 % quantiles of each metric over
//! `n` seeds (`supervisor table2 --mc N`, `[metrics] monte_carlo = N`),
//! run in parallel.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde_json::{json, Value};

use nbeam_logger::Metrics;
use nbeam_shared::Scenario;

use crate::inproc;

/// Seeds when neither the command line nor the scenario names a number.
pub const DEFAULT_SEEDS: u64 = 20;

/// The spread of one metric over the seeds where it is defined.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    pub mean: f64,
    /// Sample standard deviation (n − 1); 0 for one value.
    pub sd: f64,
    /// Quantiles by linear interpolation between order statistics
    /// (Hyndman and Fan's type 7, NumPy's default).
    pub p5: f64,
    pub p95: f64,
    /// Seeds in which the metric was defined (`t_s` is not where the run
    /// does not settle).
    pub n: usize,
}

/// The spread of `values`; `None` when there are none.
pub fn spread(values: &[f64]) -> Option<Spread> {
    if values.is_empty() {
        return None;
    }
    let n = values.len();
    let mean = values.iter().sum::<f64>() / n as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0).max(1.0);
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    Some(Spread {
        mean,
        sd: var.sqrt(),
        p5: quantile(&sorted, 0.05),
        p95: quantile(&sorted, 0.95),
        n,
    })
}

/// Quantile `q` of `sorted` (ascending, not empty), type 7.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Every metric of Table 2 a run gives, by name; those it does not define
/// are left out.
fn values_of(m: &Metrics) -> Vec<(&'static str, f64)> {
    let mut v = vec![
        ("u_l2", m.u_l2),
        ("u_inf", m.u_inf),
        ("u_rms", m.u_rms),
        ("uc_l2", m.uc_l2),
        ("uc_inf", m.uc_inf),
        ("uc_rms", m.uc_rms),
        ("ey_l2", m.ey_l2),
        ("ey_inf", m.ey_inf),
        ("ey_rms", m.ey_rms),
    ];
    let optional = [
        ("ex_l2", m.ex_l2),
        ("ex_inf", m.ex_inf),
        ("ex_rms", m.ex_rms),
        ("settling_time", m.settling_time),
    ];
    v.extend(optional.into_iter().filter_map(|(k, x)| x.map(|x| (k, x))));
    v
}

/// A scenario's metrics over noise seeds `1..=seeds`.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarlo {
    pub seeds: u64,
    pub metrics: BTreeMap<&'static str, Spread>,
}

impl MonteCarlo {
    /// Run `scenario` with noise seeds `1..=seeds` in parallel.
    pub fn run(scenario: &Scenario, seeds: u64) -> anyhow::Result<MonteCarlo> {
        let runs: Vec<Metrics> = (1..=seeds)
            .into_par_iter()
            .map(|seed| {
                let mut s = scenario.clone();
                s.plant.noise.seed = seed;
                inproc::run(&s)
                    .map(|o| o.metrics)
                    .map_err(anyhow::Error::from)
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(MonteCarlo::of(seeds, &runs))
    }

    /// The spreads of `runs`' metrics.
    pub fn of(seeds: u64, runs: &[Metrics]) -> MonteCarlo {
        let mut by_name: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
        for m in runs {
            for (name, x) in values_of(m) {
                by_name.entry(name).or_default().push(x);
            }
        }
        let metrics = by_name
            .into_iter()
            .filter_map(|(name, xs)| spread(&xs).map(|s| (name, s)))
            .collect();
        MonteCarlo { seeds, metrics }
    }

    /// `{<metric>: {mean, sd, p5, p95, n}}`.
    pub fn json(&self) -> Value {
        self.metrics
            .iter()
            .map(|(name, s)| {
                let v = json!({"mean": s.mean, "sd": s.sd, "p5": s.p5, "p95": s.p95, "n": s.n});
                (name.to_string(), v)
            })
            .collect::<serde_json::Map<_, _>>()
            .into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn quantiles_interpolate_between_order_statistics_as_numpy_does() {
        // numpy.percentile([1, 2, 3, 4, 10], [5, 95]) = [1.2, 8.8]
        let s = spread(&[4.0, 1.0, 10.0, 3.0, 2.0]).expect("values");
        assert!((s.p5 - 1.2).abs() < 1e-12, "{s:?}");
        assert!((s.p95 - 8.8).abs() < 1e-12, "{s:?}");
        assert_eq!(s.mean, 4.0);
        // sample variance: (9 + 4 + 1 + 0 + 36) / 4 = 12.5
        assert!((s.sd - 12.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.n, 5);
        assert_eq!(spread(&[]), None);
        let one = spread(&[2.5]).expect("one");
        assert_eq!((one.mean, one.sd, one.p5, one.p95), (2.5, 0.0, 2.5, 2.5));
    }

    proptest! {
        /// The quantiles lie in order within the values' range, around the
        /// mean's side of it; a constant sample has no spread (to rounding).
        #[test]
        fn spreads_are_ordered_and_bounded(xs in proptest::collection::vec(-1e6f64..1e6, 1..60)) {
            let s = spread(&xs).expect("values");
            let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(lo <= s.p5 && s.p5 <= s.p95 && s.p95 <= hi);
            prop_assert!(lo - 1e-6 <= s.mean && s.mean <= hi + 1e-6);
            prop_assert!(s.sd >= 0.0);
            let constant = spread(&vec![xs[0]; xs.len()]).expect("values");
            prop_assert_eq!((constant.p5, constant.p95), (xs[0], xs[0]));
            // The mean of equal values may differ from them in the last bit.
            prop_assert!(constant.sd <= 1e-12 * xs[0].abs().max(1.0), "{:?}", constant);
        }
    }
}
