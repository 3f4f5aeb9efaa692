//! `supervisor table2`: the paper's four scenarios run in-process, beside
//! the paper's Table 2, with the settling time under several bands and, for
//! a noisy scenario, `‖e_y‖∞` over many noise seeds.

use std::fmt::Write;

use anyhow::Context;
use serde_json::{json, Value};

use nbeam_shared::Scenario;

use crate::inproc::{self, RunOutcome};
use crate::scenarios::{PaperRow, PAPER, TABLE2};
use crate::summary;

/// Settling bands shown beside the configured one.
pub const BANDS: [f64; 4] = [1e-2, 1e-3, 1e-4, 2e-5];

/// `‖e_y‖∞` of a noisy scenario over many noise seeds: one seed is one draw
/// of a random variable, so the paper's number is compared with the mean.
pub struct Ensemble {
    pub seeds: u64,
    pub ey_inf_mean: f64,
    pub ey_inf_std: f64,
    pub ey_inf_min: f64,
    pub ey_inf_max: f64,
}

/// One scenario of the table.
pub struct Row {
    pub paper: PaperRow,
    pub scenario: Scenario,
    pub outcome: RunOutcome,
    /// `t_s` under each of [`BANDS`].
    pub by_band: Vec<(f64, Option<f64>)>,
    pub ensemble: Option<Ensemble>,
}

fn noisy(scenario: &Scenario) -> bool {
    let noise = &scenario.plant.noise;
    !(noise.measurement_std == 0.0 && noise.process_std == [0.0; 2])
}

fn ensemble(scenario: &Scenario, seeds: u64) -> anyhow::Result<Option<Ensemble>> {
    if !noisy(scenario) {
        return Ok(None);
    }
    let mut values = Vec::with_capacity(seeds as usize);
    for seed in 1..=seeds {
        let mut s = scenario.clone();
        s.plant.noise.seed = seed;
        values.push(inproc::run(&s)?.metrics.ey_inf);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    Ok(Some(Ensemble {
        seeds,
        ey_inf_mean: mean,
        ey_inf_std: var.sqrt(),
        ey_inf_min: values.iter().copied().fold(f64::INFINITY, f64::min),
        ey_inf_max: values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    }))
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

/// Run every paper scenario, its bands and its ensemble.
pub fn compute(seeds: u64) -> anyhow::Result<Vec<Row>> {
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
                ensemble: ensemble(&scenario, seeds)?,
                scenario,
                outcome,
            })
        })
        .collect()
}

/// `{"rows": [...]}`: each row the run's summary with the paper's numbers,
/// the bands and the ensemble.
pub fn json(rows: &[Row]) -> Value {
    let rows: Vec<Value> = rows
        .iter()
        .map(|r| {
            let mut row = summary::run_json(&r.scenario, "inproc", &r.outcome);
            if let Some(e) = &r.ensemble {
                row["ensemble"] = json!({
                    "seeds": e.seeds,
                    "ey_inf_mean": e.ey_inf_mean,
                    "ey_inf_std": e.ey_inf_std,
                    "ey_inf_min": e.ey_inf_min,
                    "ey_inf_max": e.ey_inf_max,
                });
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
        if let Some(e) = &r.ensemble {
            let _ = writeln!(
                out,
                "\n{}: noisy, so ‖e_y‖∞ = {:.4} for seed {} is one draw; over seeds 1..={}: mean {:.4} ± {:.4} (min {:.4}, max {:.4}); paper {}",
                r.scenario.name,
                r.outcome.metrics.ey_inf,
                r.scenario.plant.noise.seed,
                e.seeds,
                e.ey_inf_mean,
                e.ey_inf_std,
                e.ey_inf_min,
                e.ey_inf_max,
                r.paper.ey_inf
            );
        }
    }
    out
}
