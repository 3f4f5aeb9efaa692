//! The `supervisor` command line as a user meets it.

mod common;

use common::{config_with, json_of, supervisor, supervisor_ok, Scratch};

#[test]
fn simulate_without_config_runs_the_adaptive_scenario_and_prints_the_keys() {
    let v = json_of(&supervisor_ok(&["simulate", "--json"]));
    assert_eq!(v["scenario"], "adaptive");
    assert_eq!(v["mode"], "inproc");
    assert_eq!(v["steps"], 10_000);
    for key in [
        "u_l2",
        "u_inf",
        "uc_l2",
        "uc_inf",
        "ey_l2",
        "ey_inf",
        "ex_l2",
        "ex_inf",
        "settling_time",
        "settling_band",
        "prescribed_time_bound",
    ] {
        assert!(v["metrics"].get(key).is_some(), "metrics.{key} missing");
    }
    for key in ["x1", "x2", "k1_hat"] {
        assert!(v["final"][key].is_number(), "final.{key}");
    }
    let digest = v["trajectory_digest"].as_str().expect("digest");
    assert_eq!(digest.len(), 16);
}

#[test]
fn simulate_a_config_file_matches_the_embedded_copy() {
    let file = json_of(&supervisor_ok(&[
        "simulate",
        "../configs/paper-7.3-adaptive.toml",
        "--json",
    ]));
    let embedded = json_of(&supervisor_ok(&["simulate", "--json"]));
    assert_eq!(file["trajectory_digest"], embedded["trajectory_digest"]);
}

#[test]
fn table2_rows_are_the_four_scenarios() {
    let v = json_of(&supervisor_ok(&["table2", "--json", "--mc", "3"]));
    let names: Vec<&str> = v["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| r["scenario"].as_str().expect("name"))
        .collect();
    assert_eq!(names, ["tsmc", "tsmc_saturated", "adaptive", "smc"]);
    // Only the noisy row has a Monte Carlo; the deterministic rows are as
    // they were.
    for (i, row) in v["rows"].as_array().expect("rows").iter().enumerate() {
        assert_eq!(row["mc"].is_object(), i == 2, "row {i}: {:#}", row["mc"]);
    }
    let ey = &v["rows"][2]["mc"]["ey_inf"];
    assert_eq!(
        (&ey["n"], &v["rows"][2]["mc_seeds"]),
        (&3.into(), &3.into())
    );
    let (p5, mean, p95) = (ey["p5"].as_f64(), ey["mean"].as_f64(), ey["p95"].as_f64());
    assert!(p5 <= mean && mean <= p95, "{ey:#}");
    assert!(ey["sd"].as_f64() > Some(0.0), "three seeds differ: {ey:#}");
}

/// The paper's noisy row reproduced as a Monte Carlo: the mean of ‖e_y‖∞
/// over seeds 1..=20 within 1 % of the paper's 1.1837 (one seed alone is
/// 6.8 % off), and the spread printed beside it.
#[test]
fn table2_mc_20_puts_the_adaptive_rows_mean_within_one_percent_of_the_paper() {
    let v = json_of(&supervisor_ok(&["table2", "--json", "--mc", "20"]));
    let row = &v["rows"][2];
    let paper = row["paper"]["ey_inf"]["paper"]
        .as_f64()
        .unwrap_or_else(|| panic!("paper ey_inf: {:#}", row["paper"]));
    let mean = row["mc"]["ey_inf"]["mean"].as_f64().expect("mean");
    assert!(
        ((mean - paper) / paper).abs() < 0.01,
        "mean {mean} against the paper's {paper}"
    );
    let text =
        String::from_utf8_lossy(&supervisor_ok(&["table2", "--mc", "20"]).stdout).into_owned();
    assert!(
        text.contains("over seeds 1..=20") && text.contains("ey_inf"),
        "{text}"
    );
}

#[test]
fn a_config_error_exits_2_and_names_file_and_key() {
    let scratch = Scratch::new("cli");
    let bad = scratch.0.join("bad.toml");
    let text = std::fs::read_to_string("../configs/paper-7.1-tsmc.toml")
        .expect("config")
        .replace("q1 = 5", "q1 = 4");
    std::fs::write(&bad, text).expect("write");
    let out = supervisor(&["simulate", bad.to_str().expect("utf-8 path")]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml"), "{err}");
    assert!(err.contains("controller.surface.q1"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    let missing = supervisor(&["simulate", "/nonexistent.toml"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent.toml"));
}

/// A plant command that fails before it opens its services (a Python
/// without the iceoryx2 package, a missing driver library) is a failed
/// process: exit status 3, naming the plant and quoting its log.
#[test]
fn a_plant_that_exits_before_opening_its_services_fails_the_run_with_status_3() {
    let scratch = Scratch::new("early-exit");
    let plant = "[processes.plant]\ncommand = [\"sh\", \"-c\", \"echo 'ModuleNotFoundError: iceoryx2' >&2; exit 1\"]\n";
    let base = "../configs/paper-7.2-tsmc-saturated.toml";
    let config = config_with(&scratch.0, "early-exit.toml", base, plant);
    let out = supervisor(&[
        "run",
        &config,
        "--mode",
        "lockstep",
        "--out",
        scratch.path(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "stderr: {err}");
    assert!(err.contains("plant"), "{err}");
    assert!(err.contains("ModuleNotFoundError: iceoryx2"), "{err}");
}
