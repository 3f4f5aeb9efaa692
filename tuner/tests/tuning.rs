//! The tuner on the paper's 7.1 scenario, in-process.

mod common;

use common::{history_lines, in_pool, run};

use nbeam_shared::Scenario;
use nbeam_tuner::cost::{CostModel, Status, Trial};
use nbeam_tuner::output;
use nbeam_tuner::space::Gain;
use nbeam_tuner::tune::{Event, Options, TrialMode};
use nbeam_tuner::{trial, Plan, TuningFile};

fn example(particles: u32, generations: u32, seed: u64) -> (TuningFile, Plan) {
    let mut file = TuningFile::from_toml_str(nbeam_tuner::EXAMPLE, "example").expect("parses");
    file.tuning.particles = particles;
    file.tuning.generations = generations;
    file.tuning.seed = seed;
    file.tuning.include_scenario = true;
    let plan = file.plan().expect("valid");
    (file, plan)
}

#[test]
fn tuning_7_1_never_does_worse_than_the_papers_gains() {
    // Particle 0 of generation 0 starts at the scenario's own (the paper's)
    // gains, and the global best only ever improves, so the best is at most
    // their cost; a small swarm already finds a faster stabilisation.
    let (file, plan) = example(8, 4, 1);
    let report = run(&file, &plan);
    let baseline = report.baseline.as_ref().expect("baseline");
    let best = report.best.as_ref().expect("best");
    assert!(report.scenario_inside);
    assert_eq!(baseline.evaluation.status, Status::Settled);
    // The paper's 7.1 stabilisation time on this grid and band (README: 1.86 s).
    let ts = baseline.evaluation.settling_time.expect("settles");
    assert!((ts - 1.861).abs() < 1e-9, "{ts}");
    assert_eq!(baseline.evaluation.cost, ts);
    // The seeded particle is the baseline, bit for bit.
    let first = &report.history[0];
    assert_eq!((first.generation, first.particle), (Some(0), 0));
    assert_eq!(first.position, baseline.position);
    assert_eq!(first.evaluation, baseline.evaluation);
    assert!(best.evaluation.cost <= baseline.evaluation.cost);
    assert_eq!(report.history.len(), 32);
    assert_eq!(report.trials, 32);
    // The best is the lowest cost in the history and inside the bounds.
    let lowest = report
        .history
        .iter()
        .map(|r| r.evaluation.cost)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best.evaluation.cost, lowest);
    for (d, x) in plan.space.dimensions.iter().zip(&best.position) {
        let (lo, hi) = d.bounds();
        assert!((lo..=hi).contains(x), "{}: {x}", d.name());
    }
    // Its scenario runs again to the same cost and trajectory.
    let scenario = output::scenario_of(&file, &plan, best);
    let again = CostModel::new(&file.scenario, &plan.constraints)
        .evaluate(&trial::inproc_trial(&scenario))
        .expect("costed");
    assert_eq!(again, best.evaluation);
    // best.toml is a complete scenario with those gains, without [tuning].
    let text = output::best_toml(&file, &plan, best).expect("best.toml");
    assert!(!text.contains("[tuning"));
    let parsed = Scenario::from_toml_str(&text, "best.toml").expect("parses");
    assert_eq!(parsed, scenario);
    for (d, v) in plan.space.dimensions.iter().zip(&best.position) {
        if let nbeam_tuner::space::Dimension::Continuous { gain, .. } = d {
            assert_eq!(gain.get(&parsed), Some(*v));
        }
    }
    // The cost figure's data: the best so far never rises and ends at the best.
    let per_generation = output::cost_per_generation(&report);
    assert_eq!(per_generation.len(), 4);
    assert!(per_generation.windows(2).all(|w| w[1].1 <= w[0].1));
    assert_eq!(per_generation[3].1, best.evaluation.cost);
    assert!(per_generation.iter().all(|(_, b, mean)| b <= mean));
    println!(
        "paper's gains: cost {}; best of 32 trials: cost {} at {:?}",
        baseline.evaluation.cost, best.evaluation.cost, best.values
    );
}

#[test]
fn a_seed_reproduces_the_tuning_whatever_the_thread_count() {
    let (mut file, _) = example(6, 3, 11);
    file.scenario.timing.duration = 4.0;
    let plan = file.plan().expect("valid");
    let a = in_pool(1, &file, &plan);
    let b = in_pool(2, &file, &plan);
    assert_eq!(a.history, b.history);
    assert_eq!(a.best, b.best);
    let csv = history_lines;
    assert_eq!(csv(&a), csv(&b));
    let (mut other, _) = example(6, 3, 12);
    other.scenario.timing.duration = 4.0;
    let c = in_pool(2, &other, &other.plan().expect("valid"));
    assert_ne!(a.history, c.history, "another seed searches elsewhere");
}

#[test]
fn a_diverging_candidate_costs_the_failure_penalty_and_the_tuning_goes_on() {
    let (file, plan) = example(1, 1, 1);
    let model = CostModel::new(&file.scenario, &plan.constraints);
    let mut s = file.scenario.clone();
    Gain::SurfaceDelta.set(&mut s, 1e6);
    let e = model.evaluate(&trial::inproc_trial(&s)).expect("costed");
    assert_eq!(e.status, Status::NonFinite, "{e:?}");
    assert_eq!(e.cost, 4.0 * (file.scenario.timing.duration + 1.0));

    // A search whose range is mostly divergent still ends with a finite best.
    let text = format!(
        "{}\n[tuning]\nparticles = 10\ngenerations = 2\ninclude_scenario = false\n[tuning.parameters]\n\"surface.delta\" = [1.0, 5e3]\n",
        include_str!("../../configs/paper-7.1-tsmc.toml")
    );
    let file = TuningFile::from_toml_str(&text, "t").expect("parses");
    let plan = file.plan().expect("valid");
    let report = run(&file, &plan);
    assert_eq!(report.history.len(), 20);
    assert!(
        report.failed_trials() > 0,
        "the range should hold divergent gains"
    );
    assert!(report.history.iter().all(|r| r.evaluation.cost.is_finite()));
    assert!(report.best.expect("best").evaluation.cost < model.failure());
}

#[test]
fn a_panicking_trial_is_caught_and_costed() {
    let (file, plan) = example(1, 1, 1);
    let model = CostModel::new(&file.scenario, &plan.constraints);
    let t = trial::guarded(|| panic!("boom"));
    assert_eq!(t, Trial::Panicked("boom".to_string()));
    let e = model.evaluate(&t).expect("costed");
    assert_eq!(e.status, Status::Panicked);
    assert_eq!(e.cost, model.failure());
    assert_eq!(e.detail.as_deref(), Some("boom"));
}

#[test]
fn the_stop_flag_ends_the_tuning_after_the_current_generation() {
    let (file, plan) = example(4, 10, 1);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let options = Options {
        mode: TrialMode::Inproc,
        dir: std::env::temp_dir(),
        keep_trials: false,
        stop: Some(&stop),
        resume: None,
    };
    let mut generations_seen = 0;
    let report = nbeam_tuner::tune(&file, &plan, &options, &mut |e| {
        if let Event::Generation { index, .. } = e {
            generations_seen += 1;
            if index == 1 {
                stop.store(true, std::sync::atomic::Ordering::SeqCst);
            }
        }
    })
    .expect("tunes");
    assert_eq!(generations_seen, 2);
    assert_eq!(report.generations, 2);
    assert_eq!(report.history.len(), 8);
    assert!(report.interrupted());
    assert!(report.best.is_some());
}

/// Trials in lanes (full groups, a short group filled up, a group too small
/// for lanes) give each trial exactly its one-by-one result.
#[test]
fn trials_in_lanes_are_the_trials_one_by_one() {
    let (file, _) = example(1, 1, 1);
    for n in [8 + 5, 2, 16] {
        let scenarios: Vec<Scenario> = (0..n)
            .map(|i| {
                let mut s = file.scenario.clone();
                let obs = s.controller.observer.as_mut().expect("7.1 has an observer");
                obs.k = 1.0 + 0.7 * i as f64;
                s
            })
            .collect();
        // Compatible, so every group of four or more takes the lane path.
        assert!(nbeam_supervisor::inproc::lanes::compatible(&scenarios));
        let together = trial::inproc_trials(&scenarios);
        assert_eq!(together.len(), n);
        for (i, (s, t)) in scenarios.iter().zip(&together).enumerate() {
            assert!(matches!(t, Trial::Ran(_)), "{n} trials, trial {i}: {t:?}");
            assert_eq!(t, &trial::inproc_trial(s), "{n} trials, trial {i}");
        }
    }
}
