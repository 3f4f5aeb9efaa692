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
    let v = json_of(&supervisor_ok(&["table2", "--json", "--seeds", "2"]));
    let names: Vec<&str> = v["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|r| r["scenario"].as_str().expect("name"))
        .collect();
    assert_eq!(names, ["tsmc", "tsmc_saturated", "adaptive", "smc"]);
    assert!(v["rows"][2]["ensemble"]["ey_inf_mean"].is_number());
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
