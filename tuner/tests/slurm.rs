//! Trials as Slurm job steps, through a real single-node cluster that the
//! test brings up on this machine (munged, slurmctld, slurmd of Debian's
//! slurm-wlm, private to the test: `testkit/slurm/cluster.sh`) and takes down
//! after: the same lockstep history as local trials, a killed step retried,
//! a step that cannot run costed as failed.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;

use common::{json_of, Scratch};

const SCENARIO_71: &str = include_str!("../../configs/paper-7.1-tsmc.toml");
const CLUSTER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../testkit/slurm/cluster.sh");

/// The test binary's cluster, up for as long as the binary runs.
struct Cluster {
    dir: PathBuf,
}

impl Cluster {
    fn conf(&self) -> PathBuf {
        self.dir.join("slurm.conf")
    }
}

fn cluster() -> &'static Cluster {
    static CLUSTER_UP: OnceLock<Cluster> = OnceLock::new();
    CLUSTER_UP.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("nbeam-slurm-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let out = Command::new(CLUSTER)
            .arg("up")
            .arg(&dir)
            .output()
            .expect("cluster.sh runs");
        assert!(
            out.status.success(),
            "a single-node Slurm cluster is needed (root, apt-get install slurm-wlm munge): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        // Statics are not dropped: take the cluster down when the test
        // binary exits, however its tests ended.
        let _ = CLUSTER_DIR.set(dir.clone());
        // SAFETY: registers a plain extern "C" function with no arguments.
        unsafe { libc::atexit(cluster_down) };
        Cluster { dir }
    })
}

static CLUSTER_DIR: OnceLock<PathBuf> = OnceLock::new();

extern "C" fn cluster_down() {
    if let Some(dir) = CLUSTER_DIR.get() {
        let _ = Command::new(CLUSTER).arg("down").arg(dir).status();
    }
}

fn with_cluster(test: impl FnOnce(&Cluster)) {
    test(cluster());
}

/// A tuning file of 7.1 with `duration` and a small swarm, in `scratch`.
fn campaign(scratch: &Scratch, duration: &str, particles: u32, generations: u32) -> String {
    let text = SCENARIO_71.replace("duration = 10.0", &format!("duration = {duration}"));
    let path = scratch.file(
        "c.toml",
        &format!(
            "{text}\n[tuning]\nparticles = {particles}\ngenerations = {generations}\nseed = 5\ninclude_scenario = false\n[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n\"surface.delta\" = [1.0, 40.0]\n"
        ),
    );
    path.to_str().expect("utf-8").to_string()
}

fn tuner_command(conf: Option<&Path>) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tuner"));
    nbeam_testkit::Domain::shared().isolate(&mut cmd);
    if let Some(conf) = conf {
        cmd.env("SLURM_CONF", conf);
    }
    cmd
}

fn history(summary: &Value) -> Vec<String> {
    let dir = PathBuf::from(summary["out_dir"].as_str().expect("out_dir"));
    std::fs::read_to_string(dir.join("history.csv"))
        .expect("history.csv")
        .lines()
        .map(String::from)
        .collect()
}

/// Every column but the last (`attempts`, which only Slurm runs have).
fn without_attempts(line: &str) -> String {
    line.rsplit_once(',')
        .map_or(line, |(head, _)| head)
        .to_string()
}

#[test]
fn a_lockstep_campaign_through_slurm_is_the_local_one_bit_for_bit() {
    with_cluster(|c| {
        let scratch = Scratch::new("same");
        let cfg = campaign(&scratch, "1.0", 3, 2);
        let run = |launcher: &str, out: &str| {
            let out = scratch.0.join(out);
            let o = tuner_command(Some(&c.conf()))
                .args([
                    &cfg,
                    "--json",
                    "--mode",
                    "pipeline",
                    "--jobs",
                    "2",
                    "--launcher",
                    launcher,
                    "--out",
                ])
                .arg(&out)
                .output()
                .expect("tuner runs");
            assert_eq!(
                o.status.code(),
                Some(0),
                "{launcher}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            json_of(&o)
        };
        let local = run("local", "local");
        let slurm = run("slurm", "slurm");
        assert_eq!(slurm["launcher"], "slurm");
        assert_eq!(local["launcher"], "local");
        assert_eq!(slurm["failed_trials"], 0, "{slurm:#}");
        assert_eq!(local["best"], slurm["best"]);
        assert_eq!(local["baseline"], slurm["baseline"]);
        let (hl, hs) = (history(&local), history(&slurm));
        assert_eq!(hs.len(), 1 + 3 * 2);
        assert_eq!(hs[0], format!("{},attempts", hl[0]));
        for (l, s) in hl.iter().zip(&hs) {
            assert_eq!(*l, without_attempts(s), "every cost column and digest");
        }
        assert!(
            hs[1..].iter().all(|s| s.ends_with(",1")),
            "no step needed a retry: {hs:#?}"
        );
    });
}

#[test]
fn a_killed_step_is_run_again_and_the_campaign_completes() {
    with_cluster(|c| {
        let scratch = Scratch::new("kill");
        // Real-time trials of one second: long enough to be caught running.
        let cfg = campaign(&scratch, "1.0", 2, 1);
        let out = scratch.0.join("out");
        let child = tuner_command(Some(&c.conf()))
            .args([
                &cfg,
                "--json",
                "--mode",
                "pipeline",
                "--clock",
                "realtime",
                "--launcher",
                "slurm",
                "--out",
            ])
            .arg(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("tuner starts");
        // The step of generation 0's first trial: the tuner process slurmd
        // started (not srun, whose command line names it too).
        let mine = out.to_str().expect("utf-8").to_string();
        let step = wait_for_step(&mine, "g0000-p0000", Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(300));
        let killed = Command::new("kill")
            .args(["-9", &step.to_string()])
            .status()
            .expect("kill");
        assert!(killed.success());
        let o = child.wait_with_output().expect("tuner ends");
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let s = json_of(&o);
        assert_eq!(s["failed_trials"], 0, "{s:#}");
        let h = history(&s);
        assert!(h[0].ends_with(",attempts"));
        let first = h
            .iter()
            .find(|l| l.starts_with("0,0,"))
            .expect("row of g0 p0");
        assert!(
            first.ends_with(",2"),
            "the killed trial took two steps: {first}"
        );
        assert!(!first.contains(",failed,"), "{first}");
        let second = h
            .iter()
            .find(|l| l.starts_with("0,1,"))
            .expect("row of g0 p1");
        assert!(second.ends_with(",1"), "{second}");
    });
}

/// The pid of the running step under `out` whose trial directory names
/// `label` (not another test's, which runs at the same time).
fn wait_for_step(out: &str, label: &str, within: Duration) -> u32 {
    let start = Instant::now();
    loop {
        for entry in std::fs::read_dir("/proc").expect("/proc").flatten() {
            let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
                continue;
            };
            let args: Vec<String> = cmdline
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let is_step = args.first().is_some_and(|a| a.ends_with("/tuner"))
                && args.get(1).is_some_and(|a| a == "trial")
                && args
                    .get(2)
                    .is_some_and(|a| a.starts_with(out) && a.ends_with(label));
            if is_step {
                return pid;
            }
        }
        assert!(
            start.elapsed() < within,
            "no step of {label} within {within:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_step_that_cannot_run_is_retried_then_costed_as_failed() {
    // No cluster here: an `srun` that always fails stands in for a broken
    // node. Every trial fails after 1 + retries steps, which stops the
    // campaign with the reason.
    let scratch = Scratch::new("broken");
    let bin = scratch.0.join("bin");
    std::fs::create_dir_all(&bin).expect("bin");
    let srun = bin.join("srun");
    std::fs::write(
        &srun,
        "#!/bin/sh\necho \"srun: error: node lost\" >&2\nexit 1\n",
    )
    .expect("fake srun");
    let chmod = Command::new("chmod")
        .arg("+x")
        .arg(&srun)
        .status()
        .expect("chmod");
    assert!(chmod.success());
    let cfg = campaign(&scratch, "1.0", 2, 1);
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let o = tuner_command(None)
        .env("PATH", path)
        .args([
            &cfg,
            "--mode",
            "pipeline",
            "--launcher",
            "slurm",
            "--retries",
            "1",
            "--out",
        ])
        .arg(scratch.0.join("out"))
        .output()
        .expect("tuner runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("Slurm step failed 2 times"), "{err}");
    assert!(err.contains("srun ended with"), "{err}");
}
