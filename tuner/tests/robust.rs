//! Robust tuning: the cases a candidate runs, and a cost that is the worst
//! of them, the same on every run; and the box's bounds in the summary.

mod common;

use common::{history_lines, in_pool, run};

use nbeam_shared::config::EstimatorKind;
use nbeam_shared::Scenario;
use nbeam_supervisor::inproc::ClosedLoop;
use nbeam_tuner::config::Aggregate;
use nbeam_tuner::cost::CostModel;
use nbeam_tuner::cost::Evaluation;
use nbeam_tuner::output::{self, RunInfo, ROBUST_COLUMNS};
use nbeam_tuner::robust::{expand, Case};
use nbeam_tuner::tune::{Report, TrialMode, TrialRow};
use nbeam_tuner::{trial, Plan, TuningFile};

const SCENARIO_71: &str = include_str!("../../configs/paper-7.1-tsmc.toml");
const SCENARIO_73: &str = include_str!("../../configs/paper-7.3-adaptive.toml");

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml_str(text, "scenario").expect("valid")
}

fn planned(text: &str) -> (TuningFile, Plan) {
    let file = TuningFile::from_toml_str(text, "test.toml").expect("parses");
    let plan = file.plan().expect("valid");
    (file, plan)
}

/// 7.3 shortened to `duration` s, with a small robust search.
fn robust_73(duration: f64, robust: &str) -> String {
    let short = SCENARIO_73.replace("duration = 10.0", &format!("duration = {duration:?}"));
    format!(
        "{short}\n[tuning]\nparticles = 3\ngenerations = 2\nseed = 4\n[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n\"surface.delta\" = [0.5, 10.0]\n[tuning.constraints]\nuc_inf_max_from_scenario = true\n[tuning.robust]\n{robust}\n"
    )
}

#[test]
fn the_cases_are_the_seeds_within_each_k1_in_order() {
    let (_, plan) = planned(&robust_73(1.0, "seeds = 3\nk1 = [94.8, 100.0]"));
    let cases: Vec<(u64, Option<f64>)> = plan
        .cases
        .cases()
        .iter()
        .map(|c| (c.noise_seed, c.k1))
        .collect();
    let expected = [7, 8, 9]
        .into_iter()
        .map(|s| (s, Some(94.8)))
        .chain([7, 8, 9].into_iter().map(|s| (s, Some(100.0))))
        .collect::<Vec<_>>();
    assert_eq!(cases, expected);
    assert_eq!(plan.cases.labels("g0001-p0002")[4], "g0001-p0002-c0004");
    assert_eq!(plan.cases.describe(4), "case 4 (noise seed 8, K1 100)");
}

#[test]
fn a_case_changes_the_plants_k1_and_the_noise_seed_but_not_the_controllers_k1() {
    // Measured states: the controller is told the nominal K1 of 97.4.
    let base = scenario(SCENARIO_71);
    assert_eq!(base.estimator.kind, EstimatorKind::Measured);
    assert_eq!(base.estimator.k1, None);
    let case = Case {
        noise_seed: 12,
        k1: Some(94.8),
    };
    let s = expand(&base, &case);
    assert_eq!(s.model.coefficients().k1, 94.8);
    assert_eq!(s.model.coefficients().k2, base.model.coefficients().k2);
    assert_eq!(s.model.coefficients().g, base.model.coefficients().g);
    assert_eq!(s.estimator.k1, Some(97.4));
    assert_eq!(s.plant.noise.seed, 12);
    assert!(s.validate().is_empty(), "{:?}", s.validate());
    // In the closed loop: the plant runs on 94.8, the controller on 97.4.
    let mut closed = ClosedLoop::new(&s).expect("builds");
    assert_eq!(closed.coefficients.k1, 94.8);
    assert_eq!(closed.step().k1_hat, 97.4);
    // Nothing else moved.
    let mut back = s.clone();
    back.model = base.model.clone();
    back.estimator.k1 = None;
    back.plant.noise.seed = base.plant.noise.seed;
    assert_eq!(back, base);

    // A K1 the user already gave the measured estimator is kept.
    let mut told = base.clone();
    told.estimator.k1 = Some(96.0);
    assert_eq!(expand(&told, &case).estimator.k1, Some(96.0));

    // The EKF estimates K1 from its own x0: nothing tells it the case's.
    let ekf = scenario(SCENARIO_73);
    let s = expand(&ekf, &case);
    assert_eq!(s.estimator, ekf.estimator);
    assert_eq!(s.model.coefficients().k1, 94.8);
    assert_eq!(ClosedLoop::new(&s).expect("builds").coefficients.k1, 94.8);
    assert!(s.validate().is_empty(), "{:?}", s.validate());

    // No K1 given: only the seed changes.
    let s = expand(
        &ekf,
        &Case {
            noise_seed: 9,
            k1: None,
        },
    );
    assert_eq!(s.model, ekf.model);
    assert_eq!(s.plant.noise.seed, 9);
}

#[test]
fn a_beam_model_is_restated_with_its_own_k2_and_g() {
    let text = SCENARIO_71.replace(
        "k1 = 97.4\nk2 = -19.97\ng = -1.09\n",
        "[model.beam]\nalpha = 0.1\nbeta = 0.1\nlambda = 1.0\n",
    );
    let base = scenario(&text);
    assert!(base.model.beam.is_some());
    let nominal = base.model.coefficients();
    let s = expand(
        &base,
        &Case {
            noise_seed: 0,
            k1: Some(50.0),
        },
    );
    assert_eq!(s.model.beam, None);
    let c = s.model.coefficients();
    assert_eq!((c.k1, c.k2, c.g), (50.0, nominal.k2, nominal.g));
    assert_eq!(s.estimator.k1, Some(nominal.k1));
    assert!(s.validate().is_empty(), "{:?}", s.validate());
}

#[test]
fn the_nominal_case_runs_the_scenario_bit_for_bit() {
    // K1 = the model's own and the scenario's seed: the same trajectory.
    let base = scenario(&SCENARIO_73.replace("duration = 10.0", "duration = 1.0"));
    let nominal = Case {
        noise_seed: base.plant.noise.seed,
        k1: Some(97.4),
    };
    let model = CostModel::new(&base, &Default::default());
    let a = model.evaluate(&trial::inproc_trial(&base)).expect("costed");
    let b = model
        .evaluate(&trial::inproc_trial(&expand(&base, &nominal)))
        .expect("costed");
    assert_eq!(a, b);
    let other = Case {
        noise_seed: base.plant.noise.seed + 1,
        k1: None,
    };
    let c = model
        .evaluate(&trial::inproc_trial(&expand(&base, &other)))
        .expect("costed");
    assert_ne!(a.digest, c.digest, "another seed is another noise draw");
}

/// Each case of `row`'s candidate run alone and costed, independently of
/// the campaign.
fn cases_alone(file: &TuningFile, plan: &Plan, report: &Report, row: &TrialRow) -> Vec<Evaluation> {
    let scenario = plan.space.apply(&file.scenario, &row.position);
    plan.cases
        .scenarios(&scenario)
        .iter()
        .map(|s| {
            report
                .cost_model
                .evaluate(&trial::inproc_trial(s))
                .expect("costed")
        })
        .collect()
}

#[test]
fn a_robust_cost_is_the_worst_of_its_cases_each_run_alone() {
    let (file, plan) = planned(&robust_73(1.0, "seeds = 2\nk1 = [94.8, 100.0]"));
    let report = run(&file, &plan);
    let baseline = report.baseline.as_ref().expect("baseline");
    let spread = baseline.robust.as_ref().expect("spread");
    assert_eq!(spread.n_cases, 4);
    // The limit is the largest peak of the paper's gains over the cases.
    assert_eq!(report.cost_model.uc_inf_max, spread.uc_inf_worst);
    for row in report.history.iter().chain([baseline]) {
        let costs: Vec<f64> = cases_alone(&file, &plan, &report, row)
            .iter()
            .map(|e| e.cost)
            .collect();
        let worst = costs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert_eq!(row.evaluation.cost, worst);
        let s = row.robust.as_ref().expect("every row has its spread");
        assert_eq!(s.cost_max, worst);
        assert_eq!(s.cost_mean, costs.iter().sum::<f64>() / 4.0);
    }
    assert_eq!(report.runs(), (report.trials + 1) * 4);
}

#[test]
fn the_mean_law_costs_a_feasible_candidate_its_mean() {
    let (file, plan) = planned(&robust_73(
        1.0,
        "seeds = 2\nk1 = [94.8, 100.0]\naggregate = \"mean\"",
    ));
    assert_eq!(
        plan.cases.robust().expect("robust").aggregate,
        Aggregate::Mean
    );
    let report = run(&file, &plan);
    let mut means = 0;
    for row in &report.history {
        let cases = cases_alone(&file, &plan, &report, row);
        let costs: Vec<f64> = cases.iter().map(|e| e.cost).collect();
        let all_feasible = cases
            .iter()
            .all(|e| !e.constraint_broken && e.detail.is_none());
        let expected = if all_feasible {
            means += 1;
            costs.iter().sum::<f64>() / costs.len() as f64
        } else {
            costs.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        };
        assert_eq!(row.evaluation.cost, expected, "{row:?}");
    }
    assert!(means > 0, "no candidate was feasible in every case");
}

#[test]
fn a_robust_tuning_is_the_same_on_every_run_whatever_the_thread_count() {
    let (file, plan) = planned(&robust_73(0.5, "seeds = 3\nk1 = [94.8, 100.0]"));
    let a = in_pool(1, &file, &plan);
    let b = in_pool(2, &file, &plan);
    let c = in_pool(2, &file, &plan);
    assert_eq!(a.history, b.history);
    assert_eq!(b.history, c.history);
    assert_eq!(a.baseline, b.baseline);
    assert_eq!(a.best, b.best);
    let lines = history_lines;
    assert_eq!(lines(&a), lines(&b));
    // history.csv carries each candidate's spread in the robust columns.
    let header = output::history_header(&plan);
    assert!(header.ends_with(&ROBUST_COLUMNS.join(",")), "{header}");
    let columns = header.split(',').count();
    assert!(lines(&a).iter().all(|l| l.split(',').count() == columns));
    let first = &a.history[0];
    let n_cases = lines(&a)[0]
        .split(',')
        .nth(columns - ROBUST_COLUMNS.len())
        .map(String::from);
    assert_eq!(n_cases.as_deref(), Some("6"), "{first:?}");
}

fn summary_of(file: &TuningFile, plan: &Plan, report: &Report) -> serde_json::Value {
    let info = RunInfo {
        mode: &TrialMode::Inproc,
        threads: 1,
        out_dir: std::path::Path::new("/nowhere"),
    };
    output::summary(file, plan, report, &info)
}

#[test]
fn the_summary_names_the_best_parameters_on_a_bound() {
    // One particle at the paper's gains: k = 4 on the lower bound of
    // [4, 10], delta = 5 well inside [1, 10].
    let text = format!(
        "{SCENARIO_71}\n[tuning]\nparticles = 1\ngenerations = 1\n[tuning.parameters]\n\"observer.k\" = [4.0, 10.0]\n\"surface.delta\" = [1.0, 10.0]\n"
    );
    let (file, plan) = planned(&text);
    let report = run(&file, &plan);
    let s = summary_of(&file, &plan, &report);
    assert_eq!(
        s["best"]["on_bounds"],
        serde_json::json!([{"parameter": "observer.k", "bound": "lower", "value": 4.0}])
    );
    let text = output::summary_text(&s);
    assert!(
        text.contains("warning: best observer.k = 4.0 is on its lower bound")
            && text.contains("lower that bound of tuning.parameters.\"observer.k\""),
        "{text}"
    );
    assert!(s["robust"].is_null() && s["best"]["robust"].is_null());

    // Nothing on a bound: an empty list, and no warning.
    let inside = format!(
        "{SCENARIO_71}\n[tuning]\nparticles = 1\ngenerations = 1\n[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n"
    );
    let (file, plan) = planned(&inside);
    let s = summary_of(&file, &plan, &run(&file, &plan));
    assert_eq!(s["best"]["on_bounds"], serde_json::json!([]));
    assert!(!output::summary_text(&s).contains("warning"));
}

#[test]
fn the_summary_reports_the_robust_figures_of_both_gain_sets() {
    let (file, plan) = planned(&robust_73(1.0, "seeds = 2\nk1 = [94.8, 100.0]"));
    let report = run(&file, &plan);
    let s = summary_of(&file, &plan, &report);
    assert_eq!(s["robust"]["cases"], 4);
    assert_eq!(s["robust"]["aggregate"], "worst");
    assert_eq!(s["runs"], (report.trials + 1) * 4);
    for key in ["baseline", "best"] {
        let r = &s[key]["robust"];
        assert_eq!(r["n_cases"], 4, "{key}");
        for figure in ["ey_inf_worst", "uc_inf_worst", "cost_max", "cost_mean"] {
            assert!(r[figure].as_f64().is_some(), "{key}.robust.{figure}: {r}");
        }
        assert!(r.get("ts_worst").is_some() && r.get("ts_mean").is_some());
    }
    let text = output::summary_text(&s);
    assert!(text.contains("robust cost: the worst of 4 cases"), "{text}");
    assert!(text.contains("scenario's gains worst t_s"), "{text}");
}

#[test]
fn a_stop_by_the_stall_rule_says_when_and_why() {
    let text = format!(
        "{}\n[tuning]\nparticles = 2\ngenerations = 40\nseed = 2\nstall_generations = 2\n[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n",
        SCENARIO_71.replace("duration = 10.0", "duration = 3.0")
    );
    let (file, plan) = planned(&text);
    let report = run(&file, &plan);
    assert_eq!(report.stop, nbeam_tuner::pso::StopReason::Stalled);
    let s = summary_of(&file, &plan, &report);
    let stall = &s["stall"];
    assert_eq!(stall["generations_run"], report.generations);
    assert_eq!(stall["last_generation"], report.generations - 1);
    assert_eq!(stall["generations_planned"], 40);
    assert_eq!(stall["stall_generations"], 2);
    let best_generation = report
        .best
        .as_ref()
        .and_then(|b| b.generation)
        .expect("best");
    assert_eq!(stall["best_generation"], best_generation);
    let line = output::summary_text(&s);
    let expected = format!(
        "the stall rule (tuning.stall_generations = 2): the best, from generation {best_generation}, did not improve for 2 generations, so the search stopped after generation {} ({} of 40 generations run)",
        report.generations - 1,
        report.generations
    );
    assert!(line.contains(&expected), "{line}");
    // A run of every generation has no stall record.
    let (file, plan) = planned(&text.replace("stall_generations = 2", "stall_generations = 100"));
    let report = run(&file, &plan);
    assert!(summary_of(&file, &plan, &report)["stall"].is_null());
}
