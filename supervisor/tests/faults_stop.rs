//! Fault injection, stopped and interrupted: a stage held by SIGSTOP in
//! real time and in lockstep, and SIGINT to the supervisor. The run must end
//! in a defined way, name what failed, leave no process and no iceoryx2
//! resource behind, keep the log complete up to the period it reports, and
//! let the next run start cleanly.

mod common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::faults::{
    assert_log_complete_through, assert_next_run_succeeds, signal, stop, wait_for_rows, Prng, Run,
    ADAPTIVE, EXIT_INTERRUPTED, EXIT_PROCESS_FAILED, REALTIME_TICKS, ROLES,
};
use common::{config_with, exclusive, role_logs, Scratch};

/// Realtime: a controller stopped mid-run costs deadline misses, the plant
/// holds the last command for `max_consecutive_misses` periods and then
/// applies the safe command to the end of the run; the run then fails
/// naming the stopped controller (not a process that waited for it).
#[test]
fn a_stopped_controller_in_real_time_gets_the_safe_command_and_is_named() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-stop-realtime");
    let context = "SIGSTOP controller, realtime";
    let mut run = Run::start(&scratch, "run", &["--duration", "2"]);
    let run_dir = run.run_dir();
    let prefix = run.prefix();
    let controller = run.role_pid("controller");
    run.note_children();
    let at = Prng(7).range(300, 1000);
    wait_for_rows(&run_dir, at, Duration::from_secs(15));
    stop(controller);
    // The plant finishes its 2 s; the others then get 5 s (GRACE) to end,
    // then SIGTERM and 2 s more before SIGKILL.
    let f = run.finish(Duration::from_secs(30));
    let s = &f.summary;
    let p = &s["pipeline"];
    assert_eq!(f.code, Some(EXIT_PROCESS_FAILED), "{context}: {s:#}");
    assert_eq!(
        s["ending"]["process"], "controller",
        "{context}: {:#}",
        s["ending"]
    );
    assert!(
        s["ending"]["how"]
            .as_str()
            .unwrap_or("")
            .contains("stopped"),
        "{context}: {:#}",
        s["ending"]
    );
    // The plant is the clock: it ran every period and ended cleanly.
    assert_eq!(p["ticks"], 2000, "{context}: {p:#}");
    assert_eq!(
        s["processes"]["plant"]["ended_by"], "end of run",
        "{context}"
    );
    let misses = p["deadline_misses"].as_u64().expect("misses");
    let safe = p["safe_command_periods"].as_u64().expect("safe periods");
    assert!(safe > 0, "{context}: no safe-command period: {p:#}");
    assert!(
        misses >= safe + 9,
        "{context}: misses {misses}, safe {safe}"
    );
    // Everything before the stall is logged in order.
    let through = p["log_complete_through"]
        .as_u64()
        .expect("complete through");
    assert!(
        through + 1 >= at,
        "{context}: through {through}, stopped at {at}"
    );
    assert_log_complete_through(&run_dir, through, context);
    run.assert_nothing_left(s, &prefix, context);
    drop(run);
    assert_next_run_succeeds(&scratch, context);
}

/// Lockstep: a stopped stage makes the run fail within
/// `pipeline.input_timeout` (then the supervisor's 2 s SIGTERM grace), and
/// the summary names the stopped stage.
#[test]
fn a_stopped_stage_in_lockstep_fails_the_run_within_the_input_timeout() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-stop-lockstep");
    let input_timeout = 1.0;
    let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(ADAPTIVE))
        .expect("config");
    assert!(
        !base.contains("[pipeline]"),
        "the base config sets [pipeline]"
    );
    let timeout = format!("[pipeline]\ninput_timeout = {input_timeout:?}\n");
    let config = config_with(&scratch.0, "lockstep.toml", ADAPTIVE, &timeout);
    let mut rng = Prng(11);
    for role in ["controller", "estimator"] {
        let context = format!("SIGSTOP {role}, lockstep");
        // 60 s of periods take a few seconds of wall time: the stop lands mid-run.
        let mut run = Run::start(
            &scratch,
            role,
            &[&config, "--mode", "lockstep", "--duration", "60"],
        );
        let run_dir = run.run_dir();
        let prefix = run.prefix();
        let victim = run.role_pid(role);
        run.note_children();
        wait_for_rows(&run_dir, rng.range(1000, 5000), Duration::from_secs(15));
        stop(victim);
        let stopped_at = Instant::now();
        let f = run.finish(Duration::from_secs(30));
        let took = stopped_at.elapsed().as_secs_f64();
        let s = &f.summary;
        assert_eq!(f.code, Some(EXIT_PROCESS_FAILED), "{context}: {s:#}");
        assert_eq!(s["ending"]["process"], role, "{context}: {:#}", s["ending"]);
        let how = s["ending"]["how"].as_str().unwrap_or("");
        assert!(how.contains("stopped"), "{context}: {how}");
        // A stage waiting for the stopped one gave up after input_timeout.
        assert!(how.contains("exit status 1"), "{context}: {how}");
        assert!(
            took < input_timeout + 2.0 + 2.0,
            "{context}: the run took {took:.1} s to fail"
        );
        let logs = role_logs(&run_dir, &["plant", "estimator", "controller"]);
        assert!(
            logs.contains("pipeline.input_timeout") || logs.contains("dead or hung"),
            "{context}: no timeout reported: {logs}"
        );
        assert!(
            s["processes"][role]["exit"]
                .as_str()
                .unwrap_or("")
                .contains("SIGKILL"),
            "{context}: {:#}",
            s["processes"][role]
        );
        run.assert_nothing_left(s, &prefix, &context);
        drop(run);
    }
    assert_next_run_succeeds(&scratch, "SIGSTOP, lockstep");
}

/// SIGINT to the supervisor mid-run: an orderly stop. Exit 130, the summary
/// says interrupted, every process ends cleanly, the log is complete to the
/// plant's last period, nothing is left, the next run succeeds.
#[test]
fn sigint_to_the_supervisor_stops_the_run_in_order() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-sigint");
    let context = "SIGINT to the supervisor";
    let mut run = Run::realtime(&scratch, "run");
    let run_dir = run.run_dir();
    let prefix = run.prefix();
    run.note_children();
    wait_for_rows(&run_dir, Prng(5).range(300, 1000), Duration::from_secs(15));
    signal(run.pid(), libc::SIGINT);
    let f = run.finish(Duration::from_secs(30));
    let s = &f.summary;
    let p = &s["pipeline"];
    assert_eq!(f.code, Some(EXIT_INTERRUPTED), "{context}: {s:#}");
    assert_eq!(s["ending"]["kind"], "interrupted", "{context}");
    for role in ROLES {
        assert_eq!(
            s["processes"][role]["clean"], true,
            "{context}: {role}: {:#}",
            s["processes"][role]
        );
    }
    let ticks = p["ticks"].as_u64().expect("ticks");
    assert!(ticks < REALTIME_TICKS, "{context}: ran to the end");
    assert_eq!(p["samples_lost"], 0, "{context}");
    assert_eq!(p["log_complete_through"], ticks - 1, "{context}: {p:#}");
    assert_log_complete_through(&run_dir, ticks - 1, context);
    run.assert_nothing_left(s, &prefix, context);
    drop(run);
    assert_next_run_succeeds(&scratch, context);
}
