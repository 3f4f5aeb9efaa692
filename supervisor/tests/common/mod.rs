#![allow(dead_code)]

use nbeam_shared::Scenario;
use nbeam_supervisor::scenarios;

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

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, MutexGuard};

/// Pipelines share two cores and the machine's iceoryx2 directories: the
/// tests of one binary take turns.
static MACHINE: Mutex<()> = Mutex::new(());

pub fn exclusive() -> MutexGuard<'static, ()> {
    MACHINE.lock().unwrap_or_else(|e| e.into_inner())
}

/// This test binary's iceoryx2 domain: every pipeline a test starts lives
/// in it, so suites of other checkouts on the machine do not interfere.
pub fn domain() -> &'static nbeam_testkit::Domain {
    nbeam_testkit::Domain::shared()
}

/// The supervisor binary, to be started in this test binary's domain.
pub fn supervisor_command() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_supervisor"));
    domain().isolate(&mut cmd);
    cmd
}

pub fn supervisor(args: &[&str]) -> Output {
    supervisor_command()
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("supervisor runs")
}

pub fn json_of(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON object ({e}); status {:?}; stderr {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    })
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

/// Entries of the directories where iceoryx2 keeps a run's resources.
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
