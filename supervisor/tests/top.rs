//! `supervisor top` against a real run: its one-shot JSON lists the
//! running pipeline with every process handling samples, and its live
//! screen, driven in a tmux session, shows the pipeline and quits on `q`.
//! Neither may disturb the run.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use serde_json::Value;

use common::faults::{signal, Run};
use common::{
    children_matching, cmdline, config_with, exclusive, json_of, spawn_run, supervisor_command,
    supervisor_in, wait_for, wait_json, Scratch,
};
use nbeam_testkit::Domain;

const CONFIG: &str = "../configs/paper-7.3-adaptive.toml";
const ROLES: [&str; 4] = ["plant", "estimator", "controller", "logger"];

/// `supervisor top --once --json` in this test binary's domain.
fn top_once() -> Value {
    let out = supervisor_command()
        .args(["top", "--once", "--json"])
        .output()
        .expect("supervisor top runs");
    assert!(
        out.status.success(),
        "top --once --json: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    json_of(&out)
}

/// The one pipeline a snapshot lists, if it lists exactly one.
fn only_pipeline(snapshot: &Value) -> Option<Value> {
    match snapshot["pipelines"].as_array().map(Vec::as_slice) {
        Some([p]) => Some(p.clone()),
        _ => None,
    }
}

fn handled(pipeline: &Value, role: &str) -> u64 {
    pipeline["processes"][role]["handled"].as_u64().unwrap_or(0)
}

/// Ask top until the run's pipeline shows every role handling samples, or
/// `limit` passes; the last snapshot that listed the pipeline.
fn watch_until_all_handle(limit: Duration) -> Option<Value> {
    let deadline = Instant::now() + limit;
    let mut seen = None;
    while Instant::now() < deadline {
        if let Some(p) = only_pipeline(&top_once()) {
            let all = ROLES.iter().all(|r| handled(&p, r) > 0);
            seen = Some(p);
            if all {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    seen
}

fn assert_run_completed(run: std::process::Child, context: &str) {
    let f = wait_json(run);
    assert_eq!(f.code, Some(0), "{context}: {:#}\n{}", f.summary, f.stderr);
    assert_eq!(f.summary["pipeline"]["samples_lost"], 0, "{context}");
}

#[test]
fn top_once_lists_the_running_pipeline_with_its_four_processes_handling_samples() {
    let _machine = exclusive();
    let scratch = Scratch::new("top-once");
    let run = spawn_run(
        scratch.path(),
        &[CONFIG, "--mode", "realtime", "--duration", "6"],
    );
    let seen = watch_until_all_handle(Duration::from_secs(6));
    let Some(p) = seen else {
        assert_run_completed(run, "top saw no pipeline");
        panic!("top --once --json never listed the running pipeline");
    };
    let prefix = p["prefix"].as_str().unwrap_or_default().to_string();
    assert!(prefix.starts_with("nbeam/adaptive/"), "{p:#}");
    assert_eq!(p["scenario"], "adaptive", "{p:#}");
    assert_eq!(p["mode"], "realtime", "{p:#}");
    let missing: Vec<&str> = ROLES
        .iter()
        .copied()
        .filter(|r| handled(&p, r) == 0)
        .collect();
    assert!(
        missing.is_empty(),
        "processes with no handled samples in top's view: {missing:?}\n{p:#}"
    );
    for role in ROLES {
        let proc = &p["processes"][role];
        assert_eq!(proc["state"], "running", "{role}: {p:#}");
        assert_eq!(proc["restarts"], 0, "{role}: {p:#}");
        assert!(
            proc["cpu_s"].as_f64().is_some_and(|c| c > 0.0),
            "{role}: {p:#}"
        );
    }
    // A real-time run at Ts = 1 ms: about a thousand periods a second.
    let rate = p["periods_per_s"].as_f64().unwrap_or(0.0);
    assert!(
        (800.0..1200.0).contains(&rate),
        "periods_per_s {rate}: {p:#}"
    );
    assert!(p["periods"].as_u64().unwrap_or(0) > 0, "{p:#}");
    assert!(
        p["loop_latency_us"]["p99"].as_f64().unwrap_or(0.0) > 0.0,
        "{p:#}"
    );
    assert_run_completed(run, "watched by top --once");
}

#[test]
fn top_once_without_pipelines_prints_an_empty_list() {
    let empty = Domain::new("top-empty");
    let out = supervisor_in(&empty)
        .args(["top", "--once", "--json"])
        .output()
        .expect("supervisor top runs");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(json_of(&out), serde_json::json!({ "pipelines": [] }));
}

/// A tmux server of this test's own (`-L`), so that it touches no other.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn new() -> Tmux {
        Tmux {
            socket: format!("nbeam-top-test-{}", std::process::id()),
        }
    }

    fn command(&self) -> Command {
        let mut cmd = Command::new("tmux");
        cmd.args(["-L", &self.socket]);
        cmd
    }

    fn run(&self, args: &[&str]) -> Output {
        self.command()
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("tmux {args:?}: {e}"))
    }

    fn has_session(&self, name: &str) -> bool {
        self.run(&["has-session", "-t", name]).status.success()
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.command().arg("kill-server").output();
    }
}

fn tmux_available() -> bool {
    Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// The shell command tmux runs: the supervisor's `top` in this binary's domain.
fn top_in_domain() -> String {
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_supervisor"));
    format!(
        "env {}='{}' '{}' top",
        nbeam_testkit::domain::DOMAIN_ENV,
        common::domain().config.display(),
        exe.display()
    )
}

#[test]
fn top_live_screen_shows_the_pipeline_and_quits_on_q() {
    assert!(
        tmux_available(),
        "tmux is missing: install it (`apt-get install -y tmux`; .ci/run does)"
    );
    let _machine = exclusive();
    let scratch = Scratch::new("top-live");
    let run = spawn_run(
        scratch.path(),
        &[CONFIG, "--mode", "realtime", "--duration", "8"],
    );
    let Some(p) = watch_until_all_handle(Duration::from_secs(4)) else {
        assert_run_completed(run, "top saw no pipeline");
        panic!("top --once --json never listed the running pipeline");
    };
    let prefix = p["prefix"].as_str().expect("a prefix").to_string();
    let tmux = Tmux::new();
    let session = "top";
    let started = tmux.run(&[
        "new-session",
        "-d",
        "-s",
        session,
        "-x",
        "160",
        "-y",
        "40",
        &top_in_domain(),
    ]);
    assert!(
        started.status.success(),
        "tmux new-session: {}",
        String::from_utf8_lossy(&started.stderr)
    );
    // The screen is drawn twice a second; give it a few chances.
    let deadline = Instant::now() + Duration::from_secs(5);
    let screen = loop {
        std::thread::sleep(Duration::from_millis(500));
        let out = tmux.run(&["capture-pane", "-p", "-t", session]);
        let screen = String::from_utf8_lossy(&out.stdout).into_owned();
        let complete = screen.contains(&prefix) && screen.matches("running").count() >= ROLES.len();
        if complete || Instant::now() >= deadline {
            break screen;
        }
    };
    assert!(
        screen.contains(&prefix),
        "no {prefix} on the screen:\n{screen}"
    );
    for role in ROLES {
        assert!(screen.contains(role), "no {role} on the screen:\n{screen}");
    }
    // The rows' labels are always there; their state says the reports came.
    assert!(
        screen.matches("running").count() >= ROLES.len(),
        "not every process shown running:\n{screen}"
    );
    let sent = tmux.run(&["send-keys", "-t", session, "q"]);
    assert!(sent.status.success(), "tmux send-keys failed");
    let deadline = Instant::now() + Duration::from_secs(3);
    while tmux.has_session(session) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !tmux.has_session(session),
        "top still running 3 s after q:\n{screen}"
    );
    assert_run_completed(run, "watched by top's live screen");
}

/// A controller killed and started again carries `--restarts 1`, and its
/// health reports say so.
#[test]
fn a_restarted_process_reports_its_restart() {
    let _machine = exclusive();
    let scratch = Scratch::new("top-restart");
    let restart = "[processes.controller]\nrestart = \"on-failure\"\nmax_restarts = 1\n";
    let config = config_with(&scratch.0, "restart.toml", CONFIG, restart);
    let mut run = Run::start(&scratch, "run", &[&config, "--duration", "6"]);
    let first = run.role_pid("controller");
    assert!(
        cmdline(first).windows(2).any(|a| a == ["--restarts", "0"]),
        "first start: {:?}",
        cmdline(first)
    );
    std::thread::sleep(Duration::from_millis(1500));
    signal(first, libc::SIGKILL);
    let second = wait_for(Duration::from_secs(5), Duration::from_millis(10), || {
        run.note_children();
        children_matching(run.pid(), "node controller ")
            .into_iter()
            .find(|&p| p != first)
            .ok_or("no new controller appeared".to_string())
    });
    assert!(
        cmdline(second).windows(2).any(|a| a == ["--restarts", "1"]),
        "restart: {:?}",
        cmdline(second)
    );
    let controller = wait_for(Duration::from_secs(10), Duration::from_millis(200), || {
        let p = only_pipeline(&top_once()).ok_or("no pipeline listed".to_string())?;
        let c = p["processes"]["controller"].clone();
        if c["restarts"] == 1 && c["state"] == "running" {
            Ok(c)
        } else {
            Err(format!("controller not yet seen restarted: {p:#}"))
        }
    });
    assert!(
        controller["handled"].as_u64().unwrap_or(0) > 0,
        "{controller:#}"
    );
    let f = run.finish(Duration::from_secs(30));
    assert_eq!(f.summary["ending"]["kind"], "completed", "{:#}", f.summary);
}
