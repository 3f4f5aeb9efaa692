//! Fault injection, kill -9: each role of a running pipeline is killed at a
//! pseudo-random period, and the supervisor must end the run naming it,
//! leave no process and no iceoryx2 resource behind, keep the log complete
//! up to the period it reports, and let the next run start cleanly; a
//! controller with a restart policy is started again instead.

mod common;

use std::collections::BTreeSet;
use std::time::Duration;

use common::faults::{
    assert_log_complete_through, assert_next_run_succeeds, signal, wait_for_rows, Prng, Run,
    ADAPTIVE, EXIT_PROCESS_FAILED, LOGGER_LOSS_BOUND, REALTIME_S, REALTIME_TICKS, ROLES,
};
use common::{children_matching, config_with, exclusive, wait_for, Scratch};

/// kill -9 of `role` at a pseudo-random period of a realtime run.
fn kill_role_at_random_tick(role: &str, seed: u64) {
    let _machine = exclusive();
    let scratch = Scratch::new(&format!("fault-kill-{role}-{seed}"));
    let context = format!("kill -9 {role}, seed {seed}");
    let at = Prng(seed ^ 0x006e_6265_616d).range(200, REALTIME_TICKS - 800);
    let mut run = Run::realtime(&scratch, "run");
    let run_dir = run.run_dir();
    let prefix = run.prefix();
    let victim = run.role_pid(role);
    run.note_children();
    let observed = wait_for_rows(&run_dir, at, Duration::from_secs(15));
    signal(victim, libc::SIGKILL);
    let f = run.finish(Duration::from_secs(30));
    let s = &f.summary;
    let p = &s["pipeline"];

    assert_eq!(f.code, Some(EXIT_PROCESS_FAILED), "{context}: {s:#}");
    assert_eq!(s["ending"]["kind"], "process_failed", "{context}");
    assert_eq!(s["ending"]["process"], role, "{context}: {:#}", s["ending"]);
    let how = s["ending"]["how"].as_str().unwrap_or("");
    assert!(how.contains("SIGKILL"), "{context}: ending.how {how:?}");
    // The period of the failure against the rows the logger had flushed
    // (every 0.1 s) at the kill; exactly the first period the log lacks
    // while the logger lives to report (below).
    let tick = s["ending"]["tick"].as_u64().expect("ending.tick");
    assert!(
        tick + 400 >= observed && tick <= observed + 400,
        "{context}: ending.tick {tick}, {observed} periods logged at the kill"
    );
    let me = &s["processes"][role];
    assert_eq!(me["pid"], victim, "{context}");
    assert!(
        me["exit"].as_str().unwrap_or("").contains("signal 9"),
        "{context}: {me:#}"
    );
    // The others were stopped before the supervisor reported: each has an
    // exit status, none is still running.
    for other in ROLES {
        let exit = s["processes"][other]["exit"].as_str().unwrap_or("");
        assert!(
            !exit.is_empty() && exit != "still running",
            "{context}: {other}: {exit:?}"
        );
    }
    // The plant's report says at which period the run stopped.
    if role != "plant" {
        let ticks = p["ticks"].as_u64().expect("ticks");
        assert!(
            ticks >= observed && ticks < REALTIME_TICKS,
            "{context}: ticks {ticks}, {observed} periods were logged at the kill"
        );
    } else {
        assert!(
            p["ticks"].is_null(),
            "{context}: a killed plant reports nothing"
        );
    }
    let through = p["log_complete_through"]
        .as_u64()
        .unwrap_or_else(|| panic!("{context}: no log_complete_through: {p:#}"));
    // A logger that lives on logs everything it received; a killed one's
    // files may each end at a different flush.
    assert!(
        role == "logger" || through + 1 >= observed,
        "{context}: complete through {through}, {observed} rows were on disk"
    );
    if let Some(ticks) = p["ticks"].as_u64() {
        assert!(
            through < ticks,
            "{context}: through {through}, ticks {ticks}"
        );
    }
    if role != "logger" {
        assert_eq!(
            tick,
            through + 1,
            "{context}: the failure's period is the first the log lacks"
        );
    }
    assert_log_complete_through(&run_dir, through, &context);
    if role == "logger" {
        // Without its report the supervisor reads the log on disk (the
        // shortest of its files), short of the plant's last period by at
        // most the unflushed tail.
        let rows = common::logged_periods(&run_dir);
        assert!(through < rows.len() as u64, "{context}");
        let ticks = p["ticks"].as_u64().expect("ticks");
        assert!(
            ticks - (through + 1) <= LOGGER_LOSS_BOUND,
            "{context}: complete through {through}, the plant ran {ticks} periods"
        );
    }
    run.assert_nothing_left(s, &prefix, &context);
    drop(run);
    assert_next_run_succeeds(&scratch, &context);
}

const SEEDS: [u64; 2] = [1, 2];

/// One test a role: kill -9 of the role at a pseudo-random period of a
/// realtime run, for every seed.
macro_rules! kill_tests {
    ($($(#[$doc:meta])* $name:ident: $role:literal;)*) => {$(
        $(#[$doc])*
        #[test]
        fn $name() {
            for seed in SEEDS {
                kill_role_at_random_tick($role, seed);
            }
        }
    )*};
}

kill_tests! {
    /// A plant killed mid-run: exit 3 naming the plant, log complete to the
    /// period it reports, no orphan, no leftover shared memory, next run clean.
    killing_the_plant_fails_the_run_cleanly_and_keeps_the_log: "plant";
    /// Same property for the estimator.
    killing_the_estimator_fails_the_run_cleanly_and_keeps_the_log: "estimator";
    /// Same property for the controller.
    killing_the_controller_fails_the_run_cleanly_and_keeps_the_log: "controller";
    /// A killed logger stops the run after the others are stopped; what it had
    /// flushed is a gap-free prefix of the run.
    killing_the_logger_stops_the_others_and_keeps_what_was_flushed: "logger";
}

/// `restart = "on-failure"`: a controller killed mid-run is started again,
/// the plant's watchdog covers the gap, the loop runs on with the new
/// process, and the summary says which process was restarted, how the old
/// one ended and at which period. The periods without commands are lost
/// samples (exit 4), not a failure.
#[test]
fn a_controller_restarted_on_failure_recovers_the_loop() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-restart");
    let restart = "[processes.controller]\nrestart = \"on-failure\"\nmax_restarts = 1\n";
    let config = config_with(&scratch.0, "restart.toml", ADAPTIVE, restart);
    let duration = REALTIME_S.to_string();
    let mut run = Run::start(&scratch, "run", &[&config, "--duration", &duration]);
    let run_dir = run.run_dir();
    let prefix = run.prefix();
    let victim = run.role_pid("controller");
    run.note_children();
    let observed = wait_for_rows(&run_dir, 1000, Duration::from_secs(15));
    signal(victim, libc::SIGKILL);
    // The replacement appears under the same supervisor.
    let replacement = wait_for(Duration::from_secs(5), Duration::from_millis(10), || {
        run.note_children();
        children_matching(run.pid(), "node controller ")
            .into_iter()
            .find(|&p| p != victim)
            .ok_or("no new controller appeared".to_string())
    });
    let f = run.finish(Duration::from_secs(30));
    let s = &f.summary;
    let p = &s["pipeline"];

    assert_eq!(s["ending"]["kind"], "completed", "{s:#}");
    let lost = p["samples_lost"].as_u64().expect("lost");
    assert_eq!(f.code, Some(if lost > 0 { 4 } else { 0 }), "{}", f.stderr);
    let restarts = s["restarts"].as_array().expect("restarts");
    assert_eq!(restarts.len(), 1, "{s:#}");
    let r = &restarts[0];
    assert_eq!(r["role"], "controller");
    assert_eq!(r["old_pid"], victim);
    assert_eq!(r["new_pid"], replacement);
    assert!(r["how"].as_str().unwrap_or("").contains("SIGKILL"), "{r:#}");
    let tick = r["tick"].as_u64().expect("tick");
    // The plant reports its period ten times a second: the tick is the last
    // report before the failure was seen, at most about 100 periods early.
    assert!(
        tick + 200 >= observed && tick < REALTIME_TICKS,
        "tick {tick}, {observed} periods were logged at the kill"
    );
    // The new controller ended the run cleanly, after the plant's last period.
    assert_eq!(s["processes"]["controller"]["pid"], replacement);
    assert_eq!(s["processes"]["controller"]["exit"], "exit status 0");
    assert_eq!(p["ticks"], REALTIME_TICKS);
    assert!(p["safe_command_periods"].as_u64().expect("safe") > 0 || lost < 10);
    // Commands flow again: from some period shortly after the failure to
    // the end, every period has its command.
    let commands: BTreeSet<u64> = common::logged(&run_dir)
        .commands
        .iter()
        .map(|c| c.seq)
        .collect();
    let last_missing = (0..REALTIME_TICKS)
        .rev()
        .find(|q| !commands.contains(q))
        .expect("the killed controller's periods are missing");
    eprintln!(
        "restart: failure seen at period {tick}, commands missing up to period {last_missing}"
    );
    assert!(
        last_missing > tick && last_missing < tick + 700,
        "commands resumed only after period {last_missing} (failure seen at {tick})"
    );
    assert!(REALTIME_TICKS - last_missing > 1000, "{last_missing}");
    run.pids.insert(victim);
    run.assert_nothing_left(s, &prefix, "restart");
}
