//! The closed loop as four processes over iceoryx2, launched by the real
//! `supervisor` binary.

mod common;

use common::{
    assert_files_in, assert_no_process_left, config_with, exclusive, ipc_entries, run_json,
    simulated, spawn_run, spawn_run_in, wait_json, Scratch, TOPIC_LOGS,
};
use serde_json::Value;

const PAPER: [&str; 4] = [
    "../configs/paper-7.1-tsmc.toml",
    "../configs/paper-7.2-tsmc-saturated.toml",
    "../configs/paper-7.3-adaptive.toml",
    "../configs/paper-7.4-smc.toml",
];

#[test]
fn lockstep_pipeline_equals_the_in_process_run_bit_for_bit() {
    let _machine = exclusive();
    let scratch = Scratch::new("lockstep");
    for config in PAPER {
        let inproc = simulated(config);
        let f = run_json(scratch.path(), &[config, "--mode", "lockstep"]);
        let piped = &f.summary;
        assert_eq!(f.code, Some(0), "{config}: {piped:#}");
        assert_eq!(piped["mode"], "lockstep");
        assert_eq!(
            piped["trajectory_digest"], inproc["trajectory_digest"],
            "{config}: trajectories differ"
        );
        assert_eq!(
            piped["metrics"], inproc["metrics"],
            "{config}: metrics differ"
        );
        assert_eq!(piped["final"], inproc["final"], "{config}");
        assert_eq!(piped["steps"], inproc["steps"], "{config}");
        assert_eq!(piped["pipeline"]["samples_lost"], 0, "{config}");
        assert_eq!(piped["pipeline"]["duplicates"], 0, "{config}");
    }
}

#[test]
fn realtime_run_loses_nothing_and_cleans_up_after_itself() {
    let _machine = exclusive();
    let scratch = Scratch::new("realtime");
    let before = ipc_entries();
    let f = run_json(scratch.path(), &["--duration", "2"]);
    let s = &f.summary;
    assert_eq!(f.code, Some(0), "{s:#}");
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["processes"]["logger"]["wait"], "poll");
    assert_eq!(s["steps"], 2000);
    let p = &s["pipeline"];
    assert_eq!(p["samples_lost"], 0, "{p:#}");
    assert_eq!(p["duplicates"], 0);
    assert_eq!(p["ticks"], 2000);
    // Every tick has a lateness; every command that made its deadline a latency.
    assert_eq!(p["tick_lateness_us"]["count"], 2000);
    let misses = p["deadline_misses"].as_u64().expect("misses");
    assert_eq!(
        p["loop_latency_us"]["count"]
            .as_u64()
            .expect("latency count")
            + misses,
        2000
    );
    for role in ["plant", "estimator", "controller", "logger"] {
        assert_eq!(
            s["processes"][role]["clean"], true,
            "{role}: {:#}",
            s["processes"][role]
        );
    }
    // The run directory holds its record.
    let dir = std::path::Path::new(s["run_dir"].as_str().expect("run_dir"));
    let record = ["scenario.toml", "summary.json", "run.mcap"];
    assert_files_in(dir, &record);
    // One log file: the CSV files only where `pipeline.csv` asks for them.
    for csv in TOPIC_LOGS.iter().chain(&["trajectory.csv"]) {
        assert!(
            !dir.join(csv).exists(),
            "{csv} written without pipeline.csv"
        );
    }
    assert_eq!(common::logged_periods(dir), (0..2000).collect::<Vec<u64>>());
    // No process and no shared-memory resource outlives the run.
    assert_no_process_left(s, "realtime");
    let after = ipc_entries();
    let left: Vec<_> = after.difference(&before).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn two_pipelines_at_once_do_not_see_each_other() {
    let _machine = exclusive();
    let scratch = Scratch::new("parallel");
    let configs = [PAPER[0], PAPER[3]];
    let expected: Vec<Value> = configs
        .iter()
        .map(|c| simulated(c)["trajectory_digest"].clone())
        .collect();
    let children: Vec<_> = configs
        .iter()
        .map(|c| spawn_run(scratch.path(), &[c, "--mode", "lockstep"]))
        .collect();
    let summaries: Vec<Value> = children.into_iter().map(|c| wait_json(c).summary).collect();
    assert_ne!(summaries[0]["prefix"], summaries[1]["prefix"]);
    for (s, digest) in summaries.iter().zip(&expected) {
        assert_eq!(&s["trajectory_digest"], digest, "{}", s["scenario"]);
        assert_eq!(s["pipeline"]["duplicates"], 0);
        assert_eq!(s["pipeline"]["samples_lost"], 0);
        assert_eq!(s["pipeline"]["ticks"], 10_000);
    }
}

/// Two checkouts' suites on one machine: each suite's pipelines live in an
/// iceoryx2 domain of their own (prefix and root), so each sees only its own
/// services and its leftover check only its own files, while the other runs.
#[test]
fn two_suites_in_their_own_domains_run_at_once_and_each_cleans_up() {
    // testkit names the variable without depending on shared: the two agree.
    assert_eq!(
        nbeam_testkit::domain::DOMAIN_ENV,
        nbeam_shared::ipc::DOMAIN_ENV
    );
    let scratch = Scratch::new("domains");
    let domains = [
        nbeam_testkit::Domain::new("a"),
        nbeam_testkit::Domain::new("b"),
    ];
    let before: Vec<_> = domains.iter().map(|d| d.run_entries()).collect();
    let expected = simulated(PAPER[0])["trajectory_digest"].clone();
    let children: Vec<_> = domains
        .iter()
        .map(|d| spawn_run_in(d, scratch.path(), &[PAPER[0], "--mode", "lockstep"]))
        .collect();
    let summaries: Vec<Value> = children.into_iter().map(|c| wait_json(c).summary).collect();
    for (s, (d, before)) in summaries.iter().zip(domains.iter().zip(&before)) {
        assert_eq!(s["trajectory_digest"], expected, "{}", d.prefix);
        assert_eq!(s["pipeline"]["samples_lost"], 0);
        assert_eq!(s["ending"]["kind"], "completed", "{s:#}");
        let after = d.run_entries();
        let left: Vec<_> = after.difference(before).collect();
        assert!(left.is_empty(), "{} left behind: {left:?}", d.prefix);
        assert!(
            after.iter().all(|e| !e.contains("iox2_")),
            "{} sees files of the default domain: {after:?}",
            d.prefix
        );
    }
}

/// The logger's two ways of waiting (`poll`, the real-time default, opens no
/// listeners; `event` wakes on every sample, the lockstep default) each
/// record every period in the other's mode too.
#[test]
fn either_way_the_logger_waits_it_records_every_period() {
    let _machine = exclusive();
    let scratch = Scratch::new("logger-wait");
    let inproc = simulated(PAPER[0]);
    for (wait, mode, duration) in [("poll", "lockstep", "10"), ("event", "realtime", "1")] {
        let logger = format!("[processes.logger]\nwait = \"{wait}\"\n");
        let name = format!("logger-{wait}.toml");
        let config = config_with(&scratch.0, &name, PAPER[0], &logger);
        let f = run_json(
            scratch.path(),
            &[&config, "--mode", mode, "--duration", duration],
        );
        let s = &f.summary;
        assert_eq!(f.code, Some(0), "{wait}: {s:#}");
        assert_eq!(s["processes"]["logger"]["wait"], wait);
        let p = &s["pipeline"];
        assert_eq!(p["samples_lost"], 0, "{wait}: {p:#}");
        assert_eq!(p["duplicates"], 0, "{wait}");
        assert_eq!(p["incomplete_periods"], 0, "{wait}: {p:#}");
        assert_eq!(
            s["steps"], p["ticks"],
            "{wait}: every tick is a logged period"
        );
        if mode == "lockstep" {
            assert_eq!(s["trajectory_digest"], inproc["trajectory_digest"]);
        }
    }
}

#[test]
fn a_multi_mode_beam_runs_in_lockstep_as_in_process_and_logs_every_mode() {
    let _machine = exclusive();
    let scratch = Scratch::new("modes");
    // Off mid-span so that mode 2 is driven too.
    let config = config_with(
        std::path::Path::new(scratch.path()),
        "three-modes.toml",
        "../configs/paper-7.1-tsmc.toml",
        "[plant.beam]\nmodes = 3\nactuator_at = 0.4\n",
    );
    let inproc = simulated(&config);
    let f = run_json(scratch.path(), &[&config, "--mode", "lockstep"]);
    let piped = &f.summary;
    assert_eq!(f.code, Some(0), "{piped:#}");
    assert_eq!(piped["trajectory_digest"], inproc["trajectory_digest"]);
    assert_eq!(piped["metrics"], inproc["metrics"]);
    let one_mode = simulated("../configs/paper-7.1-tsmc.toml");
    assert_ne!(
        inproc["trajectory_digest"], one_mode["trajectory_digest"],
        "three modes must change the loop"
    );
    let dir = std::path::PathBuf::from(piped["run_dir"].as_str().expect("run_dir"));
    let truths = common::logged(&dir).truths;
    assert!(!truths.is_empty());
    for t in &truths {
        assert_eq!(t.modes, 3, "truth {} names its modes", t.seq);
        assert_eq!(
            (t.q[0], t.q_dot[0]),
            (t.x[0], t.x[1]),
            "q[0] is x at {}",
            t.seq
        );
        assert!(t.q[3..].iter().chain(&t.q_dot[3..]).all(|v| *v == 0.0));
    }
    for n in 1..3 {
        let peak = truths.iter().fold(0.0f64, |m, t| m.max(t.q[n].abs()));
        assert!(peak > 1e-4, "mode {} moved only {peak}", n + 1);
    }
}
