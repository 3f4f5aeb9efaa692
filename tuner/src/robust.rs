//! Robust tuning: a candidate is costed on a set of cases, each the
//! candidate's scenario with another noise draw and another true plant
//! stiffness `K1`, and its cost is the worst or the mean of the case costs.
//!
//! The cases are the cross product of the noise seeds `plant.noise.seed`,
//! `seed + 1`, ..., `seed + seeds − 1` (wrapping at `u64::MAX`) and the `K1`
//! values, `K1` outer: case `i` has `K1` number `i / seeds` and seed number
//! `i % seeds`. Only the plant's `K1` changes: the controller keeps assuming
//! the scenario's nominal `K1` (a measured estimator is given it as
//! `estimator.k1` unless the scenario already sets one; the EKF estimates it).
//!
//! Aggregation (`tuning.robust.aggregate`):
//!
//! * `worst`: the largest case cost. The cost orders every failed or
//!   constraint-breaking case after every feasible one, so one such case
//!   makes the candidate infeasible.
//! * `mean`: the mean case cost if every case is feasible (it ran, its
//!   outputs are finite and it keeps `‖u_c‖∞` within the limit); otherwise
//!   the largest case cost, as for `worst`. A feasible mean is below
//!   `S = T + 1` and an infeasible cost above it, so a candidate that fails in
//!   one case in sixty never beats one that runs every case.

use std::fmt;

use serde::Serialize;

use nbeam_shared::config::{EstimatorKind, ModelConfig};
use nbeam_shared::Scenario;

use crate::config::{Aggregate, RobustConfig};
use crate::cost::{CostModel, Evaluation, Status, Trial};

/// One case: the noise seed and, if the plant's K1 is changed, its value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Case {
    pub noise_seed: u64,
    /// `None`: the model's own K1.
    pub k1: Option<f64>,
}

/// What `[tuning.robust]` asked for, as it is reported.
#[derive(Clone, Debug, PartialEq)]
pub struct Robust {
    pub first_seed: u64,
    pub seeds: u32,
    /// The plant K1 values; `None`: the model's own.
    pub k1: Option<Vec<f64>>,
    /// The K1 the model states, which the controller keeps assuming.
    pub nominal_k1: f64,
    pub aggregate: Aggregate,
}

/// The cases every candidate runs.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseSet {
    cases: Vec<Case>,
    robust: Option<Robust>,
}

impl CaseSet {
    /// The scenario alone without `[tuning.robust]`; its cross product with it.
    pub fn of(scenario: &Scenario, robust: Option<&RobustConfig>) -> CaseSet {
        let first_seed = scenario.plant.noise.seed;
        let Some(r) = robust else {
            return CaseSet {
                cases: vec![Case {
                    noise_seed: first_seed,
                    k1: None,
                }],
                robust: None,
            };
        };
        let k1s: Vec<Option<f64>> = match &r.k1 {
            Some(values) => values.iter().copied().map(Some).collect(),
            None => vec![None],
        };
        let cases = k1s
            .iter()
            .flat_map(|&k1| {
                (0..r.seeds).map(move |i| Case {
                    noise_seed: first_seed.wrapping_add(u64::from(i)),
                    k1,
                })
            })
            .collect();
        CaseSet {
            cases,
            robust: Some(Robust {
                first_seed,
                seeds: r.seeds,
                k1: r.k1.clone(),
                nominal_k1: scenario.model.coefficients().k1,
                aggregate: r.aggregate,
            }),
        }
    }

    pub fn len(&self) -> usize {
        self.cases.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cases.is_empty()
    }

    pub fn cases(&self) -> &[Case] {
        &self.cases
    }

    /// What `[tuning.robust]` asked for; `None` without it.
    pub fn robust(&self) -> Option<&Robust> {
        self.robust.as_ref()
    }

    /// The candidate's scenario for every case, in case order; without
    /// `[tuning.robust]`, the candidate itself, untouched.
    pub fn scenarios(&self, candidate: &Scenario) -> Vec<Scenario> {
        if self.robust.is_none() {
            return vec![candidate.clone()];
        }
        self.cases.iter().map(|c| expand(candidate, c)).collect()
    }

    /// The trial labels of a candidate, one per case.
    pub fn labels(&self, candidate: &str) -> Vec<String> {
        if self.robust.is_none() {
            return vec![candidate.to_string()];
        }
        (0..self.len())
            .map(|i| format!("{candidate}-c{i:04}"))
            .collect()
    }

    /// A case in words, for messages.
    pub fn describe(&self, index: usize) -> String {
        match self.cases.get(index) {
            Some(c) => match c.k1 {
                Some(k1) => format!("case {index} (noise seed {}, K1 {k1})", c.noise_seed),
                None => format!("case {index} (noise seed {})", c.noise_seed),
            },
            None => format!("case {index}"),
        }
    }

    /// The candidate's evaluation from its case trials (in case order), and
    /// its spread when robust; `None` if a trial was interrupted.
    pub fn cost(
        &self,
        model: &CostModel,
        trials: &[Trial],
    ) -> Option<(Evaluation, Option<Spread>)> {
        let Some(robust) = &self.robust else {
            return model.evaluate(trials.first()?).map(|e| (e, None));
        };
        let outcomes = trials
            .iter()
            .map(|t| {
                Some(CaseOutcome {
                    evaluation: model.evaluate(t)?,
                    ey_inf: match t {
                        Trial::Ran(r) => Some(r.ey_inf).filter(|v| v.is_finite()),
                        _ => None,
                    },
                })
            })
            .collect::<Option<Vec<_>>>()?;
        let (mut evaluation, spread) = aggregate(robust.aggregate, &outcomes)?;
        if let Some(why) = evaluation.detail.take() {
            evaluation.detail = Some(format!("{}: {why}", self.describe(spread.worst_case)));
        }
        Some((evaluation, Some(spread)))
    }
}

impl fmt::Display for Robust {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let k1 = match &self.k1 {
            Some(values) => values
                .iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(", "),
            None => format!("{} (the model's)", self.nominal_k1),
        };
        let n = self.seeds as usize * self.k1.as_ref().map_or(1, Vec::len);
        write!(
            f,
            "robust: {} of {n} cases = {} noise seeds from {} x K1 {{{k1}}}",
            self.aggregate.as_str(),
            self.seeds,
            self.first_seed
        )
    }
}

/// The candidate's scenario for one case: the noise seed, and the plant's K1
/// with the controller's nominal K1 kept.
pub fn expand(candidate: &Scenario, case: &Case) -> Scenario {
    let mut s = candidate.clone();
    s.plant.noise.seed = case.noise_seed;
    if let Some(k1) = case.k1 {
        set_plant_k1(&mut s, k1);
    }
    s
}

/// Only the plant's K1: the model is restated with the same K2 and g (from
/// `[model.beam]` if it gives them), and a measured estimator keeps telling
/// the controller the nominal K1.
fn set_plant_k1(s: &mut Scenario, k1: f64) {
    let nominal = s.model.coefficients();
    s.model = ModelConfig {
        k1: Some(k1),
        k2: Some(nominal.k2),
        g: Some(nominal.g),
        beam: None,
    };
    if s.estimator.kind == EstimatorKind::Measured && s.estimator.k1.is_none() {
        s.estimator.k1 = Some(nominal.k1);
    }
}

/// One case of a candidate: its costed trial and its `‖e_y‖∞` (`None` when
/// the trial left no finite one).
#[derive(Clone, Debug, PartialEq)]
pub struct CaseOutcome {
    pub evaluation: Evaluation,
    pub ey_inf: Option<f64>,
}

/// A candidate's figures over its cases. A figure that needs every case
/// (the t_s figures need every case settled) is `None` when one lacks it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spread {
    pub n_cases: usize,
    pub cost_min: f64,
    pub cost_max: f64,
    pub cost_mean: f64,
    pub settled_cases: usize,
    pub ts_worst: Option<f64>,
    pub ts_mean: Option<f64>,
    pub ey_inf_worst: Option<f64>,
    pub uc_inf_worst: Option<f64>,
    /// The case of the largest cost (the first of equals).
    pub worst_case: usize,
}

/// Whether a case counts for the mean: it ran to finite outputs within the
/// `‖u_c‖∞` limit.
fn feasible(e: &Evaluation) -> bool {
    matches!(e.status, Status::Settled | Status::Unsettled) && !e.constraint_broken
}

/// The candidate's evaluation by the law, and its spread; `None` for no case.
///
/// The evaluation is the worst case's (status, digest, detail) with the
/// law's cost, `constraint_broken` if any case broke it, `settling_time` the
/// worst t_s (`None` unless every case settled) and `uc_inf` the largest.
pub fn aggregate(law: Aggregate, cases: &[CaseOutcome]) -> Option<(Evaluation, Spread)> {
    let spread = spread_of(cases)?;
    let worst = &cases[spread.worst_case].evaluation;
    let all_feasible = cases.iter().all(|c| feasible(&c.evaluation));
    let cost = match law {
        Aggregate::Mean if all_feasible => spread.cost_mean,
        _ => spread.cost_max,
    };
    let evaluation = Evaluation {
        cost,
        status: worst.status,
        constraint_broken: cases.iter().any(|c| c.evaluation.constraint_broken),
        settling_time: spread.ts_worst,
        uc_inf: spread.uc_inf_worst,
        digest: worst.digest.clone(),
        detail: worst.detail.clone(),
        timing: worst.timing,
    };
    Some((evaluation, spread))
}

fn spread_of(cases: &[CaseOutcome]) -> Option<Spread> {
    let costs: Vec<f64> = cases.iter().map(|c| c.evaluation.cost).collect();
    let worst_case = index_of_max(&costs)?;
    let n = cases.len();
    let settling: Option<Vec<f64>> = cases.iter().map(|c| c.evaluation.settling_time).collect();
    Some(Spread {
        n_cases: n,
        cost_min: costs.iter().copied().fold(f64::INFINITY, f64::min),
        cost_max: costs[worst_case],
        cost_mean: costs.iter().sum::<f64>() / n as f64,
        settled_cases: cases
            .iter()
            .filter(|c| c.evaluation.settling_time.is_some())
            .count(),
        ts_worst: settling
            .as_ref()
            .map(|t| t.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
        ts_mean: settling.map(|t| t.iter().sum::<f64>() / n as f64),
        ey_inf_worst: max_of_all(cases.iter().map(|c| c.ey_inf)),
        uc_inf_worst: max_of_all(cases.iter().map(|c| c.evaluation.uc_inf)),
        worst_case,
    })
}

/// The index of the first largest value; `None` for none.
fn index_of_max(values: &[f64]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, &v) in values.iter().enumerate() {
        if best.is_none_or(|b| v > values[b]) {
            best = Some(i);
        }
    }
    best
}

/// The largest value if every one is there.
fn max_of_all(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    values
        .collect::<Option<Vec<f64>>>()
        .map(|v| v.into_iter().fold(f64::NEG_INFINITY, f64::max))
        .filter(|m| m.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(cost: f64, status: Status, settling_time: Option<f64>, broken: bool) -> CaseOutcome {
        CaseOutcome {
            evaluation: Evaluation {
                cost,
                status,
                constraint_broken: broken,
                settling_time,
                uc_inf: Some(10.0 * cost),
                digest: Some(format!("{cost}")),
                detail: None,
                timing: None,
            },
            ey_inf: Some(cost / 10.0),
        }
    }

    fn settled(t: f64) -> CaseOutcome {
        case(t, Status::Settled, Some(t), false)
    }

    #[test]
    fn worst_is_the_largest_case_cost_and_mean_the_mean() {
        let cases = [settled(1.0), settled(3.0), settled(2.0)];
        let (worst, spread) = aggregate(Aggregate::Worst, &cases).expect("cases");
        assert_eq!(worst.cost, 3.0);
        assert_eq!(worst.digest.as_deref(), Some("3"), "the worst case's");
        assert_eq!(spread.worst_case, 1);
        assert_eq!((spread.cost_min, spread.cost_max), (1.0, 3.0));
        assert_eq!(spread.cost_mean, 2.0);
        assert_eq!((spread.ts_worst, spread.ts_mean), (Some(3.0), Some(2.0)));
        assert_eq!(spread.ey_inf_worst, Some(0.3));
        assert_eq!(spread.uc_inf_worst, Some(30.0));
        assert_eq!(worst.uc_inf, Some(30.0));
        let (mean, _) = aggregate(Aggregate::Mean, &cases).expect("cases");
        assert_eq!(mean.cost, 2.0);
        assert_eq!(
            mean.settling_time,
            Some(3.0),
            "t_s is the worst for both laws"
        );
    }

    #[test]
    fn an_infeasible_case_makes_the_candidate_infeasible_for_both_laws() {
        // Rows: the odd case, and the cost both laws must give.
        let scale = 11.0;
        let table = [
            (case(44.0, Status::Failed, None, false), 44.0),
            (case(44.0, Status::NonFinite, Some(1.0), false), 44.0),
            (
                case(scale + 1.5, Status::Settled, Some(1.5), true),
                scale + 1.5,
            ),
        ];
        for (odd, expected) in table {
            let cases = [settled(1.0), odd.clone(), settled(2.0)];
            for law in [Aggregate::Worst, Aggregate::Mean] {
                let (e, spread) = aggregate(law, &cases).expect("cases");
                assert_eq!(e.cost, expected, "{law:?} {odd:?}");
                assert_eq!(e.status, odd.evaluation.status);
                assert_eq!(e.constraint_broken, odd.evaluation.constraint_broken);
                assert!(e.cost > scale, "above every feasible cost");
                assert_eq!(spread.worst_case, 1);
            }
        }
    }

    #[test]
    fn an_unsettled_case_is_feasible_but_leaves_no_t_s_figures() {
        let cases = [settled(1.0), case(10.5, Status::Unsettled, None, false)];
        let (mean, spread) = aggregate(Aggregate::Mean, &cases).expect("cases");
        assert_eq!(mean.cost, 5.75);
        assert_eq!(mean.status, Status::Unsettled);
        assert_eq!(mean.settling_time, None);
        assert_eq!((spread.ts_worst, spread.ts_mean), (None, None));
        assert_eq!(spread.settled_cases, 1);
        let mut failed = cases.to_vec();
        failed[0].ey_inf = None;
        let (_, spread) = aggregate(Aggregate::Worst, &failed).expect("cases");
        assert_eq!(spread.ey_inf_worst, None, "a figure needs every case");
        assert!(aggregate(Aggregate::Worst, &[]).is_none());
    }

    #[test]
    fn ties_name_the_first_worst_case() {
        assert_eq!(index_of_max(&[1.0, 2.0, 2.0, 0.5]), Some(1));
        assert_eq!(index_of_max(&[]), None);
    }
}
