//! Support of the fault suite (faults_kill.rs, faults_stop.rs,
//! faults_leftovers.rs): a supervisor run the test can watch and hurt, and
//! the checks every fault ends with: the log is complete up to the period
//! the summary reports, nothing of the run is left, the next run is clean.

use std::collections::BTreeSet;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use serde_json::Value;

use super::{
    alive, children_matching, cmdline, is_stopped, logged, logged_periods, wait_for, Finished,
    Scratch,
};

pub const ROLES: [&str; 4] = ["plant", "estimator", "controller", "logger"];

/// `supervisor run` exit statuses (supervisor/src/pipeline/mod.rs).
pub const EXIT_PROCESS_FAILED: i32 = 3;
pub const EXIT_INTERRUPTED: i32 = 130;

/// Realtime runs of the default scenario: 1 ms periods.
pub const REALTIME_S: f64 = 3.0;
pub const REALTIME_TICKS: u64 = 3000;
/// Periods a killed logger may lose: what it had not flushed yet
/// (`pipeline.flush_interval` = 0.1 s = 100 periods), the periods the plant
/// ran between the kill and the stop, and the logger's lag on two cores.
pub const LOGGER_LOSS_BOUND: u64 = 250;

/// The paper scenario the fault configs start from.
pub const ADAPTIVE: &str = "../configs/paper-7.3-adaptive.toml";

/// splitmix64: a small deterministic generator, so a failing seed replays.
pub struct Prng(pub u64);

impl Prng {
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `lo..hi`.
    pub fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo)
    }
}

/// A supervisor started in its own process group, its stdout (the JSON
/// summary) and stderr going to files in the scratch directory.
pub struct Run {
    child: Option<Child>,
    stdout: PathBuf,
    stderr: PathBuf,
    /// The iceoryx2 files there were before the run started.
    pub before: BTreeSet<PathBuf>,
    /// Every process of the run seen so far; whatever is left of them is
    /// continued and killed on drop, so a failing test leaves nothing behind.
    pub pids: BTreeSet<u32>,
}

impl Run {
    pub fn start(scratch: &Scratch, tag: &str, args: &[&str]) -> Run {
        let before = ipc_files();
        let stdout = scratch.0.join(format!("{tag}.json"));
        let stderr = scratch.0.join(format!("{tag}.stderr"));
        let child = super::supervisor_command()
            .arg("run")
            .args(args)
            .args(["--json", "--no-report", "--out", scratch.path()])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).expect("stdout file"))
            .stderr(std::fs::File::create(&stderr).expect("stderr file"))
            .process_group(0)
            .spawn()
            .expect("spawn supervisor");
        let mut pids = BTreeSet::new();
        pids.insert(child.id());
        Run {
            child: Some(child),
            stdout,
            stderr,
            before,
            pids,
        }
    }

    /// [`Run::start`] a realtime run of the default scenario of
    /// [`REALTIME_S`].
    pub fn realtime(scratch: &Scratch, tag: &str) -> Run {
        Run::start(scratch, tag, &["--duration", &REALTIME_S.to_string()])
    }

    pub fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// The pid of a role, once the supervisor has started it.
    pub fn role_pid(&mut self, role: &str) -> u32 {
        let needle = format!("node {role} ");
        wait_for(Duration::from_secs(15), Duration::from_millis(10), || {
            self.note_children();
            children_matching(self.pid(), &needle)
                .first()
                .copied()
                .ok_or(format!("no {role} process appeared"))
        })
    }

    /// Remember every current child of the supervisor.
    pub fn note_children(&mut self) -> Vec<u32> {
        let children = children_matching(self.pid(), " node ");
        self.pids.extend(&children);
        children
    }

    /// The run directory, from a child's `--run-dir` argument.
    pub fn run_dir(&mut self) -> PathBuf {
        let pid = self.role_pid("plant");
        PathBuf::from(arg_of(pid, "--run-dir").expect("--run-dir"))
    }

    pub fn prefix(&mut self) -> String {
        let pid = self.role_pid("plant");
        arg_of(pid, "--prefix").expect("--prefix")
    }

    /// Wait for the supervisor to exit (at most `limit`), reaping it.
    pub fn finish(&mut self, limit: Duration) -> Finished {
        let mut child = self.child.take().expect("running");
        let deadline = Instant::now() + limit;
        let status = loop {
            if let Some(st) = child.try_wait().expect("try_wait") {
                break st;
            }
            if Instant::now() >= deadline {
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "the supervisor did not exit within {limit:?}; stderr: {}",
                    std::fs::read_to_string(&self.stderr).unwrap_or_default()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let text = std::fs::read_to_string(&self.stdout).unwrap_or_default();
        let stderr = std::fs::read_to_string(&self.stderr).unwrap_or_default();
        let summary = serde_json::from_str(&text).unwrap_or_else(|e| {
            panic!("stdout is not one JSON object ({e}); status {status:?}; stderr {stderr}")
        });
        Finished {
            code: status.code(),
            summary,
            stderr,
        }
    }

    /// Kill the supervisor and its children with SIGKILL, leaving every
    /// resource they hold behind; reap the supervisor.
    pub fn kill_everything(&mut self) -> Vec<u32> {
        let children = self.note_children();
        let mut child = self.child.take().expect("running");
        // SAFETY: kill(2) of process groups this test started: the
        // supervisor's, and each role's (every role leads its own group).
        unsafe {
            libc::killpg(child.id() as libc::pid_t, libc::SIGKILL);
            for &pid in &children {
                libc::killpg(pid as libc::pid_t, libc::SIGKILL);
            }
        }
        let _ = child.wait();
        children
    }

    /// [`assert_nothing_left`] by this run: no process it was seen to
    /// have or its summary names, no service under `prefix`, no file that
    /// was not there before it.
    pub fn assert_nothing_left(&self, summary: &Value, prefix: &str, context: &str) {
        let mut pids = self.pids.clone();
        pids.extend(super::summary_pids(summary));
        assert_nothing_left(&self.before, &pids, prefix, context);
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        for pid in alive(&self.pids.iter().copied().collect::<Vec<_>>()) {
            if is_ours(pid) {
                signal(pid, libc::SIGCONT);
                signal(pid, libc::SIGKILL);
            }
        }
    }
}

pub fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) of a process this test started.
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

/// SIGSTOP `pid` and wait until the kernel holds it stopped.
pub fn stop(pid: u32) {
    signal(pid, libc::SIGSTOP);
    wait_for(Duration::from_secs(2), Duration::from_millis(1), || {
        is_stopped(pid)
            .then_some(())
            .ok_or(format!("{pid} did not stop"))
    });
}

/// Still a process of this test's supervisor binary (the pid was not reused).
fn is_ours(pid: u32) -> bool {
    std::fs::read_link(format!("/proc/{pid}/exe"))
        .map(|exe| exe == Path::new(env!("CARGO_BIN_EXE_supervisor")))
        .unwrap_or(false)
}

fn arg_of(pid: u32, flag: &str) -> Option<String> {
    let args = cmdline(pid);
    let at = args.iter().position(|a| a == flag)?;
    args.get(at + 1).cloned()
}

/// The `seq` (first column) of every complete row of a CSV log; a last line
/// cut short by a crash is not a row.
pub fn seqs(path: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let complete = match text.rfind('\n') {
        Some(end) => &text[..=end],
        None => "",
    };
    complete
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .next()
                .and_then(|s| s.parse().ok())
                .unwrap_or_else(|| panic!("{}: bad row {l:?}", path.display()))
        })
        .collect()
}

/// Wait until the logger has flushed at least `n` complete periods to
/// `run.mcap`; returns how many there are.
pub fn wait_for_rows(run_dir: &Path, n: u64, limit: Duration) -> u64 {
    let path = run_dir.join(nbeam_logger::mcap_log::FILE_NAME);
    // Each look decodes the whole file: not too often beside a real-time run.
    wait_for(limit, Duration::from_millis(100), || {
        let rows = match path.exists() {
            true => logged_periods(run_dir).len() as u64,
            false => 0,
        };
        if rows >= n {
            Ok(rows)
        } else {
            Err(format!(
                "run.mcap has {rows} complete periods, waited for {n}"
            ))
        }
    })
}

/// The log holds periods 0..=through, in order, with no gap: joined into
/// records, and as measurements.
pub fn assert_log_complete_through(run_dir: &Path, through: u64, context: &str) {
    let measurements: Vec<u64> = logged(run_dir).measurements.iter().map(|m| m.seq).collect();
    for (file, s) in [
        ("run.mcap's periods", logged_periods(run_dir)),
        ("run.mcap's measurements", measurements),
    ] {
        assert!(
            s.len() as u64 > through,
            "{context}: {file} has {} rows, the summary says complete through {through}",
            s.len()
        );
        let bad = s
            .iter()
            .take(through as usize + 1)
            .enumerate()
            .find(|(i, &seq)| seq != *i as u64);
        assert!(
            bad.is_none(),
            "{context}: {file} row {:?} out of order or missing",
            bad
        );
    }
}

/// The files of this test binary's iceoryx2 domain, except its management
/// segment, which lives as long as the domain.
pub fn ipc_files() -> BTreeSet<PathBuf> {
    super::ipc_entries()
        .into_iter()
        .map(PathBuf::from)
        .collect()
}

/// Services whose name starts with `prefix`.
pub fn services_under(prefix: &str) -> Vec<String> {
    let mut names = Vec::new();
    let _ = <ipc::Service as iceoryx2::service::Service>::list(super::domain_config(), |s| {
        let name = s.static_details.name().to_string();
        if name.starts_with(prefix) {
            names.push(name);
        }
        CallbackProgression::Continue
    });
    names
}

/// Nothing of the run outlives it: no process, no service under its
/// prefix, no file of the domain that was not there before.
pub fn assert_nothing_left(
    before: &BTreeSet<PathBuf>,
    pids: &BTreeSet<u32>,
    prefix: &str,
    context: &str,
) {
    let pids: Vec<u32> = pids.iter().copied().collect();
    assert!(
        alive(&pids).is_empty(),
        "{context}: left running: {:?}",
        alive(&pids)
    );
    let services = services_under(prefix);
    assert!(
        services.is_empty(),
        "{context}: services left: {services:?}"
    );
    let left: Vec<_> = ipc_files().difference(before).cloned().collect();
    assert!(left.is_empty(), "{context}: left behind: {left:?}");
}

/// A short ordinary run after a fault succeeds and finds nothing stale.
pub fn assert_next_run_succeeds(scratch: &Scratch, context: &str) {
    let mut run = Run::start(scratch, "next", &["--duration", "0.3"]);
    let f = run.finish(Duration::from_secs(30));
    let s = &f.summary;
    assert_eq!(
        f.code,
        Some(0),
        "{context}: the next run failed: {s:#} {}",
        f.stderr
    );
    assert_eq!(s["pipeline"]["samples_lost"], 0, "{context}");
    assert_eq!(
        s["stale_nodes_cleaned"], 0,
        "{context}: the faulty run left stale nodes to the next one"
    );
    let prefix = s["prefix"].as_str().expect("prefix").to_string();
    run.assert_nothing_left(s, &prefix, &format!("{context}, next run"));
}
