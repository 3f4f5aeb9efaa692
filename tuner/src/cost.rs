//! The cost of a trial: the stabilisation time, as in the paper's section 5,
//! with documented penalties that order every other outcome after it.
//!
//! With `T` = `timing.duration`, `b` = `metrics.settling_band` and
//! `S = T + 1`:
//!
//! | outcome | cost | range |
//! |---|---|---|
//! | settles | `t_s` (`metrics.settling_time`) | `[0, T)` |
//! | does not settle | `T + u / (1 + u)`, `u = ln(1 + \|x1(T)\| / b)` | `[T, S)` |
//! | `‖u_c‖∞ > uc_inf_max` | the above `+ S · (1 + w / (1 + w))`, `w = ln(‖u_c‖∞ / uc_inf_max)` | `(S, 3S)` |
//! | failed | `4 S` | |
//!
//! Real-time trials (`--clock realtime`) add their timing, set in
//! `[tuning.constraints]`: `deadline_miss_penalty · misses` on any cost of a
//! run, and, with more misses than `max_deadline_misses`, the constraint
//! term `S · (1 + m / (1 + m))`, `m = ln((1 + misses) / (1 + max))`, as for
//! `‖u_c‖∞` (both broken: the larger of the two terms, so that a run still
//! costs less than a failure). A penalty large enough can reorder the
//! classes above; it is the user's to weigh.
//!
//! A trial fails when it panics, when its stages cannot be built, when a
//! pipeline process fails, or when its outputs are not finite: a NaN or
//! infinite `‖u‖₂`, `‖u_c‖₂`, `‖u_c‖∞`, `‖e_y‖₂`, `‖e_y‖∞`, final `x1`,
//! `x2`, or any command or state that the controller or the plant had to
//! replace because it was not finite.
//!
//! So every settling candidate beats every one that does not settle, which
//! beats every one that breaks the constraint, and the graded terms still
//! tell the swarm which of two bad candidates is less bad. Every cost is
//! finite, so a failed trial never stops the tuning.

use serde::{Deserialize, Serialize};

use crate::config::Constraints;

/// What a trial's run reports, in the same form for both trial modes (and
/// as a Slurm step's `result.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub settling_time: Option<f64>,
    pub x1_final: f64,
    pub x2_final: f64,
    pub u_l2: f64,
    pub uc_l2: f64,
    pub uc_inf: f64,
    pub ey_l2: f64,
    pub ey_inf: f64,
    /// Commands (controller) and states (plant) replaced because they were
    /// not finite.
    pub non_finite_replaced: u64,
    /// The trajectory digest (FNV-1a of every logged value), hex.
    pub digest: String,
    /// A real-time trial's timing; `None` in process and in lockstep.
    pub timing: Option<TrialTiming>,
}

/// How a real-time trial kept time, from its summary.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialTiming {
    pub loop_latency_p50_us: f64,
    pub loop_latency_p99_us: f64,
    pub tick_lateness_p99_us: f64,
    pub deadline_misses: u64,
    pub safe_command_periods: u64,
    /// CPU time of all of the trial's processes, seconds.
    pub cpu_s: f64,
}

/// How a trial ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Trial {
    Ran(RunRecord),
    /// The run could not be made or did not complete; the text says why.
    Failed(String),
    Panicked(String),
    /// Stopped by a signal: its generation is discarded, not costed.
    Interrupted,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Settled,
    Unsettled,
    NonFinite,
    Failed,
    Panicked,
}

impl Status {
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Settled => "settled",
            Status::Unsettled => "unsettled",
            Status::NonFinite => "non_finite",
            Status::Failed => "failed",
            Status::Panicked => "panicked",
        }
    }
}

/// A costed trial.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub cost: f64,
    pub status: Status,
    /// `‖u_c‖∞` broke `tuning.constraints.uc_inf_max`.
    pub constraint_broken: bool,
    pub settling_time: Option<f64>,
    pub uc_inf: Option<f64>,
    pub digest: Option<String>,
    /// Why a trial failed.
    pub detail: Option<String>,
    /// A real-time trial's timing.
    pub timing: Option<TrialTiming>,
}

/// The terms of the cost for one scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostModel {
    pub duration: f64,
    pub settling_band: f64,
    pub uc_inf_max: Option<f64>,
    pub max_deadline_misses: Option<u64>,
    pub deadline_miss_penalty: f64,
}

impl CostModel {
    pub fn new(scenario: &nbeam_shared::Scenario, constraints: &Constraints) -> CostModel {
        CostModel {
            duration: scenario.timing.duration,
            settling_band: scenario.metrics.settling_band,
            uc_inf_max: constraints.uc_inf_max,
            max_deadline_misses: constraints.max_deadline_misses,
            deadline_miss_penalty: constraints.deadline_miss_penalty,
        }
    }

    /// A real-time trial's miss penalty, and its constraint term (0 unless
    /// it broke `max_deadline_misses`).
    fn timing_terms(&self, timing: Option<&TrialTiming>) -> (f64, f64) {
        let Some(t) = timing else {
            return (0.0, 0.0);
        };
        let misses = t.deadline_misses as f64;
        let penalty = self.deadline_miss_penalty * misses;
        let term = match self.max_deadline_misses {
            Some(max) if t.deadline_misses > max => {
                let m = ((1.0 + misses) / (1.0 + max as f64)).ln();
                self.scale() * (1.0 + m / (1.0 + m))
            }
            _ => 0.0,
        };
        (penalty, term)
    }

    /// `S = T + 1`, an upper limit of the cost of any unconstrained run.
    pub fn scale(&self) -> f64 {
        self.duration + 1.0
    }

    /// The cost of a failed trial, above every other cost.
    pub fn failure(&self) -> f64 {
        4.0 * self.scale()
    }

    /// Cost the trial; `None` for an interrupted one.
    pub fn evaluate(&self, trial: &Trial) -> Option<Evaluation> {
        let failed = |status: Status, detail: Option<String>, r: Option<&RunRecord>| Evaluation {
            cost: self.failure(),
            status,
            constraint_broken: false,
            settling_time: r.and_then(|r| r.settling_time),
            uc_inf: r.map(|r| r.uc_inf),
            digest: r.map(|r| r.digest.clone()),
            detail,
            timing: r.and_then(|r| r.timing),
        };
        let r = match trial {
            Trial::Interrupted => return None,
            Trial::Failed(why) => return Some(failed(Status::Failed, Some(why.clone()), None)),
            Trial::Panicked(why) => return Some(failed(Status::Panicked, Some(why.clone()), None)),
            Trial::Ran(r) => r,
        };
        let finite = [
            r.x1_final, r.x2_final, r.u_l2, r.uc_l2, r.uc_inf, r.ey_l2, r.ey_inf,
        ]
        .iter()
        .all(|v| v.is_finite())
            && r.settling_time.is_none_or(f64::is_finite);
        if !finite || r.non_finite_replaced > 0 {
            let why = if r.non_finite_replaced > 0 {
                format!(
                    "{} non-finite commands or states replaced",
                    r.non_finite_replaced
                )
            } else {
                "non-finite metrics or final state".to_string()
            };
            return Some(failed(Status::NonFinite, Some(why), Some(r)));
        }
        let (mut cost, status) = match r.settling_time {
            Some(t) => (t, Status::Settled),
            None => {
                let u = (1.0 + r.x1_final.abs() / self.settling_band).ln();
                (self.duration + u / (1.0 + u), Status::Unsettled)
            }
        };
        let uc_broken = self.uc_inf_max.is_some_and(|limit| r.uc_inf > limit);
        let uc_term = match (uc_broken, self.uc_inf_max) {
            (true, Some(limit)) => {
                let w = (r.uc_inf / limit).ln();
                self.scale() * (1.0 + w / (1.0 + w))
            }
            _ => 0.0,
        };
        let (penalty, misses_term) = self.timing_terms(r.timing.as_ref());
        // One constraint term, the larger: both broken stays below a failure.
        cost += uc_term.max(misses_term) + penalty;
        let constraint_broken = uc_broken || misses_term > 0.0;
        Some(Evaluation {
            cost,
            status,
            constraint_broken,
            settling_time: r.settling_time,
            uc_inf: Some(r.uc_inf),
            digest: Some(r.digest.clone()),
            detail: None,
            timing: r.timing,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MODEL: CostModel = CostModel {
        duration: 10.0,
        settling_band: 2e-5,
        uc_inf_max: Some(100.0),
        max_deadline_misses: None,
        deadline_miss_penalty: 0.0,
    };

    fn record(settling_time: Option<f64>, x1_final: f64, uc_inf: f64) -> RunRecord {
        RunRecord {
            settling_time,
            x1_final,
            x2_final: 0.0,
            u_l2: 1.0,
            uc_l2: 1.0,
            uc_inf,
            ey_l2: 1.0,
            ey_inf: 1.0,
            non_finite_replaced: 0,
            digest: "0".into(),
            timing: None,
        }
    }

    fn cost(r: RunRecord) -> Evaluation {
        MODEL.evaluate(&Trial::Ran(r)).expect("costed")
    }

    #[test]
    fn the_cost_follows_the_documented_formula() {
        assert_eq!(cost(record(Some(1.861), 0.0, 50.0)).cost, 1.861);
        let e = cost(record(None, 2e-4, 50.0));
        let u = (1.0f64 + 2e-4 / 2e-5).ln();
        assert_eq!(e.cost, 10.0 + u / (1.0 + u));
        assert_eq!(e.status, Status::Unsettled);
        let e = cost(record(Some(1.0), 0.0, 200.0));
        let w = 2.0f64.ln();
        assert_eq!(e.cost, 1.0 + 11.0 * (1.0 + w / (1.0 + w)));
        assert!(e.constraint_broken);
        // At the limit the constraint holds.
        assert!(!cost(record(Some(1.0), 0.0, 100.0)).constraint_broken);
    }

    #[test]
    fn every_class_of_outcome_is_ordered_after_the_one_before() {
        let settled_worst = cost(record(Some(9.999), 0.0, 1.0)).cost;
        let unsettled_best = cost(record(None, 0.0, 1.0)).cost;
        let unsettled_worst = cost(record(None, 1e300, 1.0)).cost;
        let broken_best = cost(record(Some(0.0), 0.0, 100.0 * (1.0 + 1e-12))).cost;
        let broken_worst = cost(record(None, 1e300, 1e300)).cost;
        let failed = MODEL
            .evaluate(&Trial::Failed("x".into()))
            .expect("costed")
            .cost;
        assert!(
            settled_worst < unsettled_best,
            "{settled_worst} {unsettled_best}"
        );
        assert!(unsettled_worst < 11.0);
        assert!(
            unsettled_worst < broken_best,
            "{unsettled_worst} {broken_best}"
        );
        assert!(broken_worst < 33.0);
        assert!(broken_worst < failed);
        assert_eq!(failed, 44.0);
    }

    #[test]
    fn non_finite_outputs_and_replacements_are_failures() {
        let mut r = record(Some(1.0), 0.0, 1.0);
        r.ey_l2 = f64::NAN;
        let e = cost(r);
        assert_eq!((e.status, e.cost), (Status::NonFinite, 44.0));
        let mut r = record(Some(1.0), 0.0, 1.0);
        r.non_finite_replaced = 1;
        assert_eq!(cost(r).status, Status::NonFinite);
        let mut r = record(None, f64::INFINITY, 1.0);
        r.x2_final = 0.0;
        assert_eq!(cost(r).cost, 44.0);
        assert_eq!(MODEL.evaluate(&Trial::Interrupted), None);
    }

    fn timed(misses: u64) -> RunRecord {
        let mut r = record(Some(1.5), 0.0, 50.0);
        r.timing = Some(TrialTiming {
            loop_latency_p50_us: 40.0,
            loop_latency_p99_us: 300.0,
            tick_lateness_p99_us: 20.0,
            deadline_misses: misses,
            safe_command_periods: 0,
            cpu_s: 0.5,
        });
        r
    }

    #[test]
    fn deadline_misses_cost_what_the_constraints_say() {
        let model = CostModel {
            deadline_miss_penalty: 0.01,
            max_deadline_misses: Some(3),
            ..MODEL
        };
        let e = model.evaluate(&Trial::Ran(timed(2))).expect("costed");
        assert_eq!(e.cost, 1.5 + 0.01 * 2.0);
        assert!(!e.constraint_broken);
        let e = model.evaluate(&Trial::Ran(timed(7))).expect("costed");
        let m = (8.0f64 / 4.0).ln();
        assert_eq!(e.cost, 1.5 + 0.01 * 7.0 + 11.0 * (1.0 + m / (1.0 + m)));
        assert!(e.constraint_broken);
        assert_eq!(e.timing.map(|t| t.deadline_misses), Some(7));
        // Without timing (in process, lockstep) the terms do nothing.
        let e = model
            .evaluate(&Trial::Ran(record(Some(1.5), 0.0, 50.0)))
            .expect("costed");
        assert_eq!((e.cost, e.constraint_broken), (1.5, false));
        // Both constraints broken: one term, still below a failure.
        let worst = CostModel {
            uc_inf_max: Some(10.0),
            ..model
        };
        let mut r = timed(1_000_000);
        r.settling_time = None;
        r.x1_final = 1e300;
        r.uc_inf = 1e300;
        let e = worst.evaluate(&Trial::Ran(r)).expect("costed");
        assert!(
            e.cost - 0.01 * 1e6 < worst.failure(),
            "{} vs {}",
            e.cost,
            worst.failure()
        );
        // More misses never cost less.
        let costs: Vec<f64> = [0, 3, 4, 10, 1000]
            .iter()
            .map(|&n| model.evaluate(&Trial::Ran(timed(n))).expect("costed").cost)
            .collect();
        assert!(costs.windows(2).all(|w| w[0] < w[1]), "{costs:?}");
    }
}
