//! The `[tuning]` section: parsing beside a strict scenario, and validation
//! messages that name the key to fix.

use nbeam_tuner::config::Aggregate;
use nbeam_tuner::space::Dimension;
use nbeam_tuner::{LoadError, TuningFile};

const SCENARIO_71: &str = include_str!("../../configs/paper-7.1-tsmc.toml");
const SCENARIO_72: &str = include_str!("../../configs/paper-7.2-tsmc-saturated.toml");
const SCENARIO_73: &str = include_str!("../../configs/paper-7.3-adaptive.toml");
const SCENARIO_74: &str = include_str!("../../configs/paper-7.4-smc.toml");
const ROBUST_73: &str = include_str!("../../configs/tune-7.3-robust.toml");

fn with_tuning(scenario: &str, tuning: &str) -> String {
    format!("{scenario}\n{tuning}")
}

/// The problems of a file that parses, as "key: rule" lines.
fn problems(text: &str) -> Vec<String> {
    let file = TuningFile::from_toml_str(text, "test.toml").expect("parses");
    file.problems().iter().map(|p| p.to_string()).collect()
}

fn has(problems: &[String], key: &str, words: &[&str]) {
    let found = problems
        .iter()
        .any(|p| p.starts_with(&format!("{key}: ")) && words.iter().all(|w| p.contains(w)));
    assert!(found, "no problem at {key} with {words:?} in {problems:#?}");
}

#[test]
fn the_example_parses_and_plans() {
    let file = TuningFile::from_toml_str(nbeam_tuner::EXAMPLE, "example").expect("parses");
    let plan = file.plan().expect("valid");
    assert_eq!(file.scenario.name, "tsmc");
    assert!(!plan.space.dimensions.is_empty());
    // The scenario part is the paper's file, unchanged.
    let paper = nbeam_shared::Scenario::from_toml_str(SCENARIO_71, "7.1").expect("7.1");
    assert_eq!(file.scenario, paper);
    // The paper's gains are inside the example's bounds.
    assert!(plan.space.point_of(&file.scenario).1);
}

#[test]
fn integer_bounds_and_both_inertia_forms_are_accepted() {
    for inertia in ["0.7", "1", "{ start = 0.9, end = 0.4 }"] {
        let text = with_tuning(
            SCENARIO_71,
            &format!(
                "[tuning]\ninertia = {inertia}\n[tuning.parameters]\n\"observer.k\" = [1, 10]\n"
            ),
        );
        let plan = TuningFile::from_toml_str(&text, "t")
            .expect("parses")
            .plan()
            .expect("valid");
        assert_eq!(
            plan.space.dimensions[0],
            Dimension::Continuous {
                gain: nbeam_tuner::space::Gain::ObserverK,
                lower: 1.0,
                upper: 10.0
            }
        );
    }
}

#[test]
fn bounds_are_checked_against_the_scenario_rules() {
    let p = problems(&with_tuning(
        SCENARIO_71,
        r#"
[tuning]
[tuning.parameters]
"observer.k" = [0.0, 10.0]
"surface.delta" = [5.0, 1.0]
"surface.mu" = [nan, 1.0]
"surface.gamma" = [1.0, 2.0]
"tau" = [1.0, 2.0]
"smc.k" = [1.0, 2.0]
"surface.p1/q1" = [1.0, 2.0]
"#,
    ));
    has(
        &p,
        "tuning.parameters.\"observer.k\"",
        &["lower bound 0", "controller.observer.k", "greater than 0"],
    );
    has(
        &p,
        "tuning.parameters.\"surface.delta\"",
        &["less than the upper bound"],
    );
    has(&p, "tuning.parameters.\"surface.mu\"", &["finite"]);
    has(
        &p,
        "tuning.parameters.\"surface.gamma\"",
        &["not a tunable gain", "observer.k", "surface.delta"],
    );
    has(
        &p,
        "tuning.parameters.\"tau\"",
        &["controller.kind = \"tsmc\""],
    );
    has(
        &p,
        "tuning.parameters.\"smc.k\"",
        &["controller.kind = \"tsmc\""],
    );
    has(
        &p,
        "tuning.parameters.\"surface.p1/q1\"",
        &["[tuning.discrete]"],
    );
    assert_eq!(p.len(), 7, "one problem per broken rule: {p:#?}");
}

#[test]
fn the_gains_depend_on_the_controller_kind() {
    let tau = with_tuning(SCENARIO_72, "[tuning.parameters]\n\"tau\" = [1.0, 5.0]\n");
    assert!(problems(&tau).is_empty(), "{:?}", problems(&tau));
    let smc = with_tuning(
        SCENARIO_74,
        "[tuning.parameters]\n\"smc.k\" = [0.5, 5.0]\n\"observer.k\" = [1.0, 2.0]\n[tuning.discrete]\n\"surface.p1/q1\" = [[3, 5]]\n",
    );
    let p = problems(&smc);
    has(
        &p,
        "tuning.parameters.\"observer.k\"",
        &["\"smc\"", "smc.upsilon, smc.k"],
    );
    has(&p, "tuning.discrete.\"surface.p1/q1\"", &["\"smc\""]);
    assert_eq!(p.len(), 2, "{p:#?}");
}

#[test]
fn discrete_choices_must_satisfy_the_scenario_rules() {
    let p = problems(&with_tuning(
        SCENARIO_71,
        r#"
[tuning.discrete]
"surface.p1/q1" = [[3, 5], [1, 3], [4, 5], [5, 7], [3, 5]]
"surface.p2/q2" = [[3, 1]]
"observer.p0/q0" = []
"surface.p9/q9" = [[1, 3]]
"#,
    ));
    has(
        &p,
        "tuning.discrete.\"surface.p1/q1\"[1]",
        &["1/3", "must exceed 1/2"],
    );
    has(&p, "tuning.discrete.\"surface.p1/q1\"[2]", &["4/5", "odd"]);
    has(
        &p,
        "tuning.discrete.\"surface.p1/q1\"[4]",
        &["listed twice"],
    );
    has(
        &p,
        "tuning.discrete.\"surface.p2/q2\"[0]",
        &["3/1", "less than q2"],
    );
    has(&p, "tuning.discrete.\"observer.p0/q0\"", &["at least one"]);
    has(
        &p,
        "tuning.discrete.\"surface.p9/q9\"",
        &["observer.p0/q0, surface.p1/q1, surface.p2/q2"],
    );
    assert_eq!(p.len(), 6, "{p:#?}");
}

#[test]
fn swarm_settings_are_checked_with_their_keys() {
    let p = problems(&with_tuning(
        SCENARIO_71,
        r#"
[tuning]
particles = 0
generations = 0
inertia = { start = -1.0, end = 0.4 }
c1 = -1.0
c2 = inf
vmax_fraction = 1.5
stall_generations = 0
[tuning.constraints]
uc_inf_max = -3.0
deadline_miss_penalty = -1.0
"#,
    ));
    for key in [
        "tuning.particles",
        "tuning.generations",
        "tuning.inertia.start",
        "tuning.c1",
        "tuning.c2",
        "tuning.vmax_fraction",
        "tuning.stall_generations",
        "tuning.constraints.uc_inf_max",
        "tuning.constraints.deadline_miss_penalty",
        "tuning.parameters",
    ] {
        has(&p, key, &[]);
    }
    assert_eq!(p.len(), 10, "{p:#?}");
    let err = TuningFile::from_toml_str(
        &with_tuning(SCENARIO_71, "[tuning]\nparticles = 0\n"),
        "bad.toml",
    )
    .expect("parses")
    .plan()
    .expect_err("invalid");
    let text = err.to_string();
    assert!(
        text.starts_with("bad.toml: invalid [tuning] section:"),
        "{text}"
    );
    assert!(
        text.contains("  - tuning.particles: must be between 1 and 100000 (got 0)"),
        "{text}"
    );
}

#[test]
fn parse_errors_point_at_the_line_of_the_users_file() {
    let scenario_lines = SCENARIO_71.lines().count();
    // A typo inside [tuning], on the line after its header.
    let text = with_tuning(SCENARIO_71, "[tuning]\npartcles = 3\n");
    let err = TuningFile::from_toml_str(&text, "f.toml").expect_err("unknown key");
    let msg = err.to_string();
    assert!(matches!(err, LoadError::Parse { .. }), "{msg}");
    assert!(msg.contains("partcles"), "{msg}");
    assert!(
        msg.contains(&format!("line {}", scenario_lines + 3)),
        "{msg}"
    );

    // A typo in the scenario after the [tuning] tables keeps its line too.
    let text = format!(
        "{}\n[tuning]\nseed = 2\n[tuning.parameters]\n\"observer.k\" = [1.0, 2.0]\n[pipeline]\nmdoe = \"lockstep\"\n",
        SCENARIO_71
    );
    let err = TuningFile::from_toml_str(&text, "f.toml").expect_err("unknown key");
    let msg = err.to_string();
    assert!(matches!(err, LoadError::Scenario(_)), "{msg}");
    assert!(msg.contains("mdoe"), "{msg}");
    assert!(
        msg.contains(&format!("line {}", scenario_lines + 7)),
        "{msg}"
    );

    let err = TuningFile::from_toml_str(
        &with_tuning(SCENARIO_71, "[tuning]\ninertia = \"fast\"\n"),
        "f.toml",
    )
    .expect_err("bad inertia");
    assert!(
        err.to_string()
            .contains("a number (constant inertia) or a table { start = .., end = .. }"),
        "{err}"
    );
}

#[test]
fn a_file_without_tuning_or_with_a_bad_scenario_is_refused() {
    let err = TuningFile::from_toml_str(SCENARIO_71, "plain.toml").expect_err("no [tuning]");
    assert!(matches!(err, LoadError::NoTuning { .. }));
    assert!(err.to_string().contains("[tuning.parameters]"), "{err}");

    let bad = SCENARIO_71.replace("ts = 1e-3", "ts = -1e-3");
    let err = TuningFile::from_toml_str(
        &with_tuning(&bad, "[tuning.parameters]\n\"observer.k\" = [1.0, 2.0]\n"),
        "f.toml",
    )
    .expect_err("invalid scenario");
    assert!(matches!(err, LoadError::Scenario(_)));
    assert!(err.to_string().contains("timing.ts"), "{err}");
}

#[test]
fn dotted_tuning_keys_at_the_top_are_taken_out_too() {
    let text = format!(
        "tuning.seed = 4\ntuning.parameters.\"observer.k\" = [1.0, 2.0]\n{}",
        SCENARIO_71
    );
    let file = TuningFile::from_toml_str(&text, "f.toml").expect("parses");
    assert_eq!(file.tuning.seed, 4);
    assert!(file.plan().is_ok());
}

#[test]
fn the_robust_example_plans_sixty_cases_around_the_papers_scenario() {
    let file = TuningFile::from_toml_str(ROBUST_73, "robust").expect("parses");
    let plan = file.plan().expect("valid");
    // The scenario part is the paper's 7.3 file but for its settling band
    // (the file says why).
    let mut paper = nbeam_shared::Scenario::from_toml_str(SCENARIO_73, "7.3").expect("7.3");
    assert_eq!(paper.metrics.settling_band, 2e-5);
    paper.metrics.settling_band = 0.5;
    assert_eq!(file.scenario, paper);
    assert_eq!(plan.cases.len(), 60);
    let robust = plan.cases.robust().expect("robust");
    assert_eq!(robust.aggregate, Aggregate::Worst);
    assert_eq!((robust.first_seed, robust.seeds), (7, 20));
    assert_eq!(robust.nominal_k1, 97.4);
    assert!(
        plan.to_string().contains("robust: worst of 60 cases"),
        "{plan}"
    );
    assert!(
        plan.space.point_of(&file.scenario).1,
        "the paper's gains are inside"
    );
}

#[test]
fn robust_defaults_are_one_seed_the_models_k1_and_the_worst_case() {
    let text = with_tuning(
        SCENARIO_73,
        "[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n[tuning.robust]\n",
    );
    let file = TuningFile::from_toml_str(&text, "t").expect("parses");
    let plan = file.plan().expect("valid");
    let robust = plan.cases.robust().expect("robust");
    assert_eq!((robust.seeds, robust.k1.clone()), (1, None));
    assert_eq!(robust.aggregate, Aggregate::Worst);
    assert_eq!(plan.cases.len(), 1);
    // Without the table, no robust cost at all.
    let text = with_tuning(
        SCENARIO_73,
        "[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n",
    );
    let plan = TuningFile::from_toml_str(&text, "t")
        .expect("parses")
        .plan()
        .expect("valid");
    assert!(plan.cases.robust().is_none());
    assert_eq!(plan.cases.len(), 1);
}

#[test]
fn robust_settings_are_checked_with_their_keys() {
    let p = problems(&with_tuning(
        SCENARIO_73,
        r#"
[tuning.parameters]
"observer.k" = [1.0, 10.0]
[tuning.robust]
seeds = 0
k1 = [94.8, nan, 94.8, 100.0]
"#,
    ));
    has(&p, "tuning.robust.seeds", &["between 1 and 10000", "got 0"]);
    has(&p, "tuning.robust.k1[1]", &["finite"]);
    has(&p, "tuning.robust.k1[2]", &["94.8", "listed twice"]);
    assert_eq!(p.len(), 3, "{p:#?}");

    let p = problems(&with_tuning(
        SCENARIO_73,
        "[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n[tuning.robust]\nk1 = []\n",
    ));
    has(&p, "tuning.robust.k1", &["lists no value", "leave it out"]);
    assert_eq!(p.len(), 1, "{p:#?}");
}

#[test]
fn several_seeds_of_a_scenario_without_noise_are_refused() {
    // 7.1 has no [plant.noise]: every seed would run the same trial.
    let p = problems(&with_tuning(
        SCENARIO_71,
        "[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n[tuning.robust]\nseeds = 5\nk1 = [94.8, 100.0]\n",
    ));
    has(
        &p,
        "tuning.robust.seeds",
        &["is 5", "no noise", "seeds = 1"],
    );
    assert_eq!(p.len(), 1, "{p:#?}");
    // K1 values alone are a robust cost for it.
    let text = with_tuning(
        SCENARIO_71,
        "[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n[tuning.robust]\nk1 = [94.8, 100.0]\naggregate = \"mean\"\n",
    );
    let plan = TuningFile::from_toml_str(&text, "t")
        .expect("parses")
        .plan()
        .expect("valid");
    assert_eq!(plan.cases.len(), 2);
    assert_eq!(
        plan.cases.robust().expect("robust").aggregate,
        Aggregate::Mean
    );
}

#[test]
fn robust_typos_are_parse_errors_naming_the_key() {
    for (table, words) in [
        ("seed = 3", vec!["seed", "unknown field"]),
        ("aggregate = \"median\"", vec!["median", "worst", "mean"]),
        ("k1 = 97.4", vec!["k1"]),
    ] {
        let text = with_tuning(
            SCENARIO_73,
            &format!(
                "[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n[tuning.robust]\n{table}\n"
            ),
        );
        let err = TuningFile::from_toml_str(&text, "f.toml").expect_err(table);
        let msg = err.to_string();
        assert!(matches!(err, LoadError::Parse { .. }), "{msg}");
        assert!(msg.starts_with("f.toml: "), "{msg}");
        for w in &words {
            assert!(msg.contains(w), "{table}: {w} not in {msg}");
        }
    }
}
