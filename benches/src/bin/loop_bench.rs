//! The real pipeline at given rates and wait strategies: loop latency and
//! tick lateness percentiles, deadline misses and CPU share.
//!
//! `loop_bench [--rates 1000,2000,5000,10000,20000] [--strategies event,hybrid,spin]
//!  [--duration 5] [--json FILE]`

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use serde_json::{json, Value};

use nbeam_benches::{cell, machine};
use nbeam_shared::config::{ClockMode, ProcessConfig, WaitStrategy};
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
    /// `PLANT/ESTIMATOR/CONTROLLER` (e.g. `hybrid/event/event`).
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
    /// Write the results here as JSON.
    #[arg(long, default_value = "loop_bench.json")]
    json: PathBuf,
}

fn strategy(name: &str) -> anyhow::Result<WaitStrategy> {
    match name {
        "event" => Ok(WaitStrategy::Event),
        "hybrid" => Ok(WaitStrategy::Hybrid),
        "spin" => Ok(WaitStrategy::Spin),
        other => anyhow::bail!("--strategies: unknown strategy {other:?} (event, hybrid, spin)"),
    }
}

/// The strategies of plant, estimator and controller named by `spec`.
fn strategies(spec: &str) -> anyhow::Result<[WaitStrategy; 3]> {
    let parts: Vec<&str> = spec.split('/').collect();
    match parts.as_slice() {
        [one] => Ok([strategy(one)?; 3]),
        [p, e, c] => Ok([strategy(p)?, strategy(e)?, strategy(c)?]),
        _ => anyhow::bail!(
            "--strategies: {spec:?} is neither one strategy nor PLANT/ESTIMATOR/CONTROLLER"
        ),
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    let base = scenarios::DEFAULT.load()?;
    let out = std::env::temp_dir().join(format!("nbeam-loop-bench-{}", std::process::id()));
    let mut rows = Vec::new();
    println!(
        "{:>7} {:>7} | {:>8} {:>8} {:>8} {:>9} | {:>8} {:>8} {:>9} | {:>7} {:>6} {:>6}",
        "rate",
        "wait",
        "lat p50",
        "p99",
        "p99.9",
        "max",
        "late p50",
        "p99",
        "max",
        "misses",
        "lost",
        "cores"
    );
    for &rate in &args.rates {
        for name in &args.strategies {
            let [plant, estimator, controller] = strategies(name)?;
            let mut s = base.clone();
            s.timing.ts = 1.0 / rate;
            s.timing.duration = args.duration;
            s.pipeline.mode = ClockMode::Realtime;
            let cfg = |wait| ProcessConfig {
                wait: Some(wait),
                timer_slack_ns: Some(args.timer_slack_ns),
                fifo_priority: args.fifo_priority,
                prewake_us: args.prewake_us,
                spin_us: args.spin_us,
                ..ProcessConfig::default()
            };
            s.processes.plant = Some(cfg(plant));
            s.processes.estimator = Some(cfg(estimator));
            s.processes.controller = Some(cfg(controller));
            let outcome = pipeline::run(
                &s,
                &RunOptions {
                    mode: None,
                    duration: None,
                    out: out.clone(),
                    progress: false,
                },
            )
            .with_context(|| format!("pipeline at {rate} Hz, {name}"))?;
            let sum = &outcome.summary;
            let p = &sum["pipeline"];
            let (lat, late) = (&p["loop_latency_us"], &p["tick_lateness_us"]);
            println!(
                "{:>7} {:>7} | {:>8} {:>8} {:>8} {:>9} | {:>8} {:>8} {:>9} | {:>7} {:>6} {:>6}",
                rate,
                name,
                cell(&lat["p50"], 1),
                cell(&lat["p99"], 1),
                cell(&lat["p999"], 1),
                cell(&lat["max"], 0),
                cell(&late["p50"], 1),
                cell(&late["p99"], 1),
                cell(&late["max"], 0),
                p["deadline_misses"],
                p["samples_lost"],
                cell(&sum["cpu"]["share_of_one_core"], 2),
            );
            rows.push(json!({
                "rate_hz": rate,
                "wait": name,
                "fifo_priority": args.fifo_priority,
                "prewake_us": args.prewake_us,
                "spin_us": args.spin_us,
                "duration_s": args.duration,
                "loop_latency_us": lat,
                "tick_lateness_us": late,
                "deadline_misses": p["deadline_misses"],
                "samples_lost": p["samples_lost"],
                "cpu_share_of_one_core": sum["cpu"]["share_of_one_core"],
                "processes": sum["processes"],
            }));
        }
    }
    let _ = std::fs::remove_dir_all(&out);
    let result: Value = json!({ "bench": "loop", "machine": machine(), "runs": rows });
    std::fs::write(&args.json, serde_json::to_string_pretty(&result)?)
        .with_context(|| format!("writing {}", args.json.display()))?;
    println!("results written to {}", args.json.display());
    Ok(())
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
