//! The typed summary writes the JSON the untyped one wrote, for both kinds
//! of run, and reads back what serde_json made of non-finite metrics.

use serde_json::{json, Value};

use super::*;

/// `supervisor simulate configs/paper-7.1-tsmc.toml --json`, as written
/// when the summary was an untyped JSON value.
const IN_PROCESS: &str = include_str!("../../testdata/inproc-summary.json");
/// `summary.json` of `supervisor run configs/paper-7.1-tsmc.toml --mode
/// lockstep`, likewise.
const PIPELINE: &str = include_str!("../../testdata/pipeline-summary.json");
/// What `supervisor run` printed for that run.
const PIPELINE_TEXT: &str = include_str!("../../testdata/pipeline-summary.txt");
/// `summary.json` of `supervisor run configs/paper-7.3-adaptive.toml --mode
/// realtime --duration 1`: an EKF, tick lateness, no settling time.
const REALTIME: &str = include_str!("../../testdata/realtime-summary.json");
/// What `supervisor run` printed for that run, with the reason for the
/// missing `t_s` the text now gives.
const REALTIME_TEXT: &str = include_str!("../../testdata/realtime-summary.txt");

fn value(text: &str) -> Value {
    serde_json::from_str(text).expect("the fixture is JSON")
}

/// A real pipeline run's summary.
pub(crate) fn pipeline_summary() -> RunSummary {
    RunSummary::from_json(PIPELINE).expect("the pipeline fixture reads")
}

fn in_process_summary() -> RunSummary {
    RunSummary::from_json(IN_PROCESS).expect("the in-process fixture reads")
}

#[test]
fn an_in_process_summary_written_untyped_reads_and_writes_back_the_same() {
    let s = in_process_summary();
    assert_eq!(
        serde_json::to_value(&s).expect("serialises"),
        value(IN_PROCESS)
    );
    assert!(s.pipeline.is_none() && s.processes.is_none() && s.ending.is_none());
    assert!(s.counters.controller_singularity_floored.is_some());
}

#[test]
fn a_pipeline_summary_written_untyped_reads_and_writes_back_the_same() {
    let realtime = RunSummary::from_json(REALTIME).expect("reads");
    assert_eq!(
        serde_json::to_value(&realtime).expect("serialises"),
        value(REALTIME)
    );
    let s = pipeline_summary();
    assert_eq!(
        serde_json::to_value(&s).expect("serialises"),
        value(PIPELINE)
    );
    assert_eq!(s.ending, Some(EndingSummary::Completed));
    let roles: Vec<&str> = s
        .processes
        .iter()
        .flatten()
        .map(|(r, _)| r.as_str())
        .collect();
    assert_eq!(roles, ["controller", "estimator", "logger", "plant"]);
}

#[test]
fn the_text_of_the_json_is_what_the_supervisor_wrote() {
    let stdout = format!("{}\n", in_process_summary().to_json().expect("serialises"));
    assert_eq!(stdout, IN_PROCESS);
    let file = pipeline_summary().to_json_pretty().expect("serialises");
    assert_eq!(file, PIPELINE);
    let realtime = RunSummary::from_json(REALTIME).expect("reads");
    assert_eq!(realtime.to_json_pretty().expect("serialises"), REALTIME);
}

#[test]
fn the_counters_have_four_keys_in_process_and_two_in_a_pipeline() {
    let keys = |s: &RunSummary| {
        let v = serde_json::to_value(&s.counters).expect("serialises");
        v.as_object().expect("an object").len()
    };
    assert_eq!(keys(&in_process_summary()), 4);
    assert_eq!(keys(&pipeline_summary()), 2);
}

#[test]
fn a_summary_survives_a_round_trip() {
    let realtime = RunSummary::from_json(REALTIME).expect("reads");
    for s in [in_process_summary(), pipeline_summary(), realtime] {
        let text = serde_json::to_string_pretty(&s).expect("serialises");
        assert_eq!(RunSummary::from_json(&text).expect("reads"), s);
    }
}

#[test]
fn a_diverging_runs_null_metrics_read_as_nan_and_write_back_as_null() {
    let mut v = value(IN_PROCESS);
    v["metrics"]["u_l2"] = Value::Null;
    v["metrics"]["ey_inf"] = Value::Null;
    v["final"]["x1"] = Value::Null;
    let s = RunSummary::from_value(v.clone()).expect("reads");
    let m = s.metrics.as_ref().expect("the metrics are kept");
    assert!(m.u_l2.is_nan() && m.ey_inf.is_nan());
    assert!(s.final_state.expect("the final state is kept").x1.is_nan());
    assert_eq!(serde_json::to_value(&s).expect("serialises"), v);
}

#[test]
fn metrics_this_version_cannot_read_do_not_lose_the_rest() {
    let mut v = value(PIPELINE);
    v["metrics"]
        .as_object_mut()
        .expect("metrics")
        .remove("settling_definition");
    let s = RunSummary::from_value(v).expect("reads");
    assert!(s.metrics.is_none());
    assert_eq!(
        s,
        RunSummary {
            metrics: None,
            ..pipeline_summary()
        }
    );
}

#[test]
fn a_summary_with_a_logger_that_left_no_report_reads() {
    let mut v = value(PIPELINE);
    for key in ["steps", "metrics", "final", "trajectory_digest"] {
        v[key] = Value::Null;
    }
    for key in ["incomplete_periods", "topics"] {
        v["pipeline"][key] = Value::Null;
    }
    let s = RunSummary::from_value(v.clone()).expect("reads");
    assert!(s.steps.is_none() && s.metrics.is_none() && s.final_state.is_none());
    assert_eq!(serde_json::to_value(&s).expect("serialises"), v);
}

#[test]
fn endings_are_tagged_by_kind() {
    let failed = EndingSummary::ProcessFailed {
        process: "estimator".to_string(),
        how: "killed by signal 9 (SIGKILL)".to_string(),
        tick: None,
    };
    let cases = [
        (EndingSummary::Completed, json!({"kind": "completed"})),
        (EndingSummary::Interrupted, json!({"kind": "interrupted"})),
        (
            failed,
            json!({"kind": "process_failed", "process": "estimator", "how": "killed by signal 9 (SIGKILL)", "tick": null}),
        ),
    ];
    for (ending, expected) in cases {
        assert_eq!(serde_json::to_value(&ending).expect("serialises"), expected);
        assert_eq!(
            serde_json::from_value::<EndingSummary>(expected).expect("reads"),
            ending
        );
    }
}

fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("nbeam-summary-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

#[test]
fn read_finds_none_without_a_file_and_names_the_file_it_cannot_read() {
    let dir = scratch("read");
    assert!(RunSummary::read(&dir)
        .expect("no file is no error")
        .is_none());
    std::fs::write(dir.join(FILE_NAME), PIPELINE).expect("writes");
    assert_eq!(
        RunSummary::read(&dir).expect("reads"),
        Some(pipeline_summary())
    );
    for (text, says) in [
        ("{", "not valid JSON"),
        ("{\"mode\": 3}", "not a run summary"),
    ] {
        std::fs::write(dir.join(FILE_NAME), text).expect("writes");
        let e = RunSummary::read(&dir).expect_err("an error").to_string();
        assert!(e.contains(FILE_NAME) && e.contains(says), "{e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_text_is_what_the_supervisor_printed() {
    assert_eq!(text(&pipeline_summary()), PIPELINE_TEXT);
    let realtime = RunSummary::from_json(REALTIME).expect("reads");
    assert_eq!(text(&realtime), REALTIME_TEXT);
}

#[test]
fn the_text_says_how_a_run_ended_and_what_was_restarted() {
    let mut s = pipeline_summary();
    s.ending = Some(EndingSummary::ProcessFailed {
        process: "estimator".to_string(),
        how: "exit status 1".to_string(),
        tick: Some(420),
    });
    s.restarts = Some(vec![RestartSummary {
        role: "controller".to_string(),
        how: "killed by signal 9 (SIGKILL)".to_string(),
        tick: None,
        at_s: 0.5,
        old_pid: 10,
        new_pid: 11,
    }]);
    let t = text(&s);
    assert!(
        t.contains("\n  FAILED: the estimator process exit status 1 (near period 420)\n"),
        "{t}"
    );
    assert!(
        t.contains("\n  restarted controller (pid 10 -> 11) at period null after it killed by signal 9 (SIGKILL)\n"),
        "{t}"
    );
    s.ending = Some(EndingSummary::Interrupted);
    assert!(text(&s).contains("\n  ended early: interrupted\n"));
}

#[test]
fn without_a_settling_time_the_text_says_which_band_was_never_kept() {
    let mut s = pipeline_summary();
    let m = s.metrics.as_mut().expect("metrics");
    m.settling_time = None;
    m.settling_band = 1e-3;
    let t = text(&s);
    assert!(
        t.contains("  t_s = – s (|x1| never stays within the band 0.001 before the end); "),
        "{t}"
    );
    s.metrics = None;
    assert!(text(&s).contains("\n  t_s = – s; \n"));
}
