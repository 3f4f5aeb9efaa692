//! Table 2's norms, the settling time, Lemma 1 checks and the estimator's
//! error, computed on the fly with constant memory.
//!
//! Norms over the sample grid (`‖v‖₂ = sqrt(Σ v_k²)`) grow like `1/sqrt(Ts)`
//! (ERRATA 7), so each comes with its grid and with the grid-independent RMS
//! `sqrt(Σ v_k² / N)`.

use serde::{Deserialize, Serialize};

use nbeam_shared::config::{ControllerKind, EstimatorKind, Scenario};
use nbeam_shared::record::StepRecord;
use nbeam_shared::{Lemma1, TrajectoryDigest};

/// Edges of the time windows over which the `K1` estimate's error is reported.
const K1_WINDOW_EDGES: [f64; 6] = [0.0, 0.1, 1.0, 2.0, 5.0, 10.0];

/// What the accumulator needs to know about the run.
#[derive(Clone, Debug)]
pub struct MetricsSpec {
    pub ts: f64,
    pub settling_band: f64,
    pub sliding_band: f64,
    /// `e_x` is reported only where the states are estimated.
    pub estimated_states: bool,
    pub lemma_s2: Option<Lemma1>,
    pub lemma_observer: Option<Lemma1>,
    /// The true `K1`, where known, for the estimator's parameter error.
    pub k1_true: Option<f64>,
}

impl MetricsSpec {
    pub fn for_scenario(scenario: &Scenario, k1_true: Option<f64>) -> MetricsSpec {
        let c = &scenario.controller;
        let tsmc = c.kind != ControllerKind::Smc;
        let estimated = scenario.estimator.kind == EstimatorKind::Ekf;
        MetricsSpec {
            ts: scenario.timing.ts,
            settling_band: scenario.metrics.settling_band,
            sliding_band: scenario.metrics.sliding_band,
            estimated_states: estimated,
            lemma_s2: c.surface.as_ref().filter(|_| tsmc).map(Lemma1::for_surface),
            lemma_observer: c
                .observer
                .as_ref()
                .filter(|_| tsmc)
                .map(Lemma1::for_observer),
            k1_true: k1_true.filter(|_| estimated),
        }
    }
}

/// `‖·‖₂`, `‖·‖∞` and RMS of one signal.
#[derive(Clone, Copy, Debug, Default)]
struct Norms {
    sum_sq: f64,
    max_abs: f64,
    n: u64,
}

impl Norms {
    #[inline]
    fn push(&mut self, v: f64) {
        self.sum_sq += v * v;
        self.max_abs = self.max_abs.max(v.abs());
        self.n += 1;
    }
    fn l2(&self) -> f64 {
        self.sum_sq.sqrt()
    }
    fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }
}

/// Tracks when a signal last left a band, to find the time after which it
/// stays inside.
#[derive(Clone, Copy, Debug, Default)]
struct Entry {
    band: f64,
    last_outside: Option<usize>,
    samples: usize,
}

impl Entry {
    fn new(band: f64) -> Entry {
        Entry {
            band,
            last_outside: None,
            samples: 0,
        }
    }

    #[inline]
    fn push(&mut self, v: f64) {
        // NaN counts as outside.
        if v.is_nan() || v.abs() > self.band {
            self.last_outside = Some(self.samples);
        }
        self.samples += 1;
    }

    /// Index of the first sample from which the signal stays in the band, or
    /// `None` when it is outside at the last sample.
    fn stays_from(&self) -> Option<usize> {
        match self.last_outside {
            None => Some(0),
            Some(i) if i + 1 < self.samples => Some(i + 1),
            Some(_) => None,
        }
    }
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Lemma1Check {
    /// Initial value of the sliding variable.
    pub initial: f64,
    /// The bound (3) from `V(0) = initial²/2`.
    pub bound: f64,
    /// First time after which the variable stays within `sliding_band`.
    pub reached_at: Option<f64>,
    pub respected: bool,
    /// It starts at zero: respected at t = 0 whatever follows (written only
    /// when it does).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub trivial: bool,
}

impl Lemma1Check {
    /// Lemma 1 holds on the sample grid when the variable is within the band
    /// for good by the bound, give or take one period. A variable that starts
    /// at zero (`V(0) = 0`, a zero bound) satisfies the Lemma trivially, at
    /// t = 0: whether the discrete loop's chatter later leaves the band is
    /// then told by `reached_at`, not by the Lemma.
    fn judge(initial: f64, bound: f64, reached_at: Option<f64>, ts: f64) -> Lemma1Check {
        let trivial = initial == 0.0;
        Lemma1Check {
            initial,
            bound,
            reached_at,
            respected: trivial || reached_at.is_some_and(|t| t <= bound + ts),
            trivial,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct K1Window {
    pub from: f64,
    pub to: f64,
    pub mean_abs_error: f64,
    pub max_abs_error: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Lemma1Report {
    pub s2: Option<Lemma1Check>,
    pub observer_s: Option<Lemma1Check>,
}

/// The run's metrics, as printed and as written to JSON.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Metrics {
    pub ts: f64,
    pub samples: u64,
    pub u_l2: f64,
    pub u_inf: f64,
    pub u_rms: f64,
    pub uc_l2: f64,
    pub uc_inf: f64,
    pub uc_rms: f64,
    pub ey_l2: f64,
    pub ey_inf: f64,
    pub ey_rms: f64,
    pub ex_l2: Option<f64>,
    pub ex_inf: Option<f64>,
    pub ex_rms: Option<f64>,
    pub settling_time: Option<f64>,
    pub settling_band: f64,
    pub settling_definition: String,
    /// The Lemma 1 bound for `s2` (seconds), where the law has one.
    pub prescribed_time_bound: Option<f64>,
    pub lemma1: Lemma1Report,
    /// First time `K̂1` is within 5 % of the true `K1`.
    pub k1_within_5pct_at: Option<f64>,
    pub k1_error_windows: Vec<K1Window>,
}

/// Metrics and the trajectory digest, fed one record per control period.
#[derive(Clone, Debug)]
pub struct MetricsAccumulator {
    spec: MetricsSpec,
    u: Norms,
    uc: Norms,
    ey: Norms,
    ex: Norms,
    settle: Entry,
    s2: Entry,
    obs: Entry,
    s2_initial: f64,
    s_initial: f64,
    k1_entry: Option<f64>,
    k1_windows: [(f64, f64, u64); K1_WINDOW_EDGES.len() - 1],
    last_t: f64,
    digest: TrajectoryDigest,
}

impl MetricsAccumulator {
    pub fn new(spec: MetricsSpec) -> MetricsAccumulator {
        MetricsAccumulator {
            u: Norms::default(),
            uc: Norms::default(),
            ey: Norms::default(),
            ex: Norms::default(),
            settle: Entry::new(spec.settling_band),
            s2: Entry::new(spec.sliding_band),
            obs: Entry::new(spec.sliding_band),
            s2_initial: 0.0,
            s_initial: 0.0,
            k1_entry: None,
            k1_windows: [(0.0, 0.0, 0); K1_WINDOW_EDGES.len() - 1],
            last_t: 0.0,
            digest: TrajectoryDigest::default(),
            spec,
        }
    }

    /// The deflection the metrics judge: the true `x1` where the run has
    /// truth, otherwise the measured output.
    #[inline]
    fn deflection(r: &StepRecord) -> f64 {
        if r.x[0].is_nan() {
            r.y
        } else {
            r.x[0]
        }
    }

    #[inline]
    pub fn push(&mut self, r: &StepRecord) {
        self.digest.push(r);
        self.push_except_digest(r);
    }

    /// [`MetricsAccumulator::push`] for a caller that digests the record
    /// itself, through [`MetricsAccumulator::digest_mut`].
    #[inline]
    pub fn push_except_digest(&mut self, r: &StepRecord) {
        if self.u.n == 0 {
            self.s2_initial = r.s2;
            self.s_initial = r.s;
        }
        self.u.push(r.u);
        self.uc.push(r.u_c);
        let e_y = Self::deflection(r);
        self.ey.push(e_y);
        self.settle.push(e_y);
        if self.spec.estimated_states && !r.x[0].is_nan() {
            self.ex.push(r.x[0] - r.x_hat[0]);
        }
        self.s2.push(r.s2);
        self.obs.push(r.s);
        if let Some(k1) = self.spec.k1_true {
            let err = (r.k1_hat - k1).abs();
            if self.k1_entry.is_none() && err <= 0.05 * k1.abs() {
                self.k1_entry = Some(r.t);
            }
            for (i, w) in self.k1_windows.iter_mut().enumerate() {
                if r.t >= K1_WINDOW_EDGES[i] && r.t < K1_WINDOW_EDGES[i + 1] {
                    w.0 += err;
                    w.1 = w.1.max(err);
                    w.2 += 1;
                }
            }
        }
        self.last_t = r.t;
    }

    pub fn digest(&self) -> TrajectoryDigest {
        self.digest
    }

    pub fn digest_mut(&mut self) -> &mut TrajectoryDigest {
        &mut self.digest
    }

    pub fn samples(&self) -> u64 {
        self.u.n
    }

    fn time_of(&self, index: Option<usize>) -> Option<f64> {
        index.map(|i| i as f64 * self.spec.ts)
    }

    fn lemma_check(
        &self,
        lemma: Option<Lemma1>,
        initial: f64,
        entry: &Entry,
    ) -> Option<Lemma1Check> {
        lemma.map(|l| {
            Lemma1Check::judge(
                initial,
                l.bound(0.0, 0.5 * initial * initial),
                self.time_of(entry.stays_from()),
                self.spec.ts,
            )
        })
    }

    pub fn finish(&self) -> Metrics {
        let ex = self.spec.estimated_states && self.ex.n > 0;
        let s2 = self.lemma_check(self.spec.lemma_s2, self.s2_initial, &self.s2);
        let observer_s = self.lemma_check(self.spec.lemma_observer, self.s_initial, &self.obs);
        let k1_error_windows = self
            .k1_windows
            .iter()
            .enumerate()
            .filter(|(_, w)| w.2 > 0)
            .map(|(i, w)| K1Window {
                from: K1_WINDOW_EDGES[i],
                to: K1_WINDOW_EDGES[i + 1].min(self.last_t + self.spec.ts),
                mean_abs_error: w.0 / w.2 as f64,
                max_abs_error: w.1,
            })
            .collect();
        Metrics {
            ts: self.spec.ts,
            samples: self.u.n,
            u_l2: self.u.l2(),
            u_inf: self.u.max_abs,
            u_rms: self.u.rms(),
            uc_l2: self.uc.l2(),
            uc_inf: self.uc.max_abs,
            uc_rms: self.uc.rms(),
            ey_l2: self.ey.l2(),
            ey_inf: self.ey.max_abs,
            ey_rms: self.ey.rms(),
            ex_l2: ex.then(|| self.ex.l2()),
            ex_inf: ex.then_some(self.ex.max_abs),
            ex_rms: ex.then(|| self.ex.rms()),
            settling_time: self.time_of(self.settle.stays_from()),
            settling_band: self.spec.settling_band,
            settling_definition: settling_definition(self.spec.settling_band),
            prescribed_time_bound: s2.map(|c| c.bound),
            lemma1: Lemma1Report { s2, observer_s },
            k1_within_5pct_at: self.k1_entry,
            k1_error_windows,
        }
    }
}

/// The words printed beside every `t_s` (ERRATA 8).
pub fn settling_definition(band: f64) -> String {
    format!("first sample time t_k after which |x1| <= {band} at every later sample (x1 true where the run has truth, else the measured y)")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> MetricsSpec {
        MetricsSpec {
            ts: 0.5,
            settling_band: 0.1,
            sliding_band: 0.1,
            estimated_states: false,
            lemma_s2: None,
            lemma_observer: None,
            k1_true: None,
        }
    }

    fn record(x1: f64, u: f64) -> StepRecord {
        StepRecord {
            x: [x1, 0.0],
            y: x1,
            u,
            u_c: 2.0 * u,
            ..StepRecord::default()
        }
    }

    #[test]
    fn norms_over_the_grid() {
        let mut acc = MetricsAccumulator::new(spec());
        for (x1, u) in [(3.0, 1.0), (-4.0, -2.0), (0.0, 2.0)] {
            acc.push(&record(x1, u));
        }
        let m = acc.finish();
        assert_eq!(m.ey_l2, 5.0);
        assert_eq!(m.ey_inf, 4.0);
        assert_eq!(m.u_l2, 3.0);
        assert_eq!(m.uc_inf, 4.0);
        assert!((m.u_rms - 3.0 / 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(m.ex_l2, None);
    }

    #[test]
    fn settling_is_the_last_entry_into_the_band() {
        let mut acc = MetricsAccumulator::new(spec());
        for x1 in [1.0, 0.05, 0.5, 0.05, 0.01, 0.0] {
            acc.push(&record(x1, 0.0));
        }
        // Outside at index 2, inside from index 3 on: t = 3 * 0.5.
        assert_eq!(acc.finish().settling_time, Some(1.5));

        let mut never = MetricsAccumulator::new(spec());
        for x1 in [1.0, 0.05, 0.5] {
            never.push(&record(x1, 0.0));
        }
        assert_eq!(never.finish().settling_time, None);
    }

    /// Lemma 1 with a bound of about 1.74 s from `s = ±1` (ϑ = 2, ξ = 0.5, γ = 0.6).
    const LEMMA: Lemma1 = Lemma1 {
        theta: 2.0,
        xi: 0.5,
        gamma: 0.6,
    };

    /// The Lemma 1 checks of a run whose `s` and `s2` both follow `signal`.
    fn lemma_checks(signal: &[f64]) -> Lemma1Report {
        let mut acc = MetricsAccumulator::new(MetricsSpec {
            lemma_s2: Some(LEMMA),
            lemma_observer: Some(LEMMA),
            ..spec()
        });
        for &v in signal {
            acc.push(&StepRecord {
                s: v,
                s2: v,
                ..StepRecord::default()
            });
        }
        acc.finish().lemma1
    }

    #[test]
    fn lemma_1_is_respected_when_the_band_is_reached_for_good_by_the_bound() {
        // Samples every 0.5 s, band 0.1: one period of slack past the bound.
        let cases: [(&str, &[f64], Option<f64>, bool); 6] = [
            (
                "zero start, in the band throughout",
                &[0.0, 0.05, -0.04, 0.0],
                Some(0.0),
                true,
            ),
            (
                "reached before the bound",
                &[1.0, 0.5, 0.05, 0.0, 0.0],
                Some(1.0),
                true,
            ),
            (
                "reached within a period after the bound",
                &[1.0, 0.5, 0.4, 0.2, 0.05, 0.0],
                Some(2.0),
                true,
            ),
            (
                "reached after the bound",
                &[1.0, 0.5, 0.4, 0.3, 0.2, 0.05, 0.0],
                Some(2.5),
                false,
            ),
            ("never reached", &[1.0, 0.5, 0.05, 0.2], None, false),
            (
                "zero start, then chatter wider than the band: trivially respected",
                &[0.0, 0.2, 0.0, -0.15],
                None,
                true,
            ),
        ];
        for (name, signal, reached_at, respected) in cases {
            let report = lemma_checks(signal);
            let initial = signal[0];
            let want = Lemma1Check {
                initial,
                bound: LEMMA.bound(0.0, 0.5 * initial * initial),
                reached_at,
                respected,
                trivial: initial == 0.0,
            };
            assert_eq!(report.observer_s, Some(want), "observer s: {name}");
            assert_eq!(report.s2, Some(want), "s2: {name}");
        }
        assert_eq!(LEMMA.bound(0.0, 0.0), 0.0, "a zero start has a zero bound");
        let bound = LEMMA.bound(0.0, 0.5);
        assert!((1.7..1.8).contains(&bound), "{bound}");
    }
}
