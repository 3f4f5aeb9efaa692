//! Fault injection: processes of a running pipeline are killed, stopped or
//! interrupted, and the supervisor must end the run in a defined way, name
//! what failed, leave no process and no iceoryx2 resource behind, keep the
//! log complete up to the period it reports, and let the next run start
//! cleanly.

mod common;

use std::collections::BTreeSet;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{alive, children_matching, cmdline, exclusive, is_stopped, Scratch};
use iceoryx2::prelude::*;
use serde_json::Value;

const ROLES: [&str; 4] = ["plant", "estimator", "controller", "logger"];

/// `supervisor run` exit statuses (supervisor/src/pipeline/mod.rs).
const EXIT_PROCESS_FAILED: i32 = 3;
const EXIT_INTERRUPTED: i32 = 130;

/// Realtime runs of the default scenario: 1 ms periods.
const REALTIME_S: f64 = 3.0;
const REALTIME_TICKS: u64 = 3000;
/// Periods a killed logger may lose: what it had not flushed yet
/// (`pipeline.flush_interval` = 0.1 s = 100 periods), the periods the plant
/// ran between the kill and the stop, and the logger's lag on two cores.
const LOGGER_LOSS_BOUND: u64 = 250;

/// splitmix64: a small deterministic generator, so a failing seed replays.
struct Prng(u64);

impl Prng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `lo..hi`.
    fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo)
    }
}

/// A supervisor started in its own process group, its stdout (the JSON
/// summary) and stderr going to files in the scratch directory.
struct Run {
    child: Option<Child>,
    stdout: PathBuf,
    stderr: PathBuf,
    /// Every process of the run seen so far; whatever is left of them is
    /// continued and killed on drop, so a failing test leaves nothing behind.
    pids: BTreeSet<u32>,
}

struct Finished {
    code: Option<i32>,
    summary: Value,
    stderr: String,
}

impl Run {
    fn start(scratch: &Scratch, tag: &str, args: &[&str]) -> Run {
        let stdout = scratch.0.join(format!("{tag}.json"));
        let stderr = scratch.0.join(format!("{tag}.stderr"));
        let child = common::supervisor_command()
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
            pids,
        }
    }

    fn pid(&self) -> u32 {
        self.child.as_ref().expect("running").id()
    }

    /// The pid of a role, once the supervisor has started it.
    fn role_pid(&mut self, role: &str) -> u32 {
        let deadline = Instant::now() + Duration::from_secs(15);
        loop {
            self.note_children();
            let needle = format!("node {role} ");
            if let Some(&pid) = children_matching(self.pid(), &needle).first() {
                return pid;
            }
            assert!(Instant::now() < deadline, "no {role} process appeared");
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Remember every current child of the supervisor.
    fn note_children(&mut self) -> Vec<u32> {
        let children = children_matching(self.pid(), " node ");
        self.pids.extend(&children);
        children
    }

    /// The run directory, from a child's `--run-dir` argument.
    fn run_dir(&mut self) -> PathBuf {
        let pid = self.role_pid("plant");
        PathBuf::from(arg_of(pid, "--run-dir").expect("--run-dir"))
    }

    fn prefix(&mut self) -> String {
        let pid = self.role_pid("plant");
        arg_of(pid, "--prefix").expect("--prefix")
    }

    /// Wait for the supervisor to exit (at most `limit`), reaping it.
    fn finish(&mut self, limit: Duration) -> Finished {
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
    fn kill_everything(&mut self) -> Vec<u32> {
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

fn signal(pid: u32, sig: i32) {
    // SAFETY: kill(2) of a process this test started.
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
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
fn seqs(path: &Path) -> Vec<u64> {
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

/// Wait until the logger has flushed at least `n` rows of `trajectory.csv`;
/// returns how many there are.
fn wait_for_rows(run_dir: &Path, n: u64, limit: Duration) -> u64 {
    let path = run_dir.join("trajectory.csv");
    let deadline = Instant::now() + limit;
    loop {
        let rows = seqs(&path).len() as u64;
        if rows >= n {
            return rows;
        }
        assert!(
            Instant::now() < deadline,
            "trajectory.csv has {rows} rows, waited for {n}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The log holds periods 0..=through, in order, with no gap.
fn assert_log_complete_through(run_dir: &Path, through: u64, context: &str) {
    for file in ["trajectory.csv", "measurement.csv"] {
        let s = seqs(&run_dir.join(file));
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

/// Files of the directories where iceoryx2 keeps its resources, except the
/// machine-wide management segment every iceoryx2 process shares.
fn ipc_files() -> BTreeSet<PathBuf> {
    let mut set = BTreeSet::new();
    for dir in [
        "/dev/shm",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/nodes",
        "/tmp/iceoryx2/services",
    ] {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let node_dir = dir == "/tmp/iceoryx2/nodes" && e.path().is_dir();
            if node_dir || (name.starts_with("iox2_") && !name.ends_with(".global_mgmt")) {
                set.insert(e.path());
            }
        }
    }
    set
}

/// Services whose name starts with `prefix`.
fn services_under(prefix: &str) -> Vec<String> {
    nbeam_shared::ipc::quiet_logging();
    let mut names = Vec::new();
    let _ = <ipc::Service as iceoryx2::service::Service>::list(Config::global_config(), |s| {
        let name = s.static_details.name().to_string();
        if name.starts_with(prefix) {
            names.push(name);
        }
        CallbackProgression::Continue
    });
    names
}

/// Nothing of the run outlives it: no process, no service under its
/// prefix, no file in /dev/shm or /tmp/iceoryx2 that was not there before.
fn assert_nothing_left(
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

/// The pids the summary names.
fn summary_pids(s: &Value) -> BTreeSet<u32> {
    ROLES
        .iter()
        .filter_map(|r| s["processes"][r]["pid"].as_u64().map(|p| p as u32))
        .collect()
}

/// A short ordinary run after a fault succeeds and finds nothing stale.
fn assert_next_run_succeeds(scratch: &Scratch, context: &str) {
    let before = ipc_files();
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
    let mut pids = run.pids.clone();
    pids.extend(summary_pids(s));
    let prefix = s["prefix"].as_str().expect("prefix").to_string();
    assert_nothing_left(&before, &pids, &prefix, &format!("{context}, next run"));
}

/// kill -9 of `role` at a pseudo-random period of a realtime run.
fn kill_role_at_random_tick(role: &str, seed: u64) {
    let _machine = exclusive();
    let scratch = Scratch::new(&format!("fault-kill-{role}-{seed}"));
    let context = format!("kill -9 {role}, seed {seed}");
    let at = Prng(seed ^ 0x006e_6265_616d).range(200, REALTIME_TICKS - 800);
    let before = ipc_files();
    let duration = REALTIME_S.to_string();
    let mut run = Run::start(&scratch, "run", &["--duration", &duration]);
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
    // The period of the failure, from the plant's status (ten a second),
    // against the rows the logger had flushed (every 0.1 s) at the kill.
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
    assert_log_complete_through(&run_dir, through, &context);
    if role == "logger" {
        // Without its report the supervisor reads the log on disk (the
        // shortest of its files), short of the plant's last period by at
        // most the unflushed tail.
        let rows = seqs(&run_dir.join("trajectory.csv"));
        assert!(through < rows.len() as u64, "{context}");
        let ticks = p["ticks"].as_u64().expect("ticks");
        assert!(
            ticks - (through + 1) <= LOGGER_LOSS_BOUND,
            "{context}: complete through {through}, the plant ran {ticks} periods"
        );
    }
    let mut pids = run.pids.clone();
    pids.extend(summary_pids(s));
    assert_nothing_left(&before, &pids, &prefix, &context);
    drop(run);
    assert_next_run_succeeds(&scratch, &context);
}

const SEEDS: [u64; 2] = [1, 2];

/// A plant killed mid-run: exit 3 naming the plant, log complete to the
/// period it reports, no orphan, no leftover shared memory, next run clean.
#[test]
fn killing_the_plant_fails_the_run_cleanly_and_keeps_the_log() {
    for seed in SEEDS {
        kill_role_at_random_tick("plant", seed);
    }
}

/// Same property for the estimator.
#[test]
fn killing_the_estimator_fails_the_run_cleanly_and_keeps_the_log() {
    for seed in SEEDS {
        kill_role_at_random_tick("estimator", seed);
    }
}

/// Same property for the controller.
#[test]
fn killing_the_controller_fails_the_run_cleanly_and_keeps_the_log() {
    for seed in SEEDS {
        kill_role_at_random_tick("controller", seed);
    }
}

/// A killed logger stops the run after the others are stopped; what it had
/// flushed is a gap-free prefix of the run.
#[test]
fn killing_the_logger_stops_the_others_and_keeps_what_was_flushed() {
    for seed in SEEDS {
        kill_role_at_random_tick("logger", seed);
    }
}

fn stop(pid: u32) {
    signal(pid, libc::SIGSTOP);
    let deadline = Instant::now() + Duration::from_secs(2);
    while !is_stopped(pid) {
        assert!(Instant::now() < deadline, "{pid} did not stop");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Realtime: a controller stopped mid-run costs deadline misses, the plant
/// holds the last command for `max_consecutive_misses` periods and then
/// applies the safe command to the end of the run; the run then fails
/// naming the stopped controller (not a process that waited for it).
#[test]
fn a_stopped_controller_in_real_time_gets_the_safe_command_and_is_named() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-stop-realtime");
    let context = "SIGSTOP controller, realtime";
    let before = ipc_files();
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
    let mut pids = run.pids.clone();
    pids.extend(summary_pids(s));
    assert_nothing_left(&before, &pids, &prefix, context);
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
    let config = scratch.0.join("lockstep.toml");
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/paper-7.3-adaptive.toml");
    let input_timeout = 1.0;
    let text = std::fs::read_to_string(base).expect("config");
    assert!(
        !text.contains("[pipeline]"),
        "the base config sets [pipeline]"
    );
    std::fs::write(
        &config,
        format!("{text}\n[pipeline]\ninput_timeout = {input_timeout:?}\n"),
    )
    .expect("write config");
    let config = config.to_str().expect("utf-8").to_string();
    let mut rng = Prng(11);
    for role in ["controller", "estimator"] {
        let context = format!("SIGSTOP {role}, lockstep");
        let before = ipc_files();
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
        let logs: String = ["plant", "estimator", "controller"]
            .iter()
            .map(|r| std::fs::read_to_string(run_dir.join(format!("{r}.log"))).unwrap_or_default())
            .collect();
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
        let mut pids = run.pids.clone();
        pids.extend(summary_pids(s));
        assert_nothing_left(&before, &pids, &prefix, &context);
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
    let before = ipc_files();
    let duration = REALTIME_S.to_string();
    let mut run = Run::start(&scratch, "run", &["--duration", &duration]);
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
    let mut pids = run.pids.clone();
    pids.extend(summary_pids(s));
    assert_nothing_left(&before, &pids, &prefix, context);
    drop(run);
    assert_next_run_succeeds(&scratch, context);
}

/// A run whose supervisor and children all died by SIGKILL leaves its
/// iceoryx2 resources behind; the next run removes them, says how many
/// stale nodes it removed, and succeeds.
#[test]
fn the_next_run_removes_what_a_killed_run_left_behind() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-stale");
    let before = ipc_files();
    let duration = REALTIME_S.to_string();
    let mut run = Run::start(&scratch, "killed", &["--duration", &duration]);
    let run_dir = run.run_dir();
    let old_prefix = run.prefix();
    wait_for_rows(&run_dir, 300, Duration::from_secs(15));
    let children = run.kill_everything();
    assert_eq!(children.len(), 4, "children {children:?}");
    let deadline = Instant::now() + Duration::from_secs(5);
    while !alive(&children).is_empty() {
        assert!(
            Instant::now() < deadline,
            "still alive: {:?}",
            alive(&children)
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let left: BTreeSet<PathBuf> = ipc_files().difference(&before).cloned().collect();
    assert!(!left.is_empty(), "the killed run left nothing to clean");
    assert!(!services_under(&old_prefix).is_empty());

    let mut next = Run::start(&scratch, "next", &["--duration", "0.3"]);
    let f = next.finish(Duration::from_secs(30));
    let s = &f.summary;
    assert_eq!(f.code, Some(0), "{s:#} {}", f.stderr);
    // The supervisor and the four roles of the killed run.
    let cleaned = s["stale_nodes_cleaned"]
        .as_u64()
        .expect("stale_nodes_cleaned");
    assert!(cleaned >= 5, "stale nodes cleaned {cleaned}");
    let still: Vec<_> = left.iter().filter(|f| f.exists()).collect();
    assert!(still.is_empty(), "not cleaned: {still:?}");
    assert!(services_under(&old_prefix).is_empty());
    let mut pids = next.pids.clone();
    pids.extend(summary_pids(s));
    let prefix = s["prefix"].as_str().expect("prefix").to_string();
    assert_nothing_left(&before, &pids, &prefix, "after the stale run");
}

/// A command running `argv` as user `nobody`, if this machine can do that.
fn as_nobody(argv: &[&str]) -> Option<Command> {
    // SAFETY: getuid(2) has no preconditions.
    if unsafe { libc::getuid() } != 0 {
        return None;
    }
    let setpriv = ["/usr/bin/setpriv", "/bin/setpriv"]
        .into_iter()
        .find(|p| Path::new(p).is_file())?;
    let mut cmd = Command::new(setpriv);
    cmd.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .args(argv)
        .stdin(Stdio::null());
    Some(cmd)
}

/// The run's shared memory is its owner's: every file iceoryx2 creates for
/// it in /dev/shm (and /tmp/iceoryx2) has no group or other permission bits,
/// another user can open none of them, and a role started by another user
/// on the run's prefix cannot join it (the run goes on undisturbed).
#[test]
fn the_run_s_shared_memory_is_accessible_to_its_owner_only() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-access");
    let before = ipc_files();
    let mut run = Run::start(&scratch, "run", &["--duration", "2"]);
    let run_dir = run.run_dir();
    let prefix = run.prefix();
    run.note_children();
    wait_for_rows(&run_dir, 200, Duration::from_secs(15));
    let files: Vec<PathBuf> = ipc_files().difference(&before).cloned().collect();
    let shm: Vec<&PathBuf> = files.iter().filter(|f| f.starts_with("/dev/shm")).collect();
    assert!(!shm.is_empty(), "no shared memory for the run");
    // SAFETY: getuid(2) has no preconditions.
    let uid = unsafe { libc::getuid() };
    let mut open_to_others = Vec::new();
    for f in &files {
        let Ok(meta) = std::fs::symlink_metadata(f) else {
            continue; // removed meanwhile
        };
        if meta.is_dir() {
            continue;
        }
        assert_eq!(meta.uid(), uid, "{}", f.display());
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            open_to_others.push(format!("{} {mode:o}", f.display()));
        }
    }
    assert!(
        open_to_others.is_empty(),
        "readable or writable by others: {open_to_others:?}"
    );

    let intruder_dir = scratch.0.join("intruder");
    std::fs::create_dir_all(&intruder_dir).expect("intruder dir");
    std::fs::set_permissions(&intruder_dir, std::fs::Permissions::from_mode(0o777)).expect("chmod");
    let scenario = run_dir.join("scenario.toml");
    let shm_args: Vec<&str> = shm.iter().map(|p| p.to_str().expect("utf-8")).collect();
    let mut script = vec![
        "/bin/sh",
        "-c",
        r#"for f; do if : 2>/dev/null <"$f"; then echo "$f"; fi; done"#,
        "sh",
    ];
    script.extend(&shm_args);
    match as_nobody(&script) {
        None => eprintln!("skipped the other-user checks: cannot run a process as nobody"),
        Some(mut cmd) => {
            let out = cmd.output().expect("sh as nobody");
            let opened = String::from_utf8_lossy(&out.stdout);
            assert!(opened.trim().is_empty(), "nobody opened: {opened}");
            let exe = env!("CARGO_BIN_EXE_supervisor");
            let argv = [
                exe,
                "node",
                "controller",
                "--scenario",
                scenario.to_str().expect("utf-8"),
                "--prefix",
                &prefix,
                "--run-dir",
                intruder_dir.to_str().expect("utf-8"),
            ];
            let out = as_nobody(&argv)
                .expect("as nobody")
                .output()
                .expect("intruder runs");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "another user joined the run: {err}");
            assert!(err.contains("controller"), "{err}");
        }
    }
    let f = run.finish(Duration::from_secs(30));
    let s = &f.summary;
    assert_eq!(f.code, Some(0), "{s:#}");
    assert_eq!(s["pipeline"]["samples_lost"], 0);
    assert_eq!(s["pipeline"]["duplicates"], 0);
    let mut pids = run.pids.clone();
    pids.extend(summary_pids(s));
    assert_nothing_left(&before, &pids, &prefix, "access");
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
    let config = scratch.0.join("restart.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/paper-7.3-adaptive.toml"),
    )
    .expect("config");
    std::fs::write(
        &config,
        format!("{text}\n[processes.controller]\nrestart = \"on-failure\"\nmax_restarts = 1\n"),
    )
    .expect("write config");
    let before = ipc_files();
    let duration = REALTIME_S.to_string();
    let mut run = Run::start(
        &scratch,
        "run",
        &[config.to_str().expect("utf-8"), "--duration", &duration],
    );
    let run_dir = run.run_dir();
    let prefix = run.prefix();
    let victim = run.role_pid("controller");
    run.note_children();
    let observed = wait_for_rows(&run_dir, 1000, Duration::from_secs(15));
    signal(victim, libc::SIGKILL);
    // The replacement appears under the same supervisor.
    let deadline = Instant::now() + Duration::from_secs(5);
    let replacement = loop {
        run.note_children();
        let now = children_matching(run.pid(), "node controller ");
        if let Some(&pid) = now.iter().find(|&&p| p != victim) {
            break pid;
        }
        assert!(Instant::now() < deadline, "no new controller appeared");
        std::thread::sleep(Duration::from_millis(10));
    };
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
    let commands: BTreeSet<u64> = seqs(&run_dir.join("command.csv")).into_iter().collect();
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
    let mut pids = run.pids.clone();
    pids.extend(summary_pids(s));
    pids.insert(victim);
    assert_nothing_left(&before, &pids, &prefix, "restart");
}
