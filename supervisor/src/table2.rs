//! `supervisor table2`: the paper's four scenarios run in-process, beside
//! the paper's Table 2, with the settling time under several bands and, for
//! a noisy scenario, `‖e_y‖∞` over many noise seeds.

use std::fmt::Write;

use anyhow::Context;
use serde_json::{json, Value};

use nbeam_shared::Scenario;

use crate::inproc::{self, RunOutcome};
use crate::monte_carlo::{MonteCarlo, DEFAULT_SEEDS};
use crate::scenarios::{PaperRow, PAPER, TABLE2};
use crate::summary;

/// Settling bands shown beside the configured one.
pub const BANDS: [f64; 4] = [1e-2, 1e-3, 1e-4, 2e-5];

/// One scenario of the table.
pub struct Row {
    pub paper: PaperRow,
    pub scenario: Scenario,
    pub outcome: RunOutcome,
    /// `t_s` under each of [`BANDS`].
    pub by_band: Vec<(f64, Option<f64>)>,
    /// A noisy scenario's metrics over noise seeds.
    pub mc: Option<MonteCarlo>,
}

fn noisy(scenario: &Scenario) -> bool {
    let noise = &scenario.plant.noise;
    !(noise.measurement_std == 0.0 && noise.process_std == [0.0; 2])
}

/// The seeds of a scenario's Monte Carlo: the command line's, else the
/// scenario's `metrics.monte_carlo`, else [`DEFAULT_SEEDS`].
fn seeds_for(scenario: &Scenario, asked: Option<u64>) -> u64 {
    asked
        .or(scenario.metrics.monte_carlo)
        .unwrap_or(DEFAULT_SEEDS)
}

fn settling_by_band(scenario: &Scenario) -> anyhow::Result<Vec<(f64, Option<f64>)>> {
    BANDS
        .iter()
        .map(|&band| {
            let mut s = scenario.clone();
            s.metrics.settling_band = band;
            Ok((band, inproc::run(&s)?.metrics.settling_time))
        })
        .collect()
}

/// Run every paper scenario, its bands and, for a noisy one, its Monte
/// Carlo over `seeds` noise seeds (see [`seeds_for`]).
pub fn compute(seeds: Option<u64>) -> anyhow::Result<Vec<Row>> {
    PAPER
        .iter()
        .zip(TABLE2)
        .map(|(embedded, paper)| {
            let scenario = embedded.load()?;
            let outcome = inproc::run(&scenario)
                .with_context(|| format!("running scenario {}", scenario.name))?;
            Ok(Row {
                paper,
                by_band: settling_by_band(&scenario)?,
                mc: match noisy(&scenario) {
                    true => Some(MonteCarlo::run(&scenario, seeds_for(&scenario, seeds))?),
                    false => None,
                },
                scenario,
                outcome,
            })
        })
        .collect()
}

/// `{"rows": [...]}`: each row the run's summary with the paper's numbers,
/// the bands and, for a noisy row, `mc` (`mc.<metric>.{mean, sd, p5, p95,
/// n}`, with `mc_seeds`).
pub fn json(rows: &[Row]) -> Value {
    let rows: Vec<Value> = rows
        .iter()
        .map(|r| {
            let mut row = summary::run_json(&r.scenario, "inproc", &r.outcome);
            if let Some(mc) = &r.mc {
                row["mc"] = mc.json();
                row["mc_seeds"] = json!(mc.seeds);
            }
            row["paper"] = summary::paper_comparison(&r.paper, &r.outcome);
            row["settling_time_by_band"] = r
                .by_band
                .iter()
                .map(|(b, t)| json!({"band": b, "settling_time": t}))
                .collect();
            row
        })
        .collect();
    json!({ "rows": rows })
}

/// A noisy row's Monte Carlo: each metric's mean ± sd and [p5, p95].
fn mc_text(out: &mut String, r: &Row, mc: &MonteCarlo) {
    let _ = writeln!(
        out,
        "\n{}: noisy, so the row above is one draw (seed {}); over seeds 1..={} (paper ‖e_y‖∞ {}):",
        r.scenario.name, r.scenario.plant.noise.seed, mc.seeds, r.paper.ey_inf
    );
    let _ = writeln!(
        out,
        "{:<16}{:>12}{:>12}{:>12}{:>12}{:>6}",
        "metric", "mean", "sd", "p5", "p95", "n"
    );
    for (name, s) in &mc.metrics {
        let _ = writeln!(
            out,
            "{name:<16}{:>12.4}{:>12.4}{:>12.4}{:>12.4}{:>6}",
            s.mean, s.sd, s.p5, s.p95, s.n
        );
    }
}

fn fixed_or_dash(t: Option<f64>, f: impl Fn(f64) -> String) -> String {
    t.map_or("–".to_string(), f)
}

/// The table as text: the paper's norms, the bands, the ensembles.
pub fn text(rows: &[Row]) -> String {
    let pairs: Vec<_> = rows
        .iter()
        .map(|r| (r.paper, &r.scenario, &r.outcome))
        .collect();
    let mut out = summary::table2_text(&pairs);
    let definition = nbeam_logger::metrics::settling_definition(f64::NAN).replace("NaN", "band");
    let _ = write!(
        out,
        "\nt_s by settling band; t_s = {definition}\n{:<16}",
        "band"
    );
    for band in BANDS {
        let _ = write!(out, "{band:>10}");
    }
    let _ = writeln!(out, "{:>10}", "paper");
    for r in rows {
        let _ = write!(out, "{:<16}", r.scenario.name);
        for (_, t) in &r.by_band {
            let _ = write!(out, "{:>10}", fixed_or_dash(*t, |t| format!("{t:.3}")));
        }
        let paper = fixed_or_dash(r.paper.settling_time, |t| format!("{t}"));
        let _ = writeln!(out, "{paper:>10}");
    }
    for r in rows {
        if let Some(mc) = &r.mc {
            mc_text(&mut out, r, mc);
        }
    }
    out
}
