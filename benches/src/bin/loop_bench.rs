//! The real pipeline at given rates and wait strategies: loop latency and
//! tick lateness percentiles, deadline misses and CPU share.
//!
//! `loop_bench [--rates 1000,2000,5000,10000,20000] [--strategies event,hybrid,hybrid/event/event]
//!  [--duration 5] [--cpu-dma-latency-us 0] [--out PATH]`, writing its JSON
//! to `target/bench/loop_bench.json` unless `--out` says where.
//!
//! Before each rate a `floor` row: one bare thread sleeping to the same
//! schedule with nothing else running, i.e. what the machine itself allows.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use serde_json::{json, Value};

use nbeam_benches::floor::{self, Floor};
use nbeam_benches::output::{create_parent, default_out, write_results};
use nbeam_benches::{cell, machine, ProfileArg};
use nbeam_shared::config::{
    profile_priority, ClockMode, ProcessConfig, WaitStrategy, DEFAULT_PREWAKE_US,
};
use nbeam_shared::wait::WaitPolicy;
use nbeam_shared::{Role, Scenario};
use nbeam_supervisor::pipeline::{self, RunOptions};
use nbeam_supervisor::scenarios;

#[derive(Parser)]
struct Args {
    /// Loop rates in Hz.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1000,2000,5000,10000,20000"
    )]
    rates: Vec<f64>,
    /// Wait strategies: one name for plant, estimator and controller, or
    /// `PLANT/ESTIMATOR/CONTROLLER` (e.g. `hybrid/event/event`), optionally
    /// followed by the logger's (`/poll`, the default, or `/event`).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "event,hybrid,hybrid/event/event"
    )]
    strategies: Vec<String>,
    /// SCHED_FIFO priority of the three loop processes (1-99; needs
    /// CAP_SYS_NICE or root). Without it they run under the normal scheduler.
    #[arg(long)]
    fifo_priority: Option<u8>,
    /// Pre-wake margin of hybrid waits, µs (default: the pipeline's).
    #[arg(long)]
    prewake_us: Option<f64>,
    /// Spin budget of hybrid waits, µs (default: the pipeline's).
    #[arg(long)]
    spin_us: Option<f64>,
    /// Seconds per run.
    #[arg(long, default_value_t = 5.0)]
    duration: f64,
    /// Timer slack of the three loop processes, ns (the pipeline's default
    /// for real-time processes that sleep to a deadline).
    #[arg(long, default_value_t = nbeam_shared::config::DEFAULT_TIMER_SLACK_NS)]
    timer_slack_ns: u64,
    /// Hold a `/dev/cpu_dma_latency` request of this many µs in the three
    /// loop processes (0: idle vCPUs poll instead of halting; needs root).
    #[arg(long)]
    cpu_dma_latency_us: Option<u32>,
    /// The pipeline's real-time profile (SCHED_FIFO, the wake-up latency
    /// request, locked memory) for the loop processes and the floor thread
    /// alike; `auto` (the pipeline's default) is on as root.
    #[arg(long, value_enum, default_value_t = ProfileArg::Auto)]
    rt_profile: ProfileArg,
    /// Leave out the machine's floor: a bare thread of this process sleeping
    /// to the same schedule, with nothing else running, before each rate.
    #[arg(long)]
    no_floor: bool,
    /// Write the results here as JSON (its directory is created).
    #[arg(long, value_name = "PATH", alias = "json", default_value_os_t = default_out("loop_bench.json"))]
    out: PathBuf,
}

fn strategy(name: &str) -> anyhow::Result<WaitStrategy> {
    match name {
        "event" => Ok(WaitStrategy::Event),
        "hybrid" => Ok(WaitStrategy::Hybrid),
        "spin" => Ok(WaitStrategy::Spin),
        "poll" => Ok(WaitStrategy::Poll),
        other => {
            anyhow::bail!("--strategies: unknown strategy {other:?} (event, hybrid, spin, poll)")
        }
    }
}

/// The strategies of plant, estimator, controller and logger named by `spec`.
fn strategies(spec: &str) -> anyhow::Result<[WaitStrategy; 4]> {
    let parts: Vec<&str> = spec.split('/').collect();
    let poll = WaitStrategy::Poll;
    match parts.as_slice() {
        [one] => Ok([strategy(one)?, strategy(one)?, strategy(one)?, poll]),
        [p, e, c] => Ok([strategy(p)?, strategy(e)?, strategy(c)?, poll]),
        [p, e, c, l] => Ok([strategy(p)?, strategy(e)?, strategy(c)?, strategy(l)?]),
        _ => anyhow::bail!(
            "--strategies: {spec:?} is neither one strategy nor PLANT/ESTIMATOR/CONTROLLER[/LOGGER]"
        ),
    }
}

/// One line of the table: rate, wait, loop latency p50/p99/p99.9/max, tick
/// lateness p50/p99/max, misses, samples lost, cores.
fn print_row(c: [&str; 12]) {
    println!(
        "{:>7} {:>7} | {:>8} {:>8} {:>8} {:>9} | {:>8} {:>8} {:>9} | {:>7} {:>6} {:>6}",
        c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11]
    );
}

fn print_header() {
    print_row([
        "rate", "wait", "lat p50", "p99", "p99.9", "max", "late p50", "p99", "max", "misses",
        "lost", "cores",
    ]);
}

/// Measure the machine's floor at `rate`, print its row and return it.
fn floor_row(args: &Args, rate: f64) -> anyhow::Result<Value> {
    let Floor {
        lateness, misses, ..
    } = floor(args, rate)?;
    let late = json!(lateness);
    print_row([
        &rate.to_string(),
        "floor",
        "-",
        "-",
        "-",
        "-",
        &cell(&late["p50"], 1),
        &cell(&late["p99"], 1),
        &cell(&late["max"], 0),
        &misses.to_string(),
        "-",
        "-",
    ]);
    Ok(json!({
        "rate_hz": rate,
        "wait": "floor",
        "duration_s": args.duration,
        "tick_lateness_us": late,
        "ticks_later_than_a_period": misses,
    }))
}

/// `base` in real time at `rate` for `--duration`, with the wait strategies
/// of plant, estimator, controller and logger and the options of `args`.
fn scenario_at(
    base: &Scenario,
    args: &Args,
    rate: f64,
    [plant, estimator, controller, logger]: [WaitStrategy; 4],
) -> Scenario {
    let mut s = base.clone();
    s.timing.ts = 1.0 / rate;
    s.timing.duration = args.duration;
    s.pipeline.mode = ClockMode::Realtime;
    s.pipeline.rt_profile = args.rt_profile.profile();
    let cfg = |wait| ProcessConfig {
        wait: Some(wait),
        timer_slack_ns: Some(args.timer_slack_ns),
        fifo_priority: args.fifo_priority,
        prewake_us: args.prewake_us,
        spin_us: args.spin_us,
        cpu_dma_latency_us: args.cpu_dma_latency_us,
        ..ProcessConfig::default()
    };
    s.processes.plant = Some(cfg(plant));
    s.processes.estimator = Some(cfg(estimator));
    s.processes.controller = Some(cfg(controller));
    s.processes.logger = Some(ProcessConfig {
        wait: Some(logger),
        ..ProcessConfig::default()
    });
    s
}

/// Run the pipeline at `rate` with the strategies `name`, logging into
/// `run_dir`; print its row and return it.
fn pipeline_row(
    args: &Args,
    base: &Scenario,
    rate: f64,
    name: &str,
    run_dir: &Path,
) -> anyhow::Result<Value> {
    let s = scenario_at(base, args, rate, strategies(name)?);
    let options = RunOptions {
        mode: None,
        duration: None,
        out: run_dir.to_path_buf(),
        progress: false,
        live: None,
    };
    let outcome =
        pipeline::run(&s, &options).with_context(|| format!("pipeline at {rate} Hz, {name}"))?;
    let sum = &outcome.summary;
    let p = sum.pipeline.as_ref();
    let row = json!({
        "rate_hz": rate,
        "wait": name,
        "fifo_priority": args.fifo_priority,
        "rt_profile": args.rt_profile.profile().as_str(),
        "rt_profile_on": args.rt_profile.profile().enabled(),
        "prewake_us": args.prewake_us,
        "spin_us": args.spin_us,
        "duration_s": args.duration,
        "loop_latency_us": p.and_then(|p| p.loop_latency_us),
        "tick_lateness_us": p.and_then(|p| p.tick_lateness_us),
        "deadline_misses": p.and_then(|p| p.deadline_misses),
        "samples_lost": p.map(|p| p.samples_lost),
        "cpu_share_of_one_core": sum.cpu.as_ref().map(|c| c.share_of_one_core),
        "processes": sum.processes,
    });
    print_pipeline_row(rate, name, &row);
    Ok(row)
}

fn print_pipeline_row(rate: f64, name: &str, row: &Value) {
    let (lat, late) = (&row["loop_latency_us"], &row["tick_lateness_us"]);
    print_row([
        &rate.to_string(),
        name,
        &cell(&lat["p50"], 1),
        &cell(&lat["p99"], 1),
        &cell(&lat["p999"], 1),
        &cell(&lat["max"], 0),
        &cell(&late["p50"], 1),
        &cell(&late["p99"], 1),
        &cell(&late["max"], 0),
        &row["deadline_misses"].to_string(),
        &row["samples_lost"].to_string(),
        &cell(&row["cpu_share_of_one_core"], 2),
    ]);
}

fn run(args: &Args) -> anyhow::Result<()> {
    create_parent(&args.out)?;
    let base = scenarios::DEFAULT.load()?;
    let run_dir = std::env::temp_dir().join(format!("nbeam-loop-bench-{}", std::process::id()));
    let mut rows = Vec::new();
    print_header();
    for &rate in &args.rates {
        if !args.no_floor {
            rows.push(floor_row(args, rate)?);
        }
        for name in &args.strategies {
            rows.push(pipeline_row(args, &base, rate, name, &run_dir)?);
        }
    }
    let _ = std::fs::remove_dir_all(&run_dir);
    let result = json!({ "bench": "loop", "machine": machine(), "runs": rows });
    write_results(&args.out, &result)
}

/// One thread sleeps to the plant's schedule the way a hybrid plant does
/// (absolute sleep to `prewake` before the tick, then polls the clock), with
/// the same timer slack and wake-up latency request, and nothing else
/// running: its lateness is what the machine gives any process.
fn floor(args: &Args, rate: f64) -> anyhow::Result<Floor> {
    let ts_ns = (1e9 / rate).round() as u64;
    let prewake_ns = (args.prewake_us.unwrap_or(DEFAULT_PREWAKE_US) * 1e3) as u64;
    let steps = (args.duration * rate).round() as u64;
    let mut cfg = ProcessConfig {
        timer_slack_ns: Some(args.timer_slack_ns),
        cpu_dma_latency_us: args.cpu_dma_latency_us,
        fifo_priority: args.fifo_priority,
        ..ProcessConfig::default()
    };
    if args.rt_profile.profile().enabled() {
        // The plant's settings under the profile, which its loop would get.
        cfg.fifo_priority = cfg.fifo_priority.or(profile_priority(Role::Plant));
        cfg.cpu_dma_latency_us = cfg.cpu_dma_latency_us.or(Some(0));
        cfg.mlockall = true;
    }
    let policy = WaitPolicy {
        strategy: WaitStrategy::Hybrid,
        prewake_ns,
        spin_ns: 0,
    };
    floor::measure(ts_ns, steps, policy, Some(cfg))
}

fn main() -> ExitCode {
    if let Some(code) = nbeam_supervisor::node_dispatch::dispatch_from_env() {
        return code;
    }
    let args = Args::parse();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("loop_bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}
