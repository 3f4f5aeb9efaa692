use super::*;
use proptest::prelude::*;

const PAPER_FILES: [(&str, &str); 4] = [
    ("7.1", include_str!("../../../configs/paper-7.1-tsmc.toml")),
    (
        "7.2",
        include_str!("../../../configs/paper-7.2-tsmc-saturated.toml"),
    ),
    (
        "7.3",
        include_str!("../../../configs/paper-7.3-adaptive.toml"),
    ),
    ("7.4", include_str!("../../../configs/paper-7.4-smc.toml")),
];

fn adaptive_text() -> &'static str {
    PAPER_FILES[2].1
}

/// The paper's adaptive scenario with each `(from, to)` edit applied; an
/// edit whose text is not there fails the test rather than testing nothing.
fn adaptive_with(edits: &[(&str, &str)]) -> String {
    edits
        .iter()
        .fold(adaptive_text().to_string(), |text, (from, to)| {
            assert!(text.contains(from), "the scenario has no {from:?}");
            text.replace(from, to)
        })
}

fn problems_of(text: &str) -> Vec<Problem> {
    match Scenario::from_toml_str(text, "test.toml") {
        Err(ConfigError::Invalid { problems, .. }) => problems,
        other => panic!("expected validation problems, got {other:?}"),
    }
}

fn keys(problems: &[Problem]) -> Vec<&str> {
    problems.iter().map(|p| p.key.as_str()).collect()
}

#[test]
fn the_paper_scenarios_parse_and_validate() {
    for (section, text) in PAPER_FILES {
        let s = Scenario::from_toml_str(text, section).unwrap_or_else(|e| panic!("{e}"));
        assert!(s.validate().is_empty(), "{section}");
        // A scenario survives its own serialisation (the run directory keeps a copy).
        let again = Scenario::from_toml_str(&s.to_toml_string(), section).expect("round trip");
        assert_eq!(again, s, "{section}");
    }
}

#[test]
fn unknown_keys_are_rejected_with_their_name() {
    let text = adaptive_with(&[("[controller]\n", "[controller]\ngain_typo = 3\n")]);
    match Scenario::from_toml_str(&text, "my.toml") {
        Err(ConfigError::Parse { origin, message }) => {
            assert_eq!(origin, "my.toml");
            assert!(message.contains("gain_typo"), "{message}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn even_or_inverted_exponents_are_named() {
    let text = adaptive_with(&[("p0 = 1\n", "p0 = 2\n"), ("q2 = 3\n", "q2 = 1\n")]);
    let p = problems_of(&text);
    assert!(keys(&p).contains(&"controller.observer.p0"), "{p:?}");
    assert!(keys(&p).contains(&"controller.surface.p2"), "{p:?}");
}

#[test]
fn lemma_2_condition_p1_over_q1_above_one_half() {
    let text = adaptive_with(&[("p1 = 3\n", "p1 = 1\n"), ("q1 = 5\n", "q1 = 3\n")]);
    let p = problems_of(&text);
    assert_eq!(keys(&p), ["controller.surface.p1"]);
    assert!(p[0].rule.contains("1/2"), "{}", p[0].rule);
}

#[test]
fn every_problem_is_reported_at_once() {
    let text = adaptive_with(&[
        ("ts = 1e-3", "ts = -1e-3"),
        ("u_min = -30.0", "u_min = 20.0"),
        ("k = 5.0", "k = 0.0"),
        ("r = 0.01", "r = nan"),
    ]);
    let p = problems_of(&text);
    let k = keys(&p);
    for expected in [
        "timing.ts",
        "plant.saturation",
        "controller.observer.k",
        "estimator.ekf.r",
    ] {
        assert!(k.contains(&expected), "{expected} missing from {p:?}");
    }
    let err = Scenario::from_toml_str(&text, "bad.toml").expect_err("invalid");
    let shown = err.to_string();
    assert!(shown.starts_with("bad.toml: invalid scenario:"), "{shown}");
    assert!(shown.contains("u_min must be less than u_max"), "{shown}");
}

#[test]
fn sections_must_match_the_chosen_kinds() {
    let text = adaptive_with(&[("kind = \"tsmc_saturated\"", "kind = \"smc\"")]);
    let p = problems_of(&text);
    for expected in [
        "controller.observer",
        "controller.surface",
        "controller.tau",
        "controller.smc",
    ] {
        assert!(
            keys(&p).contains(&expected),
            "{expected} missing from {p:?}"
        );
    }
    let text = adaptive_with(&[("kind = \"ekf\"", "kind = \"measured\"")]);
    assert_eq!(keys(&problems_of(&text)), ["estimator.ekf"]);
}

#[test]
fn coefficients_and_beam_parameters_are_exclusive() {
    let text = adaptive_with(&[(
        "[plant]\n",
        "[model.beam]\nalpha = 0.1\nbeta = 0.1\nlambda = 0.5\n\n[plant]\n",
    )]);
    assert_eq!(
        keys(&problems_of(&text)),
        ["model.k1", "model.k2", "model.g"]
    );
}

#[test]
fn a_missing_file_names_the_path() {
    let err = Scenario::load(Path::new("/nonexistent/scenario.toml")).expect_err("missing");
    assert!(matches!(err, ConfigError::Read { .. }));
    assert!(err.to_string().contains("/nonexistent/scenario.toml"));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Whatever the bytes, parsing returns a value or an error; it never panics.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        let _ = Scenario::from_toml_str(&text, "fuzz.toml");
    }

    /// Corrupting one number of a valid scenario gives a scenario or an error
    /// naming a key, never a panic.
    #[test]
    fn corrupted_numbers_never_panic(pos in 0usize..4000, value in prop::sample::select(vec![
        "nan", "inf", "-inf", "0", "-1", "1e308", "-0.0", "3", "\"x\"", "[]",
    ])) {
        let base = adaptive_text();
        let digits: Vec<usize> = base.match_indices('=').map(|(i, _)| i).collect();
        let at = digits[pos % digits.len()];
        let end = base[at..].find('\n').map_or(base.len(), |e| at + e);
        let text = format!("{}= {}{}", &base[..at], value, &base[end..]);
        match Scenario::from_toml_str(&text, "fuzz.toml") {
            Ok(s) => prop_assert!(s.validate().is_empty()),
            Err(ConfigError::Invalid { problems, .. }) => prop_assert!(!problems.is_empty()),
            Err(_) => {}
        }
    }
}

#[test]
fn the_real_time_profile_sets_the_loop_processes_in_real_time_only() {
    use crate::role::Role;
    let mut s = Scenario::from_toml_str(adaptive_text(), "adaptive").expect("parses");
    s.pipeline.mode = ClockMode::Realtime;
    s.pipeline.rt_profile = RtProfile::On;
    for (role, priority) in [
        (Role::Plant, 50),
        (Role::Estimator, 49),
        (Role::Controller, 48),
    ] {
        let rt = s.settings(role).realtime.expect("options");
        assert_eq!(rt.fifo_priority, Some(priority), "{role:?}");
        assert_eq!(rt.cpu_dma_latency_us, Some(0), "{role:?}");
        assert!(rt.mlockall, "{role:?}");
    }
    let logger = s.settings(Role::Logger).realtime;
    assert!(logger.is_none_or(|c| c.fifo_priority.is_none() && !c.mlockall));
    // A role's own keys win.
    s.processes.controller = Some(ProcessConfig {
        fifo_priority: Some(10),
        cpu_dma_latency_us: Some(20),
        ..ProcessConfig::default()
    });
    let rt = s.settings(Role::Controller).realtime.expect("options");
    assert_eq!(
        (rt.fifo_priority, rt.cpu_dma_latency_us),
        (Some(10), Some(20))
    );
    // Off, or in lockstep, nothing of it.
    s.pipeline.rt_profile = RtProfile::Off;
    assert!(s
        .settings(Role::Plant)
        .realtime
        .is_none_or(|c| c.fifo_priority.is_none()));
    s.pipeline.rt_profile = RtProfile::On;
    s.pipeline.mode = ClockMode::Lockstep;
    assert!(s
        .settings(Role::Plant)
        .realtime
        .is_none_or(|c| c.fifo_priority.is_none()));
}
