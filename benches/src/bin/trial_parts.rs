//! Where an in-process trial's time goes: each part of a 10 s trial of every
//! paper scenario timed alone, over the trial's own trajectory.
//!
//! `trial_parts [--repeat 21] [--out PATH]` prints a markdown table and writes
//! its JSON to `target/bench/trial_parts.json` unless `--out` says where.
//!
//! Each part runs as the chain it is in the loop (the plant from its state,
//! the estimator and the controller from theirs, the metrics and the digest
//! accumulating), fed the inputs the whole trial gave it, and the plant's
//! chain is checked to reproduce the trial's states bit for bit. In the loop
//! the CPU overlaps independent chains (the disturbance and the digest do not
//! wait for the state), so the parts add up to more than the whole trial.
//! Repetitions interleave the parts, and the median is reported. The last
//! column is a whole trial run [`LANES`] at a time side by side, per trial.

use std::hint::black_box;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context};
use clap::Parser;
use serde_json::{json, Value};

use nbeam_benches::output::{default_out, write_results};
use nbeam_benches::{cell, machine};
use nbeam_controller::Controller;
use nbeam_estimator::Estimator;
use nbeam_logger::{MetricsAccumulator, MetricsSpec};
use nbeam_plant::disturbance::Grid;
use nbeam_plant::dynamics::integrate_period;
use nbeam_plant::lanes::LANES;
use nbeam_plant::noise::Noise;
use nbeam_plant::Disturbance;
use nbeam_shared::record::{EstimateOut, MeasurementIn, StepRecord};
use nbeam_shared::{Coefficients, Scenario, TrajectoryDigest};
use nbeam_supervisor::inproc::{self, lanes};
use nbeam_supervisor::scenarios::PAPER;

#[derive(Parser)]
struct Args {
    /// Timed repetitions of each part (the median is reported).
    #[arg(long, default_value_t = 21)]
    repeat: usize,
    /// Where to write the JSON (default: target/bench/trial_parts.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run only this part of only this scenario, `--repeat` times, and
    /// print its median (for a profiler), e.g. `--only tsmc:controller`.
    #[arg(long, value_name = "SCENARIO:PART")]
    only: Option<String>,
}

/// A trial's trajectory and what each part was fed.
struct Trajectory {
    scenario: Scenario,
    coefficients: Coefficients,
    records: Vec<StepRecord>,
    measurements: Vec<MeasurementIn>,
    estimates: Vec<EstimateOut>,
    /// The process noise added after each period's integration.
    process_noise: Vec<[f64; 2]>,
}

impl Trajectory {
    fn record(scenario: Scenario) -> anyhow::Result<Trajectory> {
        let coefficients = scenario.model.coefficients();
        let (_, records) = inproc::run_recorded(&scenario)?;
        let measurements = measurements_of(&records);
        let estimates = records
            .iter()
            .map(|r| EstimateOut {
                seq: r.seq,
                x_hat: r.x_hat,
                k1_hat: r.k1_hat,
                p_diag: [0.0; 3],
            })
            .collect();
        let process_noise = process_noise_of(&scenario, records.len());
        Ok(Trajectory {
            scenario,
            coefficients,
            records,
            measurements,
            estimates,
            process_noise,
        })
    }

    fn periods(&self) -> usize {
        self.records.len()
    }
}

/// The measurements the estimator saw: `x_measured` carries the noisy `y`
/// and the true `x2`, `u_applied_prev` the previous period's applied input.
fn measurements_of(records: &[StepRecord]) -> Vec<MeasurementIn> {
    let mut u_prev = 0.0;
    records
        .iter()
        .map(|r| {
            let m = MeasurementIn {
                seq: r.seq,
                t: r.t,
                y: r.y,
                x_measured: [r.y, r.x[1]],
                u_applied_prev: u_prev,
            };
            u_prev = r.u;
            m
        })
        .collect()
}

/// The plant's process noise, drawn in the plant's order (the measurement
/// noise of a period, then its process noise).
fn process_noise_of(scenario: &Scenario, periods: usize) -> Vec<[f64; 2]> {
    let mut noise = Noise::new(&scenario.plant.noise);
    (0..periods)
        .map(|_| {
            noise.measurement();
            noise.process()
        })
        .collect()
}

/// One part: runs over the whole trajectory and returns something to keep.
type Part = fn(&Trajectory) -> f64;

const PARTS: [(&str, Part); 7] = [
    ("disturbance", disturbance),
    ("plant substeps", plant_substeps),
    ("noise", noise),
    ("estimator", estimator),
    ("controller", controller),
    ("metrics", metrics),
    ("digest", digest),
];

fn grid(tr: &Trajectory) -> Grid {
    Grid::of_run(&tr.scenario)
}

/// `d(t)` evaluated directly where the integrator samples it.
fn disturbance(tr: &Trajectory) -> f64 {
    let p = &tr.scenario.plant;
    let d = Disturbance::new(&p.disturbance);
    let mut buf = vec![0.0; grid(tr).per_period()];
    let mut acc = 0.0;
    for r in &tr.records {
        d.fill_period(r.t, tr.scenario.timing.ts, p.substeps, &mut buf);
        acc += black_box(&buf)[0];
    }
    acc
}

/// The RK4 substeps of every period, `d` read from the table as the plant
/// does; the states must come out as the trial's.
fn plant_substeps(tr: &Trajectory) -> f64 {
    let p = &tr.scenario.plant;
    let d = Disturbance::tabulated(&p.disturbance, grid(tr));
    let mut buf = vec![0.0; grid(tr).per_period()];
    let mut x = p.x0;
    for (k, (r, w)) in tr.records.iter().zip(&tr.process_noise).enumerate() {
        assert_eq!(x.map(f64::to_bits), r.x.map(f64::to_bits), "period {k}");
        let dk = match d.table_period(k as u64) {
            Some(v) => v,
            None => {
                d.fill_period(r.t, tr.scenario.timing.ts, p.substeps, &mut buf);
                &buf
            }
        };
        let next = integrate_period(
            &tr.coefficients,
            x,
            tr.scenario.timing.ts,
            p.substeps,
            r.u,
            dk,
        );
        x = [next[0] + w[0], next[1] + w[1]];
    }
    x[0]
}

fn noise(tr: &Trajectory) -> f64 {
    let mut n = Noise::new(&tr.scenario.plant.noise);
    let mut acc = 0.0;
    for _ in 0..tr.periods() {
        acc += n.measurement();
        acc += n.process()[1];
    }
    acc
}

fn estimator(tr: &Trajectory) -> f64 {
    let mut e = Estimator::from_scenario(&tr.scenario, tr.coefficients).expect("estimator");
    tr.measurements.iter().map(|m| e.step(m).x_hat[0]).sum()
}

fn controller(tr: &Trajectory) -> f64 {
    let mut c = Controller::from_scenario(&tr.scenario, tr.coefficients).expect("controller");
    tr.estimates.iter().map(|e| c.step(e).u).sum()
}

/// The metrics accumulator without the digest.
fn metrics(tr: &Trajectory) -> f64 {
    let spec = MetricsSpec::for_scenario(&tr.scenario, Some(tr.coefficients.k1));
    let mut m = MetricsAccumulator::new(spec);
    for r in &tr.records {
        black_box(&mut m).push_except_digest(r);
    }
    m.samples() as f64
}

fn digest(tr: &Trajectory) -> f64 {
    let mut d = TrajectoryDigest::default();
    for r in &tr.records {
        black_box(&mut d).push(r);
    }
    d.hex().len() as f64
}

fn whole_trial(tr: &Trajectory) -> f64 {
    inproc::run(&tr.scenario).map_or(f64::NAN, |o| o.steps as f64)
}

/// [`LANES`] trials side by side; the time is per trial.
fn trial_in_lanes(tr: &Trajectory) -> f64 {
    let scenarios: [Scenario; LANES] = std::array::from_fn(|_| tr.scenario.clone());
    lanes::run(&scenarios).map_or(f64::NAN, |o| o[0].steps as f64)
}

fn seconds(part: Part, tr: &Trajectory) -> f64 {
    let start = Instant::now();
    black_box(part(black_box(tr)));
    start.elapsed().as_secs_f64()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// How many trials one call of `part` runs.
fn per_trial(part: &str) -> f64 {
    if part == "trial in lanes" {
        LANES as f64
    } else {
        1.0
    }
}

fn all_parts() -> Vec<(&'static str, Part)> {
    let mut all: Vec<(&'static str, Part)> = PARTS.to_vec();
    all.push(("whole trial", whole_trial));
    all.push(("trial in lanes", trial_in_lanes));
    all
}

/// Median seconds of each part and of the whole trial, interleaved.
fn time_parts(tr: &Trajectory, repeat: usize) -> Vec<(&'static str, f64)> {
    let all = all_parts();
    let mut samples = vec![Vec::with_capacity(repeat); all.len()];
    for _ in 0..repeat {
        for (i, (name, part)) in all.iter().enumerate() {
            samples[i].push(seconds(*part, tr) / per_trial(name));
        }
    }
    all.iter()
        .zip(samples)
        .map(|((name, _), s)| (*name, median(s)))
        .collect()
}

fn check_estimator_replay(tr: &Trajectory) -> anyhow::Result<()> {
    let mut e = Estimator::from_scenario(&tr.scenario, tr.coefficients)?;
    for (m, r) in tr.measurements.iter().zip(&tr.records) {
        let est = e.step(m);
        if est.x_hat.map(f64::to_bits) != r.x_hat.map(f64::to_bits) {
            bail!(
                "{}: the estimator's replay left the trajectory at period {}",
                tr.scenario.name,
                r.seq
            );
        }
    }
    Ok(())
}

fn scenario_row(tr: &Trajectory, repeat: usize) -> Value {
    let n = tr.periods() as f64;
    let timed = time_parts(tr, repeat);
    let parts: serde_json::Map<String, Value> = timed
        .iter()
        .map(|(name, s)| {
            (
                name.to_string(),
                json!({"ns_per_period": s * 1e9 / n, "ms_per_trial": s * 1e3}),
            )
        })
        .collect();
    json!({"scenario": tr.scenario.name, "periods": tr.periods(), "parts": parts})
}

fn print_table(rows: &[Value]) {
    let names: Vec<&str> = PARTS
        .iter()
        .map(|(n, _)| *n)
        .chain(["whole trial", "trial in lanes"])
        .collect();
    println!("| ns per period | {} |", names.join(" | "));
    println!("|---|{}", "---:|".repeat(names.len()));
    for r in rows {
        let cells: Vec<String> = names
            .iter()
            .map(|n| cell(&r["parts"][n]["ns_per_period"], 0))
            .collect();
        println!(
            "| {} | {} |",
            r["scenario"].as_str().unwrap_or("?"),
            cells.join(" | ")
        );
    }
}

fn run_only(which: &str, repeat: usize) -> anyhow::Result<()> {
    let (scenario, part) = which
        .split_once(':')
        .context("--only takes SCENARIO:PART, e.g. tsmc:controller")?;
    let e = PAPER
        .iter()
        .find(|e| e.name == scenario)
        .with_context(|| format!("--only: no paper scenario {scenario:?}"))?;
    let (_, f) = all_parts()
        .into_iter()
        .find(|(n, _)| *n == part)
        .with_context(|| format!("--only: no part {part:?}"))?;
    let tr = Trajectory::record(e.load()?)?;
    let s = median(
        (0..repeat)
            .map(|_| seconds(f, &tr) / per_trial(part))
            .collect(),
    );
    println!(
        "{scenario}:{part}: {:.0} ns per period",
        s * 1e9 / tr.periods() as f64
    );
    Ok(())
}

fn run(args: &Args) -> anyhow::Result<()> {
    if args.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    if let Some(which) = &args.only {
        return run_only(which, args.repeat);
    }
    let mut rows = Vec::new();
    for e in &PAPER {
        let tr = Trajectory::record(e.load().with_context(|| format!("embedded {}", e.file))?)?;
        check_estimator_replay(&tr)?;
        eprintln!(
            "timing {} ({} periods, {} repetitions)",
            e.name,
            tr.periods(),
            args.repeat
        );
        rows.push(scenario_row(&tr, args.repeat));
    }
    print_table(&rows);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_out("trial_parts.json"));
    write_results(
        &out,
        &json!({"machine": machine(), "repeat": args.repeat, "scenarios": rows}),
    )?;
    Ok(())
}

fn main() -> ExitCode {
    match run(&Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("trial_parts: {e:#}");
            ExitCode::FAILURE
        }
    }
}
