//! The plant swapped for the foreign-language example actuator
//! (examples/python_actuator/actuator.py over the iceoryx2 Python package).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::MutexGuard;
use std::time::{Duration, Instant};

use common::{
    assert_no_process_left, children_matching, exclusive, json_of, role_logs, supervisor_command,
    wait_for, Scratch,
};

/// What each test needs: the interpreter with the iceoryx2 package (the
/// checkout's `.venv`, made on first use), the machine to itself, and a
/// scratch directory; `None` only when the machine has no Python.
fn setup(tag: &str) -> Option<(String, MutexGuard<'static, ()>, Scratch)> {
    let Some(python) = nbeam_testkit::python::interpreter(&common::workspace()) else {
        eprintln!("skipped: no Python interpreter on this machine");
        return None;
    };
    Some((python, exclusive(), Scratch::new(tag)))
}

/// `supervisor <sub> <config> --out <out>` with the actuator's interpreter,
/// in this test binary's iceoryx2 domain (the actuator loads it too, from
/// the same variable).
fn actuator_command(python: &str, sub: &str, config: &Path, out: &str) -> Command {
    let mut cmd = supervisor_command();
    cmd.arg(sub)
        .arg(config)
        .args(["--out", out])
        .env("NBEAM_PYTHON", python)
        .current_dir(common::workspace());
    cmd
}

/// `supervisor run <config> <args> --no-report`, to its end.
fn run(python: &str, config: &Path, out: &str, args: &[&str]) -> Output {
    actuator_command(python, "run", config, out)
        .args(args)
        .arg("--no-report")
        .output()
        .expect("supervisor runs")
}

fn check(python: &str, config: &Path, out: &str) -> Output {
    actuator_command(python, "check", config, out)
        .output()
        .expect("supervisor runs")
}

fn with_plant_args(extra: &str, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(common::workspace().join("configs/python-actuator.toml"))
        .expect("config");
    let text = text.replace(
        "actuator.py \\\"$@\\\"",
        &format!("actuator.py {extra} \\\"$@\\\""),
    );
    let path = dir.join("actuator.toml");
    std::fs::write(&path, text).expect("write config");
    path
}

#[test]
fn the_python_actuator_closes_the_loop_in_lockstep_and_in_real_time() {
    let Some((py, _machine, scratch)) = setup("actuator") else {
        return;
    };
    let config = common::workspace().join("configs/python-actuator.toml");
    for mode in ["lockstep", "realtime"] {
        let out = run(&py, &config, scratch.path(), &["--mode", mode, "--json"]);
        let s = json_of(&out);
        assert_eq!(out.status.code(), Some(0), "{mode}: {s:#}");
        assert_eq!(s["pipeline"]["samples_lost"], 0, "{mode}");
        // No truth from a foreign plant: metrics judge the measured output.
        assert_eq!(s["pipeline"]["topics"]["truth"]["received"], 0, "{mode}");
        let band = s["metrics"]["settling_band"].as_f64().expect("band");
        let x1 = s["final"]["x1"].as_f64().expect("final x1");
        assert!(
            x1.abs() <= band,
            "{mode}: |x1| = {x1} at the end, band {band}"
        );
        assert!(
            s["metrics"]["settling_time"].is_number(),
            "{mode}: never settled"
        );
        // The applied command comes from the actuator's own report (the next
        // measurement's u_applied), so its norms exist without a truth topic.
        let u_inf = s["metrics"]["u_inf"].as_f64().expect("u_inf is a number");
        assert!(u_inf > 0.0 && u_inf.is_finite(), "{mode}: u_inf {u_inf}");
        assert_no_process_left(&s, mode);
    }
}

#[test]
fn a_mismatched_sample_type_is_named_before_the_loop_starts() {
    let Some((py, _machine, scratch)) = setup("actuator-wrong") else {
        return;
    };
    let config = with_plant_args("--wrong-layout", &scratch.0);
    let started = Instant::now();
    let out = run(&py, &config, scratch.path(), &["--mode", "lockstep"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "{err}");
    assert!(err.contains("/measurement"), "{err}");
    assert!(
        err.contains("nbeam::Measurement (64 bytes, alignment 8)"),
        "{err}"
    );
    assert!(err.contains("(8 bytes, alignment 4)"), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(15),
        "took {:?}",
        started.elapsed()
    );
    // Nothing of the run is left running.
    let stragglers = Command::new("pgrep")
        .args(["-f", scratch.path()])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default();
    assert!(stragglers.is_empty(), "left running: {stragglers}");

    // `supervisor check` finds the same mismatch without running the loop,
    // and passes the actuator as shipped.
    let out = check(&py, &config, scratch.path());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_ne!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("/measurement") && err.contains("(8 bytes, alignment 4)"),
        "{err}"
    );
    let good = common::workspace().join("configs/python-actuator.toml");
    let out = check(&py, &good, scratch.path());
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("ABI's layouts"));
}

#[test]
fn when_commands_stop_the_actuator_applies_the_safe_command() {
    let Some((py, _machine, scratch)) = setup("actuator-stall") else {
        return;
    };
    let config = common::workspace().join("configs/python-actuator.toml");
    let child = actuator_command(&py, "run", &config, scratch.path())
        .args(["--duration", "3", "--json", "--no-report"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn supervisor");
    let controller = wait_for(Duration::from_secs(10), Duration::from_millis(20), || {
        let found = children_matching(child.id(), "node controller")
            .first()
            .copied();
        found.ok_or("no controller process appeared".to_string())
    });
    // Wait until the loop is running (the logger has joined 1000 periods),
    // however long the Python start took, then stall the controller.
    let rows = |dir: &Path| match dir.join("run.mcap").exists() {
        true => common::logged_periods(dir).len(),
        false => 0,
    };
    let run_dir = wait_for(Duration::from_secs(15), Duration::from_millis(100), || {
        let dirs = std::fs::read_dir(&scratch.0)
            .into_iter()
            .flatten()
            .flatten();
        dirs.map(|e| e.path())
            .find(|d| d.is_dir() && rows(d) > 1000)
            .ok_or("the loop did not get going".to_string())
    });
    // SAFETY: signalling a process this test's supervisor started.
    unsafe { libc::kill(controller as libc::pid_t, libc::SIGSTOP) };
    let out = child.wait_with_output().expect("supervisor ends");
    let s = json_of(&out);
    let p = &s["pipeline"];
    let why = || {
        let logs = role_logs(&run_dir, &["plant", "estimator", "controller", "logger"]);
        format!(
            "summary {s:#}\nstderr {}{logs}",
            String::from_utf8_lossy(&out.stderr)
        )
    };
    let safe = p["safe_command_periods"]
        .as_u64()
        .unwrap_or_else(|| panic!("no safe-command periods: {}", why()));
    let misses = p["deadline_misses"]
        .as_u64()
        .unwrap_or_else(|| panic!("no deadline misses: {}", why()));
    // About the last 2 s of the 3 s ran without commands; the watchdog holds
    // the last command for 10 periods, then applies the safe command.
    assert!(
        safe >= 1000,
        "safe-command periods {safe}, misses {misses}: {p:#}"
    );
    assert!(misses >= safe + 9, "misses {misses} < safe {safe} + 9");
    // The stalled controller never forwarded the end marker: the run is a failure.
    assert_ne!(out.status.code(), Some(0));
}

#[test]
fn a_nan_measurement_is_rejected_and_answered_with_the_safe_command() {
    let Some((py, _machine, scratch)) = setup("actuator-nan") else {
        return;
    };
    let config = with_plant_args("--nan-at 500", &scratch.0);
    let out = run(
        &py,
        &config,
        scratch.path(),
        &["--mode", "lockstep", "--json"],
    );
    let s = json_of(&out);
    // One bad sample neither stops nor poisons the loop.
    assert_eq!(out.status.code(), Some(0), "{s:#}");
    assert_eq!(s["pipeline"]["samples_lost"], 0);
    let counters = |role: &str| s["processes"][role]["counters"].clone();
    assert_eq!(counters("estimator")["rejected_non_finite"], 1, "{s:#}");
    // The estimator answers with a non-finite estimate, which the controller
    // rejects in turn and answers with the safe command.
    assert_eq!(counters("controller")["rejected_non_finite"], 1, "{s:#}");
    assert!(s["metrics"]["settling_time"].is_number(), "still settles");
    let dir = PathBuf::from(s["run_dir"].as_str().expect("run dir"));
    let log = common::logged(&dir);
    let command = |k: u64| {
        *log.commands
            .iter()
            .find(|c| c.seq == k)
            .unwrap_or_else(|| panic!("command {k} is not in run.mcap"))
    };
    let c500 = command(500);
    assert_eq!(c500.u, 0.0, "the safe command");
    assert_ne!(c500.flags & nbeam_shared::samples::FLAG_INPUT_REJECTED, 0);
    // The estimator's state survived: the next commands are computed again.
    let next = command(501);
    assert!(next.u.is_finite() && next.u != 0.0, "command 501: {next:?}");
}
