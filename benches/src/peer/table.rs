//! What a row of `peer_bench` measured, as a line of its table and as
//! JSON, and the ratios of ours to the others.

use serde_json::{json, Value};

use nbeam_shared::node::Percentiles;

use super::SYSTEMS;
use crate::cell;

/// One row's measurement.
pub struct Measured {
    pub periods: u64,
    pub latency: Option<Percentiles>,
    /// The kernel's systems: every command, late ones included.
    pub command_latency: Option<Percentiles>,
    pub lateness: Percentiles,
    pub misses: u64,
    /// The loop processes' CPU over the loop, in cores.
    pub cores: f64,
    /// Every process the row started (a framework's daemon too), start-up
    /// included, over the row's wall time.
    pub cores_all: Option<f64>,
    pub rejected: u64,
    pub connect_s: Option<f64>,
    /// `nbeam` only: periods the plant's watchdog applied the safe command.
    pub safe_command_periods: Option<u64>,
    /// `nbeam` only: where one period's latency goes.
    pub breakdown: Option<Value>,
}

pub fn percentiles(p: Option<Percentiles>) -> Value {
    p.map_or(
        Value::Null,
        |p| json!({"count": p.count, "p50": p.p50, "p99": p.p99, "p999": p.p999, "max": p.max}),
    )
}

/// The table's line.
pub fn print_row(c: [&str; 12]) {
    println!(
        "{:>6} {:>9} {:>2} | {:>8} {:>8} {:>8} {:>8} | {:>8} | {:>8} {:>7} | {:>7} {:>5}",
        c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11]
    );
}

/// How a system's processes wait: every plant starts its tick with the
/// plant role's hybrid wait; what differs is how inputs are awaited.
pub fn wait_of(system: &str) -> &'static str {
    match system {
        "nbeam" | "iceoryx2" => "the pipeline's: hybrid (sleep to 60 µs before the input is due, poll up to 250 µs, then block on the event); a polling logger beside nbeam",
        "floor" => "hybrid tick, no inputs",
        _ => "hybrid tick; inputs by a blocking receive with a deadline",
    }
}

/// A row's JSON: what `m` measured, and `settings` (what the whole run
/// shares: duration, profile, hogs).
pub fn row_json(settings: &Value, system: &str, rate: f64, round: u32, m: &Measured) -> Value {
    let mut row = json!({
        "system": system,
        "rate": rate,
        "round": round,
        "wait": wait_of(system),
        "periods": m.periods,
        "loop_latency_us": percentiles(m.latency),
        "command_latency_us": percentiles(m.command_latency),
        "tick_lateness_us": percentiles(Some(m.lateness)),
        "deadline_misses": m.misses,
        "cores": m.cores,
        "cores_all": m.cores_all,
        "rejected_or_lost": m.rejected,
        "connect_s": m.connect_s,
        "safe_command_periods": m.safe_command_periods,
        "breakdown": m.breakdown,
    });
    if let (Some(row), Some(settings)) = (row.as_object_mut(), settings.as_object()) {
        row.extend(settings.clone());
    }
    row
}

pub fn print_measured(system: &str, rate: f64, round: u32, m: &Measured) {
    let l = percentiles(m.latency);
    let late = percentiles(Some(m.lateness));
    print_row([
        &rate.to_string(),
        system,
        &round.to_string(),
        &cell(&l["p50"], 1),
        &cell(&l["p99"], 1),
        &cell(&l["p999"], 1),
        &cell(&l["max"], 0),
        &cell(&percentiles(m.command_latency)["p50"], 1),
        &cell(&late["p99"], 1),
        &cell(&late["max"], 0),
        &m.misses.to_string(),
        &format!("{:.2}", m.cores),
    ]);
}

/// The median over rounds of `field.key` of `system`'s rows at `rate`.
fn median(rows: &[Value], system: &str, rate: f64, field: &str, key: &str) -> Option<f64> {
    let mut v: Vec<f64> = rows
        .iter()
        .filter(|r| r["system"] == system && r["rate"].as_f64() == Some(rate))
        .filter_map(|r| r[field][key].as_f64())
        .collect();
    v.sort_by(f64::total_cmp);
    (!v.is_empty()).then(|| v[v.len() / 2])
}

/// Whether `system` kept `rate`: most of its commands on time in every
/// round that measured it. A loop that did not has no on-time latency
/// worth a ratio.
fn kept_rate(rows: &[Value], system: &str, rate: f64) -> bool {
    let measured: Vec<&Value> = rows
        .iter()
        .filter(|r| r["system"] == system && r["rate"].as_f64() == Some(rate))
        .filter(|r| r["error"].is_null())
        .collect();
    !measured.is_empty()
        && measured.iter().all(|r| {
            let on_time = r["loop_latency_us"]["count"].as_u64().unwrap_or(0);
            on_time * 2 > r["periods"].as_u64().unwrap_or(0)
        })
}

/// Whether `system` has a row at `rate` that did not fail.
fn measured(rows: &[Value], system: &str, rate: f64) -> bool {
    rows.iter()
        .any(|r| r["system"] == system && r["rate"].as_f64() == Some(rate) && r["error"].is_null())
}

/// Ours over each other system, per rate, on the medians over rounds.
pub fn ratios(rows: &[Value], rates: &[f64]) -> Vec<Value> {
    let mut out = Vec::new();
    for &rate in rates {
        for other in SYSTEMS.iter().filter(|s| !matches!(**s, "nbeam" | "floor")) {
            // No ratio where either side was not measured at this rate.
            if ["nbeam", other].iter().any(|s| !measured(rows, s, rate)) {
                continue;
            }
            let r = |key: &str| {
                let ours = median(rows, "nbeam", rate, "loop_latency_us", key)?;
                let theirs = median(rows, other, rate, "loop_latency_us", key)?;
                Some(ours / theirs)
            };
            if let Some(late) = ["nbeam", other]
                .into_iter()
                .find(|s| !kept_rate(rows, s, rate))
            {
                println!("{rate:>6} ours/{other:<9} – ({late} had most commands late: no on-time latency to compare)");
                out.push(json!({"rate": rate, "system": other, "p50": null, "p99": null, "kept_rate": false}));
                continue;
            }
            if let (Some(p50), Some(p99)) = (r("p50"), r("p99")) {
                println!("{rate:>6} ours/{other:<9} p50 {p50:.2}  p99 {p99:.2}");
                out.push(json!({"rate": rate, "system": other, "p50": p50, "p99": p99, "kept_rate": true}));
            }
        }
    }
    out
}
