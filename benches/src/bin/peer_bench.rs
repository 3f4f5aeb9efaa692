//! The same control loop on this project's pipeline and on its peers, in
//! one run: loop latency, tick lateness, deadline misses and CPU per
//! system and rate, with the ratios of ours to each.
//!
//! `peer_bench [--rates 1000,10000] [--duration 10] [--rounds 1]
//!  [--systems nbeam,iceoryx2,dora,zenoh,uds,floor] [--rt-profile auto|on|off]
//!  [--hogs N] [--json PATH]`
//!
//! Rows run interleaved (every system at a rate, then the next round), so
//! the host's noise falls on all of them. Every system but `nbeam` runs the
//! loop kernel (`nbeam-loop-kernel`): the same plant clock, the same step
//! functions, the same role settings; `nbeam` is the real pipeline with its
//! supervisor and logger. The dora and Zenoh nodes build in their own
//! workspace (`benches/peers`), which this command builds when it needs them;
//! dora's CLI comes from PyPI into `benches/peers/target/venv`.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use serde_json::json;

use nbeam_benches::output::{create_parent, default_out, workspace_dir, write_results};
use nbeam_benches::peer::process::{children_cpu_s, start, start_all, stop_all, Running};
use nbeam_benches::peer::table::{print_measured, print_row, ratios, row_json, Measured};
use nbeam_benches::peer::{iox, run_role, uds, RowDir, SYSTEMS};
use nbeam_benches::{breakdown, floor};
use nbeam_benches::{machine, ProfileArg};
use nbeam_shared::config::ClockMode;
use nbeam_shared::{Role, Scenario};
use nbeam_supervisor::pipeline::{self, RunOptions};
use nbeam_supervisor::scenarios;

/// The roles of a loop's processes.
const LOOP_ROLES: [Role; 3] = [Role::Plant, Role::Estimator, Role::Controller];

/// dora's CLI, the version of the node API the peers' nodes build with.
const DORA_CLI: &str = "dora-rs-cli==1.1.0";

/// A row's processes get this long beyond the run's duration.
const ROW_GRACE: Duration = Duration::from_secs(120);

#[derive(Parser)]
struct Args {
    /// Loop rates in Hz.
    #[arg(long, value_delimiter = ',', default_value = "1000,10000")]
    rates: Vec<f64>,
    /// Seconds per row.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Rounds of every system at every rate, interleaved.
    #[arg(long, default_value_t = 1)]
    rounds: u32,
    /// The systems to run (nbeam, iceoryx2, dora, zenoh, uds, floor).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "nbeam,iceoryx2,dora,zenoh,uds,floor"
    )]
    systems: Vec<String>,
    /// The real-time profile for every system's loop processes (and the
    /// floor thread): `auto` is on as root.
    #[arg(long, value_enum, default_value_t = ProfileArg::Auto)]
    rt_profile: ProfileArg,
    /// CPU hogs (busy processes at normal priority) running through every row.
    #[arg(long, default_value_t = 0)]
    hogs: u32,
    /// Write the results here as JSON (its directory is created).
    #[arg(long, value_name = "PATH", alias = "out", default_value_os_t = default_out("peer_bench.json"))]
    json: PathBuf,
    /// Internal: a loop process of a row (`plant`, `estimator`, `controller`, `hog`).
    #[arg(long, hide = true)]
    role: Option<String>,
    #[arg(long, hide = true)]
    system: Option<String>,
    #[arg(long, hide = true)]
    dir: Option<PathBuf>,
    #[arg(long, hide = true)]
    prefix: Option<String>,
}

/// Where the peers' programs are, once built or installed.
struct Peers {
    bin_dir: PathBuf,
    dora: Option<PathBuf>,
}

fn peers_dir() -> PathBuf {
    workspace_dir().join("benches/peers")
}

/// Build the peers' nodes and find (or install) dora's CLI, as far as the
/// chosen systems need them.
fn prepare_peers(systems: &[String]) -> anyhow::Result<Option<Peers>> {
    let wants = |s: &str| systems.iter().any(|x| x == s);
    if !wants("dora") && !wants("zenoh") {
        return Ok(None);
    }
    let manifest = peers_dir().join("Cargo.toml");
    eprintln!(
        "peer_bench: building the peers' nodes ({})",
        manifest.display()
    );
    let status = Process::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
        .args(["build", "--release", "--locked", "--manifest-path"])
        .arg(&manifest)
        .status()
        .context("running cargo to build benches/peers")?;
    anyhow::ensure!(
        status.success(),
        "building {} failed ({status})",
        manifest.display()
    );
    let dora = if wants("dora") {
        Some(dora_cli()?)
    } else {
        None
    };
    Ok(Some(Peers {
        bin_dir: peers_dir().join("target/release"),
        dora,
    }))
}

/// `dora` on PATH, or the one in the peers' virtual environment, installed
/// from PyPI the first time.
fn dora_cli() -> anyhow::Result<PathBuf> {
    let venv = peers_dir().join("target/venv");
    let cli = venv.join("bin/dora");
    if cli.exists() {
        return Ok(cli);
    }
    eprintln!("peer_bench: installing {DORA_CLI} into {}", venv.display());
    let ok = Process::new("python3")
        .arg("-m")
        .arg("venv")
        .arg(&venv)
        .status()?
        .success()
        && Process::new(venv.join("bin/pip"))
            .args(["install", "-q", DORA_CLI])
            .status()?
            .success();
    anyhow::ensure!(
        ok && cli.exists(),
        "could not install {DORA_CLI} into {} (needs python3-venv and access to PyPI); leave dora out with --systems",
        venv.display()
    );
    Ok(cli)
}

/// The default scenario in real time at `rate` for the run's duration.
fn scenario_at(args: &Args, rate: f64) -> anyhow::Result<Scenario> {
    let mut s = scenarios::DEFAULT.load()?;
    s.timing.ts = 1.0 / rate;
    s.timing.duration = args.duration;
    s.pipeline.mode = ClockMode::Realtime;
    s.pipeline.rt_profile = args.rt_profile.profile();
    Ok(s)
}

/// Run one system at one rate in `dir`; `row` numbers the run's rows.
fn measure(
    args: &Args,
    system: &str,
    scenario: &Scenario,
    dir: &RowDir,
    row: usize,
    peers: Option<&Peers>,
) -> anyhow::Result<Measured> {
    std::fs::write(dir.scenario(), scenario.to_toml_string())
        .with_context(|| format!("writing {}", dir.scenario().display()))?;
    match system {
        "nbeam" => nbeam_row(scenario, dir),
        "floor" => floor_row(scenario),
        "iceoryx2" | "uds" => {
            let prefix = format!("nbeam-peer-{}-{row}", std::process::id());
            loop_row(args, dir, spawn_local(system, dir, &prefix)?)
        }
        "zenoh" => {
            let peers = peers.context("zenoh needs the peers' nodes")?;
            loop_row(
                args,
                dir,
                spawn_zenoh(&peers.bin_dir.join("peer-zenoh"), dir)?,
            )
        }
        "dora" => {
            let peers = peers.context("dora needs the peers' nodes")?;
            loop_row(args, dir, spawn_dora(peers, dir)?)
        }
        other => anyhow::bail!("--systems: unknown system {other:?} (one of {SYSTEMS:?})"),
    }
}

/// The three loop processes of `iceoryx2` or `uds`: this binary in a role.
fn spawn_local(system: &str, dir: &RowDir, prefix: &str) -> anyhow::Result<Vec<Running>> {
    let exe = std::env::current_exe().context("finding peer_bench's own executable")?;
    let cmds = LOOP_ROLES
        .iter()
        .map(|role| {
            let mut p = Process::new(&exe);
            p.args([
                "--role",
                role.as_ref(),
                "--system",
                system,
                "--prefix",
                prefix,
            ])
            .arg("--dir")
            .arg(&dir.0);
            (format!("{system} {role}"), p)
        })
        .collect();
    start_all(cmds)
}

/// Three Zenoh peers, each listening on its own port; the estimator
/// dials the plant, the controller both.
fn spawn_zenoh(bin: &Path, dir: &RowDir) -> anyhow::Result<Vec<Running>> {
    let ports = free_ports()?;
    let ep = |i: usize| format!("tcp/127.0.0.1:{}", ports[i]);
    let cmds = LOOP_ROLES
        .iter()
        .enumerate()
        .map(|(i, role)| {
            let mut p = Process::new(bin);
            p.arg(role.to_string())
                .arg("--scenario")
                .arg(dir.scenario())
                .arg("--result")
                .arg(dir.result(*role))
                .args(["--listen", &ep(i)]);
            if i > 0 {
                p.args(["--connect", &(0..i).map(ep).collect::<Vec<_>>().join(",")]);
            }
            (format!("zenoh {role}"), p)
        })
        .collect();
    start_all(cmds)
}

/// `dora run` on the row's dataflow.
fn spawn_dora(peers: &Peers, dir: &RowDir) -> anyhow::Result<Vec<Running>> {
    let cli = peers.dora.as_ref().context("dora's CLI is not installed")?;
    let flow = dir.0.join("dataflow.yml");
    std::fs::write(&flow, dataflow(&peers.bin_dir.join("peer-dora"), dir))
        .with_context(|| format!("writing {}", flow.display()))?;
    let mut cmd = Process::new(cli);
    cmd.arg("run")
        .arg(&flow)
        .args(["--log-level", "warn"])
        .current_dir(&dir.0)
        .stdout(Stdio::null());
    Ok(vec![start("dora run", &mut cmd)?])
}

/// Three loopback ports free at the moment of asking.
fn free_ports() -> anyhow::Result<[u16; 3]> {
    let l: Vec<_> = (0..3)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0"))
        .collect::<Result<_, _>>()
        .context("finding free loopback ports for the Zenoh peers")?;
    let port = |i: usize| l[i].local_addr().map(|a| a.port());
    Ok([port(0)?, port(1)?, port(2)?])
}

/// The three nodes as a dora dataflow: the plant's measurement to the
/// estimator, its estimate to the controller, its command back.
fn dataflow(node: &Path, dir: &RowDir) -> String {
    let args = |role: Role| {
        format!(
            "{role} --scenario {} --result {}",
            dir.scenario().display(),
            dir.result(role).display()
        )
    };
    format!(
        "nodes:\n  - id: plant\n    path: {n}\n    args: {p}\n    inputs:\n      command: controller/command\n    outputs:\n      - measurement\n  - id: estimator\n    path: {n}\n    args: {e}\n    inputs:\n      measurement: plant/measurement\n    outputs:\n      - estimate\n  - id: controller\n    path: {n}\n    args: {c}\n    inputs:\n      estimate: estimator/estimate\n    outputs:\n      - command\n",
        n = node.display(),
        p = args(Role::Plant),
        e = args(Role::Estimator),
        c = args(Role::Controller),
    )
}

/// Wait for a row's processes (all of them watched at once, so one that
/// fails early ends the row at once), then read what each measured.
fn loop_row(args: &Args, dir: &RowDir, mut running: Vec<Running>) -> anyhow::Result<Measured> {
    let give_up = Instant::now() + Duration::from_secs_f64(args.duration) + ROW_GRACE;
    let mut done = vec![false; running.len()];
    while done.iter().any(|d| !d) {
        for (i, r) in running.iter_mut().enumerate() {
            if done[i] {
                continue;
            }
            if let Some(status) = r.child.try_wait()? {
                if !status.success() {
                    let name = r.name.clone();
                    stop_all(&mut running);
                    anyhow::bail!("{name} failed ({status}); its message is above");
                }
                done[i] = true;
            }
        }
        if Instant::now() > give_up {
            let hung: Vec<String> = running
                .iter()
                .zip(&done)
                .filter(|(_, d)| !**d)
                .map(|(r, _)| r.name.clone())
                .collect();
            stop_all(&mut running);
            anyhow::bail!(
                "{} did not end within the row's duration + {} s",
                hung.join(", "),
                ROW_GRACE.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let [plant, est, ctl] = dir.results()?;
    let timing = plant.plant.context("the plant's result has no timing")?;
    Ok(Measured {
        periods: timing.periods,
        latency: Some(timing.loop_latency_us),
        command_latency: Some(timing.command_latency_us),
        lateness: timing.tick_lateness_us,
        misses: timing.deadline_misses,
        cores: (plant.cpu_s + est.cpu_s + ctl.cpu_s) / plant.wall_s.max(1e-9),
        cores_all: None,
        rejected: plant.rejected + est.rejected + ctl.rejected,
        connect_s: Some(timing.connect_s),
        safe_command_periods: None,
        breakdown: None,
    })
}

fn nbeam_row(scenario: &Scenario, dir: &RowDir) -> anyhow::Result<Measured> {
    let options = RunOptions {
        mode: None,
        duration: None,
        out: dir.0.join("runs"),
        progress: false,
        live: None,
    };
    let outcome = pipeline::run(scenario, &options).context("the pipeline")?;
    let sum = &outcome.summary;
    let p = sum
        .pipeline
        .as_ref()
        .context("the pipeline's summary has no timing")?;
    Ok(Measured {
        periods: p.ticks.unwrap_or(0),
        latency: p.loop_latency_us,
        command_latency: None,
        lateness: p.tick_lateness_us.unwrap_or_default(),
        misses: p.deadline_misses.unwrap_or(0),
        cores: sum.cpu.as_ref().map_or(f64::NAN, |c| c.share_of_one_core),
        cores_all: None,
        rejected: p.samples_lost,
        connect_s: None,
        safe_command_periods: p.safe_command_periods,
        breakdown: Some(breakdown::of_run(sum)?),
    })
}

fn floor_row(scenario: &Scenario) -> anyhow::Result<Measured> {
    let settings = scenario.settings(Role::Plant);
    let ts_ns = (scenario.timing.ts * 1e9).round() as u64;
    let f = floor::measure(
        ts_ns,
        scenario.timing.steps(),
        settings.wait,
        settings.realtime,
    )?;
    Ok(Measured {
        periods: scenario.timing.steps(),
        latency: None,
        command_latency: None,
        lateness: f.lateness,
        misses: f.misses,
        cores: f.cpu_s / scenario.timing.duration,
        cores_all: None,
        rejected: 0,
        connect_s: None,
        safe_command_periods: None,
        breakdown: None,
    })
}

/// A child of a row: a loop process of `iceoryx2` or `uds`, or a hog.
fn child(args: &Args, role: &str) -> anyhow::Result<()> {
    if role == "hog" {
        loop {
            std::hint::black_box(0u64.wrapping_add(1));
        }
    }
    nbeam_shared::ipc::quiet_logging();
    let dir = RowDir(args.dir.clone().context("--dir")?);
    let role: Role = role.parse().map_err(|e| anyhow::anyhow!("--role: {e}"))?;
    match args.system.as_deref() {
        Some("iceoryx2") => {
            let prefix = args.prefix.clone().context("--prefix")?;
            let p = prefix.clone();
            let e = prefix.clone();
            run_role(
                &dir,
                role,
                move |s| iox::plant(&p, s),
                move |s| iox::estimator(&e, s),
                move |s| iox::controller(&prefix, s),
            )
        }
        Some("uds") => {
            let d = dir.0.clone();
            run_role(
                &dir,
                role,
                |_| uds::Link::bind(&d, Role::Plant, Role::Estimator),
                |_| uds::Link::bind(&d, Role::Estimator, Role::Controller),
                |_| uds::Link::bind(&d, Role::Controller, Role::Plant),
            )
        }
        other => anyhow::bail!("--system {other:?}: a child runs iceoryx2 or uds"),
    }
}

/// Busy processes for the whole of a run, stopped when dropped (and
/// by the kernel should the benchmark die first).
struct Hogs(Vec<Running>);

impl Hogs {
    fn start(n: u32) -> anyhow::Result<Hogs> {
        let exe = std::env::current_exe().context("finding peer_bench's own executable")?;
        let cmds = (0..n)
            .map(|i| {
                let mut p = Process::new(&exe);
                p.args(["--role", "hog"]);
                // Die with the benchmark however it ends, set before the
                // hog runs a single instruction of its own.
                // SAFETY: prctl is async-signal-safe.
                unsafe {
                    p.pre_exec(|| {
                        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL, 0, 0, 0);
                        Ok(())
                    })
                };
                (format!("CPU hog {i}"), p)
            })
            .collect();
        Ok(Hogs(start_all(cmds)?))
    }
}

impl Drop for Hogs {
    fn drop(&mut self) {
        stop_all(&mut self.0);
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    for s in &args.systems {
        anyhow::ensure!(
            SYSTEMS.contains(&s.as_str()),
            "--systems: unknown system {s:?} (one of {SYSTEMS:?})"
        );
    }
    create_parent(&args.json)?;
    let peers = prepare_peers(&args.systems)?;
    let base = std::env::temp_dir().join(format!("nbeam-peer-bench-{}", std::process::id()));
    let _hogs = Hogs::start(args.hogs)?;
    let settings = json!({
        "duration_s": args.duration,
        "rt_profile": args.rt_profile.profile().as_str(),
        "rt_profile_on": args.rt_profile.profile().enabled(),
        "hogs": args.hogs,
    });
    let mut rows = Vec::new();
    let mut failed = 0;
    print_row([
        "rate", "system", "r", "lat p50", "p99", "p99.9", "max", "all p50", "late p99", "max",
        "misses", "cores",
    ]);
    for round in 1..=args.rounds {
        for &rate in &args.rates {
            let scenario = scenario_at(args, rate)?;
            for system in SYSTEMS
                .iter()
                .filter(|s| args.systems.iter().any(|x| x == *s))
            {
                let dir = RowDir(base.join(format!("{system}-{rate}-{round}")));
                std::fs::create_dir_all(&dir.0)
                    .with_context(|| format!("creating {}", dir.0.display()))?;
                let before = children_cpu_s();
                let started = Instant::now();
                match measure(args, system, &scenario, &dir, rows.len(), peers.as_ref()) {
                    Ok(mut m) => {
                        let wall = started.elapsed().as_secs_f64();
                        m.cores_all =
                            (*system != "floor").then(|| (children_cpu_s() - before) / wall);
                        print_measured(system, rate, round, &m);
                        if let Some(b) = &m.breakdown {
                            breakdown::print(b);
                        }
                        rows.push(row_json(&settings, system, rate, round, &m));
                        let _ = std::fs::remove_dir_all(&dir.0);
                    }
                    // A failed row is kept as such (its files too), and
                    // the rest of the run goes on.
                    Err(e) => {
                        let why = format!("{e:#}");
                        eprintln!("peer_bench: {system} at {rate} Hz, round {round} failed (files in {}): {why}", dir.0.display());
                        failed += 1;
                        rows.push(
                            json!({"system": system, "rate": rate, "round": round, "error": why}),
                        );
                    }
                }
            }
        }
    }
    let ratios = ratios(&rows, &args.rates);
    if failed == 0 {
        let _ = std::fs::remove_dir_all(&base);
    }
    let result = json!({"bench": "peer", "machine": machine(), "rows": rows, "ratios": ratios});
    write_results(&args.json, &result)?;
    anyhow::ensure!(
        failed == 0,
        "{failed} rows failed (their reasons are above and in the JSON)"
    );
    Ok(())
}

fn main() -> ExitCode {
    if let Some(code) = nbeam_supervisor::node_dispatch::dispatch_from_env() {
        return code;
    }
    let args = Args::parse();
    if let Err(e) = nbeam_shared::ipc::load_domain() {
        eprintln!("peer_bench: {e}");
        return ExitCode::FAILURE;
    }
    let result = match args.role.as_deref() {
        Some(role) => child(&args, role),
        None => run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("peer_bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}
