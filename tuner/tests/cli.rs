//! The `tuner` binary: outputs, exit statuses, Ctrl-C, and pipeline trials
//! that cost exactly what in-process trials cost.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use nbeam_shared::Scenario;
use serde_json::Value;

mod common;

use common::{json_of, Scratch};

const SCENARIO_71: &str = include_str!("../../configs/paper-7.1-tsmc.toml");

/// The tuner, its pipeline trials in this test binary's iceoryx2 domain.
fn tuner_command() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tuner"));
    nbeam_testkit::Domain::shared().isolate(&mut cmd);
    cmd
}

fn tuner(args: &[&str]) -> Output {
    tuner_command().args(args).output().expect("tuner runs")
}

fn assert_succeeded(out: &Output) {
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn out_dir(summary: &Value) -> PathBuf {
    PathBuf::from(summary["out_dir"].as_str().expect("out_dir"))
}

fn history(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("history.csv"))
        .expect("history.csv")
        .lines()
        .map(String::from)
        .collect()
}

#[test]
fn the_default_run_writes_history_best_and_summary() {
    let scratch = Scratch::new("default");
    let out = scratch.0.to_str().expect("utf-8");
    let run = tuner(&[
        "--particles",
        "3",
        "--generations",
        "2",
        "--seed",
        "5",
        "--json",
        "--out",
        out,
    ]);
    assert_succeeded(&run);
    let s = json_of(&run);
    assert_eq!(s["config"], "embedded configs/tune-7.1-tsmc.toml");
    assert_eq!(s["mode"], "inproc");
    assert_eq!(s["seed"], 5);
    assert_eq!(s["trials"], 6);
    assert_eq!(s["stop"], "generations");
    assert!(s["trials_per_second"].as_f64().expect("rate") > 0.0);
    let best = s["best"]["cost"].as_f64().expect("best cost");
    assert!(
        s["baseline"]["cost"].as_f64().is_some(),
        "the baseline is costed"
    );
    assert!(
        s["best"]["on_bounds"].is_array(),
        "the best's parameters on a bound, if any: {}",
        s["best"]
    );
    let params = s["best"]["params"].as_object().expect("params");
    assert!(params.contains_key("observer.k") && params.contains_key("surface.delta"));

    let dir = out_dir(&s);
    let rows = history(&dir);
    assert_eq!(rows.len(), 7, "header + 3 x 2 trials");
    assert!(rows[0].starts_with("generation,particle,"), "{}", rows[0]);
    assert!(rows[0].ends_with(",cost,status,settling_time,uc_inf,constraint_broken,digest"));
    // The best is the lowest cost of the history.
    let cost_column = rows[0].split(',').position(|c| c == "cost").expect("cost");
    let lowest = rows[1..]
        .iter()
        .map(|r| {
            r.split(',')
                .nth(cost_column)
                .expect("cost")
                .parse::<f64>()
                .expect("number")
        })
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best, lowest);
    assert!(dir.join("cost.png").is_file(), "the cost figure");

    let text = std::fs::read_to_string(dir.join("best.toml")).expect("best.toml");
    assert!(!text.contains("[tuning"));
    let scenario = Scenario::from_toml_str(&text, "best.toml").expect("best.toml parses");
    assert_eq!(scenario.name, "tsmc");
    for (name, v) in params {
        let gain = nbeam_tuner::space::Gain::from_name(name).expect("a gain");
        assert_eq!(gain.get(&scenario), v.as_f64(), "{name}");
    }
    let on_disk: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("summary.json")).expect("summary.json"),
    )
    .expect("json");
    assert_eq!(on_disk, s);
}

#[test]
fn configuration_errors_exit_2_and_name_the_key() {
    let scratch = Scratch::new("config");
    let bad = scratch.file(
        "bad.toml",
        &format!("{SCENARIO_71}\n[tuning.parameters]\n\"surface.delta\" = [5.0, 1.0]\n"),
    );
    let run = tuner(&[
        bad.to_str().expect("utf-8"),
        "--out",
        scratch.0.to_str().expect("utf-8"),
    ]);
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("tuning.parameters.\"surface.delta\""), "{err}");
    assert!(err.contains("bad.toml"), "{err}");

    let run = tuner(&["/nonexistent/tune.toml"]);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("/nonexistent/tune.toml"));

    let help = tuner(&["--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("--mode") && !text.contains("node"), "{text}");
}

#[test]
fn ctrl_c_stops_after_the_current_generation_and_keeps_the_best() {
    let scratch = Scratch::new("interrupt");
    let cfg = scratch.file(
        "long.toml",
        &format!(
            "{SCENARIO_71}\n[tuning]\nparticles = 4\ngenerations = 1000000\n[tuning.parameters]\n\"surface.delta\" = [1.0, 10.0]\n"
        ),
    );
    let child = tuner_command()
        .args([
            cfg.to_str().expect("utf-8"),
            "--json",
            "--out",
            scratch.0.join("out").to_str().expect("utf-8"),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    // Wait until some generations are on disk.
    let started = Instant::now();
    loop {
        let rows = std::fs::read_dir(scratch.0.join("out"))
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| e.ok())
            .map(|e| std::fs::read_to_string(e.path().join("history.csv")).unwrap_or_default())
            .map_or(0, |t| t.lines().count());
        if rows > 8 {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(30), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: kill(2) of our own child.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
    let out = child.wait_with_output().expect("wait");
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = json_of(&out);
    assert_eq!(s["stop"], "requested");
    assert_eq!(s["interrupted"], true);
    let generations = s["generations"].as_u64().expect("generations");
    assert!(generations >= 2);
    let dir = out_dir(&s);
    assert_eq!(history(&dir).len() as u64, 1 + 4 * generations);
    let text = std::fs::read_to_string(dir.join("best.toml")).expect("best.toml");
    Scenario::from_toml_str(&text, "best.toml").expect("best.toml parses");
}

/// One candidate set, both ways: every cost, status and trajectory digest
/// must be identical.
#[test]
fn pipeline_trials_cost_exactly_what_inproc_trials_cost() {
    let scratch = Scratch::new("pipeline");
    // One second: the paper's gains do not settle within it (the cost's
    // penalty branch, through the final state), random ones may.
    let short = SCENARIO_71.replace("duration = 10.0", "duration = 1.0");
    assert_ne!(short, SCENARIO_71);
    let cfg = scratch.file(
        "short.toml",
        &format!(
            "{short}\n[tuning]\nparticles = 2\ngenerations = 1\nseed = 3\ninclude_scenario = false\n[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n\"surface.alpha1\" = [20.0, 200.0]\n\"surface.delta\" = [1.0, 20.0]\n"
        ),
    );
    let cfg = cfg.to_str().expect("utf-8");
    let tuned = |args: &[&str], out: &str| {
        let out = scratch.0.join(out);
        let mut all = vec![cfg, "--json", "--out", out.to_str().expect("utf-8")];
        all.extend(args);
        let o = tuner(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
        json_of(&o)
    };
    let a = tuned(&[], "a");
    let b = tuned(&["--mode", "pipeline", "--jobs", "2"], "b");
    assert_eq!(b["mode"], "pipeline");
    assert_eq!(b["failed_trials"], 0, "{b:#}");
    for key in ["baseline", "best"] {
        for field in [
            "cost",
            "digest",
            "status",
            "settling_time",
            "uc_inf",
            "params",
        ] {
            assert_eq!(a[key][field], b[key][field], "{key}.{field}");
        }
        assert!(a[key]["digest"].as_str().is_some_and(|d| d.len() == 16));
    }
    assert_eq!(a["baseline"]["status"], "unsettled");
    let (ha, hb) = (history(&out_dir(&a)), history(&out_dir(&b)));
    assert_eq!(ha.len(), 3);
    assert_eq!(
        ha, hb,
        "every trial: same parameters, cost, status and digest"
    );
    // Successful trials leave no run directory behind.
    assert!(!out_dir(&b).join("trials").exists());

    // The in-process baseline of the library is the same number, bit for bit.
    let file = nbeam_tuner::TuningFile::load(Path::new(cfg)).expect("loads");
    let plan = file.plan().expect("plan");
    let e = nbeam_tuner::CostModel::new(&file.scenario, &plan.constraints)
        .evaluate(&nbeam_tuner::trial::inproc_trial(&file.scenario))
        .expect("costed");
    let piped_cost = b["baseline"]["cost"].as_f64().expect("cost");
    assert_eq!(e.cost.to_bits(), piped_cost.to_bits());
    assert_eq!(e.digest.as_deref(), b["baseline"]["digest"].as_str());
}

/// Real-time trials: each a pipeline on the wall clock, its timing in
/// `history.csv` and costed by `[tuning.constraints]`.
#[test]
fn realtime_trials_record_their_timing_and_pay_for_their_misses() {
    let scratch = Scratch::new("realtime");
    let short = SCENARIO_71.replace("duration = 10.0", "duration = 0.5");
    let cfg = scratch.file(
        "rt.toml",
        &format!(
            "{short}\n[tuning]\nparticles = 2\ngenerations = 1\nseed = 3\ninclude_scenario = false\n[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n[tuning.constraints]\ndeadline_miss_penalty = 0.001\n"
        ),
    );
    let out = scratch.0.join("rt");
    let o = tuner(&[
        cfg.to_str().expect("utf-8"),
        "--json",
        "--out",
        out.to_str().expect("utf-8"),
        "--mode",
        "pipeline",
        "--clock",
        "realtime",
    ]);
    assert_succeeded(&o);
    let s = json_of(&o);
    assert_eq!(s["clock"], "realtime");
    assert_eq!(s["failed_trials"], 0, "{s:#}");
    let lines = history(&out_dir(&s));
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no {name} in {header:?}"))
    };
    let (p50, p99, misses, cpu, cost, ts) = (
        col("loop_latency_p50_us"),
        col("loop_latency_p99_us"),
        col("deadline_misses"),
        col("cpu_s"),
        col("cost"),
        col("settling_time"),
    );
    assert_eq!(lines.len(), 3, "the header and two trials: {lines:#?}");
    for line in &lines[1..] {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), header.len(), "{line}");
        let num = |i: usize| {
            f[i].parse::<f64>()
                .unwrap_or_else(|e| panic!("{}: {e} in {line}", header[i]))
        };
        assert!(num(p50) > 0.0 && num(p50) <= num(p99), "{line}");
        assert!(num(cpu) > 0.0, "{line}");
        // The paper's gains do not settle in 0.5 s: the cost is the
        // unsettled branch plus the penalty of this trial's own misses.
        assert!(f[ts].is_empty(), "{line}");
        let base = num(cost) - 0.001 * num(misses);
        assert!((0.5..1.5).contains(&base), "{line}");
    }
    // In process there is no clock to keep: refused, not ignored.
    let o = tuner(&[cfg.to_str().expect("utf-8"), "--clock", "realtime"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("--mode pipeline"));
}

/// `--resume`: an interrupted campaign continued from its history.csv
/// runs only the trials it had not finished and ends with the history and
/// best of an uninterrupted run.
#[test]
fn a_resumed_campaign_runs_only_what_was_left_and_ends_as_if_never_stopped() {
    let scratch = Scratch::new("resume");
    let short = SCENARIO_71.replace("duration = 10.0", "duration = 1.0");
    let body = "[tuning]\nparticles = 3\ngenerations = 3\nseed = 11\ninclude_scenario = false\n[tuning.parameters]\n\"observer.k\" = [1.0, 10.0]\n\"surface.delta\" = [1.0, 40.0]\n";
    let cfg = scratch.file("c.toml", &format!("{short}\n{body}"));
    let cfg = cfg.to_str().expect("utf-8");
    let full = tuner(&[
        cfg,
        "--json",
        "--mode",
        "pipeline",
        "--out",
        scratch.0.join("full").to_str().expect("utf-8"),
    ]);
    assert_succeeded(&full);
    let full = json_of(&full);
    let whole = history(&out_dir(&full));
    assert_eq!(whole.len(), 1 + 9);
    // What an interruption after four trials leaves: the first generation
    // and one row of the second.
    let cut = scratch.0.join("cut");
    std::fs::create_dir_all(&cut).expect("dir");
    std::fs::write(
        cut.join("history.csv"),
        format!("{}\n", whole[..5].join("\n")),
    )
    .expect("write");
    let o = tuner(&[
        cfg,
        "--json",
        "--mode",
        "pipeline",
        "--keep-trials",
        "--resume",
        cut.to_str().expect("utf-8"),
    ]);
    assert_succeeded(&o);
    let resumed = json_of(&o);
    assert_eq!(resumed["resumed_trials"], 4);
    assert_eq!(resumed["trials"], 9);
    assert_eq!(resumed["best"], full["best"]);
    assert_eq!(history(&cut), whole, "the same history, row for row");
    let mut ran: Vec<String> = std::fs::read_dir(cut.join("trials"))
        .expect("trials kept")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    ran.sort();
    assert_eq!(
        ran,
        [
            "baseline",
            "g0001-p0001",
            "g0001-p0002",
            "g0002-p0000",
            "g0002-p0001",
            "g0002-p0002"
        ]
    );
    assert!(cut.join("history.before-resume.csv").is_file());

    // Another campaign's history is refused by name, not silently mixed in.
    let other = scratch.file(
        "other.toml",
        &format!(
            "{short}\n{}",
            body.replace("\"surface.delta\" = [1.0, 40.0]\n", "")
        ),
    );
    let o = tuner(&[
        other.to_str().expect("utf-8"),
        "--resume",
        cut.to_str().expect("utf-8"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0));
    assert!(
        err.contains("history") && err.contains("not this campaign's"),
        "{err}"
    );
}

/// The shipped robust example through the binary: every candidate costed
/// on its 60 cases, the spread in the summary and in `history.csv`.
#[test]
fn the_robust_example_runs_every_case_of_every_candidate() {
    let scratch = Scratch::new("robust");
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/tune-7.3-robust.toml");
    let run = tuner(&[
        config.to_str().expect("utf-8 path"),
        "--particles",
        "2",
        "--generations",
        "1",
        "--json",
        "--out",
        scratch.0.to_str().expect("utf-8 path"),
    ]);
    assert_succeeded(&run);
    let s = json_of(&run);
    assert_eq!(s["robust"]["cases"], 60, "{}", s["robust"]);
    assert_eq!(s["trials"], 2);
    // Two candidates and the paper's gains, each on every case.
    assert_eq!(s["runs"], 3 * 60);
    for key in ["baseline", "best"] {
        let r = &s[key]["robust"];
        assert_eq!(r["n_cases"], 60, "{key}: {r}");
        let worst = r["cost_max"].as_f64().expect("cost_max");
        let mean = r["cost_mean"].as_f64().expect("cost_mean");
        assert!(
            worst >= mean,
            "{key}: the worst case is no better than the mean: {r}"
        );
    }
    let rows = history(&out_dir(&s));
    let header: Vec<&str> = rows[0].split(',').collect();
    let n_cases = header
        .iter()
        .position(|c| *c == "n_cases")
        .expect("an n_cases column");
    assert_eq!(rows.len(), 3, "header + 2 trials");
    for row in &rows[1..] {
        assert_eq!(row.split(',').nth(n_cases), Some("60"), "{row}");
    }
}
