//! What the supervisor's test binaries share: starting the supervisor in
//! the binary's own iceoryx2 domain, reading its JSON summary, waiting on
//! what a run does, and looking at processes in /proc.

#![allow(dead_code)]

pub mod faults;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use nbeam_shared::Scenario;
use nbeam_supervisor::scenarios;
use nbeam_testkit::Domain;
use serde_json::Value;

pub fn paper(name: &str) -> Scenario {
    scenarios::PAPER
        .iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no embedded scenario {name}"))
        .load()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Exact solution of `s' = -δ s - μ sig(s)^r`, `0 < r < 1`: with
/// `w = |s|^(1-r)`, `w' = -(1-r)(δ w + μ)`, so `w` decays exponentially to
/// `-μ/δ` and `s` is zero from the time `w` reaches zero.
pub fn reaching_law_solution(s0: f64, delta: f64, mu: f64, r: f64, t: f64) -> f64 {
    let w0 = s0.abs().powf(1.0 - r);
    let w = (w0 + mu / delta) * (-(1.0 - r) * delta * t).exp() - mu / delta;
    if w <= 0.0 {
        0.0
    } else {
        s0.signum() * w.powf(1.0 / (1.0 - r))
    }
}

/// Pipelines share two cores and the machine's iceoryx2 directories: the
/// tests of one binary take turns.
static MACHINE: Mutex<()> = Mutex::new(());

pub fn exclusive() -> MutexGuard<'static, ()> {
    MACHINE.lock().unwrap_or_else(|e| e.into_inner())
}

/// This test binary's iceoryx2 domain: every pipeline a test starts lives
/// in it, so suites of other checkouts on the machine do not interfere.
pub fn domain() -> &'static Domain {
    Domain::shared()
}

/// This test binary's domain as an iceoryx2 config, to look at its services.
pub fn domain_config() -> &'static iceoryx2::config::Config {
    static CONFIG: std::sync::OnceLock<iceoryx2::config::Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(|| {
        use iceoryx2::prelude::{FilePath, SemanticString};
        let path = domain().config.display().to_string();
        let file = FilePath::new(path.as_bytes()).expect("a file path");
        iceoryx2::config::Config::from_file(&file).expect("the domain's config reads")
    })
}

/// The supervisor binary, to be started in this test binary's domain.
pub fn supervisor_command() -> Command {
    supervisor_in(domain())
}

/// The supervisor binary, to be started in `domain`.
pub fn supervisor_in(domain: &Domain) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_supervisor"));
    domain.isolate(&mut cmd);
    cmd
}

pub fn supervisor(args: &[&str]) -> Output {
    supervisor_command()
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("supervisor runs")
}

/// `supervisor <args>`, which must succeed.
pub fn supervisor_ok(args: &[&str]) -> Output {
    let out = supervisor(args);
    assert!(
        out.status.success(),
        "supervisor {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

pub fn json_of(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}); status {:?}; stderr {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// The checkout's root (where `.venv` is made).
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// The CSV file of each topic, which the logger writes only where
/// `pipeline.csv = true` (and `supervisor export --csv` always).
pub const TOPIC_LOGS: [&str; 4] = [
    "measurement.csv",
    "truth.csv",
    "estimate.csv",
    "command.csv",
];

/// What the run directory's `run.mcap` holds so far: every complete chunk,
/// while the logger runs or after it was killed.
pub fn logged(run_dir: &Path) -> nbeam_report::export::McapContents {
    let path = run_dir.join(nbeam_logger::mcap_log::FILE_NAME);
    nbeam_report::export::read_mcap(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The periods `run.mcap` joins into records (all four samples present),
/// in order: what `trajectory.csv` would hold.
pub fn logged_periods(run_dir: &Path) -> Vec<u64> {
    nbeam_report::export::join(&logged(run_dir))
        .iter()
        .map(|r| r.seq)
        .collect()
}

/// How a supervisor command ended: its exit status, its JSON summary and
/// its stderr.
pub struct Finished {
    pub code: Option<i32>,
    pub summary: Value,
    pub stderr: String,
}

impl Finished {
    pub fn of(out: &Output) -> Finished {
        Finished {
            code: out.status.code(),
            summary: json_of(out),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }
}

/// The summary of `config` run in-process.
pub fn simulated(config: &str) -> Value {
    json_of(&supervisor(&["simulate", config, "--json"]))
}

/// `run <args> --json --out <out>`.
fn run_args<'a>(out: &'a str, args: &[&'a str]) -> Vec<&'a str> {
    let mut all = vec!["run"];
    all.extend(args);
    all.extend(["--json", "--out", out]);
    all
}

/// `supervisor run <args>` with its summary and run directory under `out`,
/// to its end.
pub fn run_json(out: &str, args: &[&str]) -> Finished {
    Finished::of(&supervisor(&run_args(out, args)))
}

/// `supervisor run <args>` as [`run_json`], started in `domain` and left
/// running: the caller waits for it with [`wait_json`].
pub fn spawn_run_in(domain: &Domain, out: &str, args: &[&str]) -> Child {
    supervisor_in(domain)
        .args(run_args(out, args))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn supervisor")
}

/// [`spawn_run_in`] this test binary's domain.
pub fn spawn_run(out: &str, args: &[&str]) -> Child {
    spawn_run_in(domain(), out, args)
}

pub fn wait_json(child: Child) -> Finished {
    Finished::of(&child.wait_with_output().expect("the supervisor ends"))
}

/// The pids of the processes a summary names.
pub fn summary_pids(summary: &Value) -> BTreeSet<u32> {
    summary["processes"]
        .as_object()
        .into_iter()
        .flat_map(|processes| processes.values())
        .filter_map(|p| p["pid"].as_u64().map(|p| p as u32))
        .collect()
}

/// No process the summary names outlives the run.
pub fn assert_no_process_left(summary: &Value, context: &str) {
    let pids: Vec<u32> = summary_pids(summary).into_iter().collect();
    assert!(!pids.is_empty(), "{context}: the summary names no process");
    assert!(
        alive(&pids).is_empty(),
        "{context}: orphans: {:?}",
        alive(&pids)
    );
}

/// `base` (relative to the crate) with `extra` appended, written to
/// `dir/name`; its path.
pub fn config_with(dir: &Path, name: &str, base: &str, extra: &str) -> String {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(base))
        .unwrap_or_else(|e| panic!("{base}: {e}"));
    let path = dir.join(name);
    std::fs::write(&path, format!("{text}\n{extra}")).expect("write config");
    path.to_str().expect("utf-8 path").to_string()
}

/// Each of `files` is a file below `dir`.
pub fn assert_files_in(dir: &Path, files: &[&str]) {
    for f in files {
        assert!(dir.join(f).is_file(), "{f} missing from {}", dir.display());
    }
}

/// The logs of `roles` in a run directory, each after a header line.
pub fn role_logs(run_dir: &Path, roles: &[&str]) -> String {
    roles
        .iter()
        .map(|r| {
            let log = std::fs::read_to_string(run_dir.join(format!("{r}.log"))).unwrap_or_default();
            format!("\n--- {r}.log\n{log}")
        })
        .collect()
}

/// Ask `probe` every `every` until it gives a value; past `limit` the test
/// fails with what it said last.
pub fn wait_for<T>(
    limit: Duration,
    every: Duration,
    mut probe: impl FnMut() -> Result<T, String>,
) -> T {
    let deadline = Instant::now() + limit;
    loop {
        match probe() {
            Ok(v) => return v,
            Err(why) => assert!(Instant::now() < deadline, "{why}"),
        }
        std::thread::sleep(every);
    }
}

/// A scratch directory removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("nbeam-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        Scratch(dir)
    }

    pub fn path(&self) -> &str {
        self.0.to_str().expect("utf-8 temp path")
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The iceoryx2 files of this test binary's domain.
pub fn ipc_entries() -> BTreeSet<String> {
    domain().run_entries()
}

pub fn alive(pids: &[u32]) -> Vec<u32> {
    pids.iter()
        .copied()
        .filter(|pid| Path::new(&format!("/proc/{pid}")).exists() && !is_zombie(*pid))
        .collect()
}

/// The state letter of `pid` in /proc (R, S, T, Z, ...).
fn state_of(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    stat.rsplit(')').next()?.trim_start().chars().next()
}

fn is_zombie(pid: u32) -> bool {
    state_of(pid) == Some('Z')
}

/// Is `pid` held stopped by the kernel (SIGSTOP, a debugger)?
pub fn is_stopped(pid: u32) -> bool {
    matches!(state_of(pid), Some('T' | 't'))
}

/// The arguments of `pid`'s command line.
pub fn cmdline(pid: u32) -> Vec<String> {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| {
            b.split(|&c| c == 0)
                .filter(|a| !a.is_empty())
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect()
        })
        .unwrap_or_default()
}

/// Pids of the children of `parent` whose command line, its arguments
/// joined by spaces and followed by one, contains `needle`.
pub fn children_matching(parent: u32, needle: &str) -> Vec<u32> {
    let mut found = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
        let ppid = stat
            .rsplit(')')
            .next()
            .and_then(|rest| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        let line = format!("{} ", cmdline(pid).join(" "));
        if ppid == Some(parent) && line.contains(needle) {
            found.push(pid);
        }
    }
    found
}
