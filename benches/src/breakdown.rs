//! Where one period's loop latency goes in the pipeline, from the stamps the
//! processes put on their samples (all CLOCK_MONOTONIC on one host): the
//! three segments between publications, and each stage's own handling from
//! its report; a segment minus the handling of the stage that ends it is
//! that hop's transport and wake-up.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;
use serde_json::{json, Value};

use nbeam_report::export::read_mcap;
use nbeam_report::RunSummary;
use nbeam_shared::node::{ns_histogram, Percentiles};

/// The segments, by what ends them.
pub const SEGMENTS: [&str; 3] = [
    "measurement sent -> estimate sent (hop 1, estimator wake-up, EKF step)",
    "estimate sent -> command sent (hop 2, controller wake-up, control step)",
    "command sent -> truth sent (hop 3, plant wake-up, one period's integration; commands in time)",
];

/// The breakdown of the run `summary` describes.
pub fn of_run(summary: &RunSummary) -> anyhow::Result<Value> {
    let run_dir = summary
        .run_dir
        .as_deref()
        .context("the summary names no run directory")?;
    let log = Path::new(run_dir).join("run.mcap");
    let c = read_mcap(&log).with_context(|| format!("reading {}", log.display()))?;
    let stamps = |v: &mut dyn Iterator<Item = (u64, u64)>| v.collect::<HashMap<u64, u64>>();
    let e = stamps(&mut c.estimates.iter().map(|s| (s.seq, s.stamp_ns)));
    let cmd = stamps(&mut c.commands.iter().map(|s| (s.seq, s.stamp_ns)));
    let t = stamps(&mut c.truths.iter().map(|s| (s.seq, s.stamp_ns)));
    let mut h = [ns_histogram(), ns_histogram(), ns_histogram()];
    for m in &c.measurements {
        let (Some(&e), Some(&c), Some(&t)) = (e.get(&m.seq), cmd.get(&m.seq), t.get(&m.seq)) else {
            continue;
        };
        for (h, d) in h.iter_mut().zip([
            e.wrapping_sub(m.stamp_ns),
            c.wrapping_sub(e),
            t.wrapping_sub(c),
        ]) {
            // Only a late command is stamped after its period's truth (the
            // plant held the last one); its hop 3 is not in the loop.
            if d < 1 << 62 {
                h.saturating_record(d);
            }
        }
    }
    let segments: Vec<Value> = SEGMENTS
        .iter()
        .zip(&h)
        .map(|(name, h)| json!({"segment": name, "us": Percentiles::of(h)}))
        .collect();
    let handling: serde_json::Map<String, Value> = summary
        .processes
        .iter()
        .flatten()
        .filter_map(|(role, p)| Some((role.clone(), json!(p.handling_us?))))
        .collect();
    Ok(json!({"segments": segments, "handling_us": handling}))
}

/// Print a breakdown as lines under the table.
pub fn print(b: &Value) {
    for s in b["segments"].as_array().into_iter().flatten() {
        let us = &s["us"];
        println!(
            "  {:<92} p50 {:>7.1}  p99 {:>7.1}  p99.9 {:>7.1} µs",
            s["segment"].as_str().unwrap_or(""),
            us["p50"].as_f64().unwrap_or(f64::NAN),
            us["p99"].as_f64().unwrap_or(f64::NAN),
            us["p999"].as_f64().unwrap_or(f64::NAN),
        );
    }
    if let Some(h) = b["handling_us"].as_object() {
        for (role, p) in h {
            println!(
                "  {:<92} p50 {:>7.1}  p99 {:>7.1}  p99.9 {:>7.1} µs",
                format!("{role} handling (input taken -> output sent)"),
                p["p50"].as_f64().unwrap_or(f64::NAN),
                p["p99"].as_f64().unwrap_or(f64::NAN),
                p["p999"].as_f64().unwrap_or(f64::NAN),
            );
        }
    }
}
