//! The pipeline run's summary: the logger's metrics, the plant's timing,
//! every process's CPU and handling time, and how each ended.

use std::path::Path;

use anyhow::Context;
use serde_json::{json, Value};

use nbeam_plant::process::PlantReport;
use nbeam_shared::node::{report_path, ProcessReport};
use nbeam_shared::Scenario;

use super::launch::Role;
use super::watch::{Ending, Exit};

/// Everything a pipeline run reports.
#[derive(Debug, Clone)]
pub struct PipelineOutcome {
    pub summary: Value,
    pub ending: Ending,
    pub samples_lost: u64,
    pub all_clean: bool,
}

fn read_json(path: &Path) -> anyhow::Result<Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

fn read_process(path: &Path) -> Option<ProcessReport> {
    read_json(path)
        .ok()
        .and_then(|v| serde_json::from_value(v).ok())
}

#[allow(clippy::too_many_arguments)]
/// What the watcher saw.
pub struct Watched<'a> {
    pub ending: &'a Ending,
    pub exits: &'a [Exit],
    pub restarts: &'a [super::watch::Restart],
}

pub fn build(
    scenario: &Scenario,
    run_dir: &Path,
    prefix: &str,
    watched: Watched<'_>,
    wall_s: f64,
    cleaned_nodes: usize,
) -> PipelineOutcome {
    let Watched {
        ending,
        exits,
        restarts,
    } = watched;
    let logger = read_json(&report_path(run_dir, Role::Logger.as_str())).ok();
    let plant: Option<PlantReport> = read_json(&report_path(run_dir, Role::Plant.as_str()))
        .ok()
        .and_then(|v| serde_json::from_value(v).ok());

    let topics = logger.as_ref().map(|l| l["topics"].clone());
    let sum = |field: &str| -> u64 {
        topics
            .as_ref()
            .and_then(|t| t.as_object())
            .map(|o| o.values().map(|c| c[field].as_u64().unwrap_or(0)).sum())
            .unwrap_or(0)
    };
    let samples_lost = sum("lost");
    let duplicates = sum("duplicates");

    let mut processes = serde_json::Map::new();
    let mut cpu_total = 0.0;
    for role in [Role::Plant, Role::Estimator, Role::Controller, Role::Logger] {
        let exit = exits.iter().find(|e| e.role == role);
        let report = read_process(&report_path(run_dir, role.as_str()));
        if let Some(r) = &report {
            cpu_total += r.cpu_user_s + r.cpu_system_s;
        }
        processes.insert(
            role.as_str().to_string(),
            json!({
                "pid": exit.map(|e| e.pid),
                "exit": exit.map(Exit::describe),
                "clean": exit.is_some_and(Exit::clean),
                "report": report.is_some(),
                "ended_by": report.as_ref().map(|r| r.ended_by.clone()),
                "handled": report.as_ref().map(|r| r.handled),
                "handling_us": report.as_ref().map(|r| r.handling_us),
                "cpu_user_s": report.as_ref().map(|r| r.cpu_user_s),
                "cpu_system_s": report.as_ref().map(|r| r.cpu_system_s),
                "rejected": report.as_ref().map(|r| r.rejected),
                "counters": report.as_ref().map(|r| r.counters.clone()),
                "wait": report.as_ref().map(|r| r.wait.clone()),
                "realtime": report.as_ref().map(|r| r.realtime.clone()),
                "peak_rss_kib": report.as_ref().and_then(|r| r.peak_rss_kib),
            }),
        );
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    let all_clean = exits.len() == 4 && exits.iter().all(Exit::clean);

    let ending_json = match ending {
        Ending::Completed => json!({"kind": "completed"}),
        Ending::Interrupted => json!({"kind": "interrupted"}),
        Ending::ProcessFailed { role, how, tick } => {
            json!({"kind": "process_failed", "process": role.as_str(), "how": how, "tick": tick})
        }
    };
    let pct = |p: Option<&nbeam_shared::node::Percentiles>| {
        p.map(
            |p| json!({"p50": p.p50, "p99": p.p99, "p999": p.p999, "max": p.max, "count": p.count}),
        )
    };
    let summary = json!({
        "scenario": scenario.name,
        "mode": scenario.pipeline.mode.as_str(),
        "ts": scenario.timing.ts,
        "duration": scenario.timing.duration,
        "steps": logger.as_ref().map(|l| l["steps"].clone()),
        "metrics": logger.as_ref().map(|l| l["metrics"].clone()),
        "final": logger.as_ref().map(|l| l["final_state"].clone()),
        "trajectory_digest": logger.as_ref().map(|l| l["trajectory_digest"].clone()),
        "counters": {
            "plant_saturated": plant.as_ref().map(|p| p.saturated),
            "plant_non_finite_replaced": plant.as_ref().map(|p| p.non_finite_replaced),
        },
        "pipeline": {
            "samples_lost": samples_lost,
            "duplicates": duplicates,
            "incomplete_periods": logger.as_ref().map(|l| l["incomplete"].clone()),
            "log_complete_through": match &logger {
                Some(l) => l["complete_through"].clone(),
                None => json!(complete_through_on_disk(run_dir)),
            },
            "ticks": plant.as_ref().map(|p| p.ticks),
            "loop_s": plant.as_ref().map(|p| p.loop_s),
            "periods_per_second": plant.as_ref().and_then(|p| {
                (p.loop_s > 0.0).then(|| p.ticks as f64 / p.loop_s)
            }),
            "deadline_misses": plant.as_ref().map(|p| p.deadline_misses),
            "late_commands": plant.as_ref().map(|p| p.late_commands),
            "safe_command_periods": plant.as_ref().map(|p| p.safe_command_periods),
            "loop_latency_us": pct(plant.as_ref().map(|p| &p.loop_latency_us)),
            "tick_lateness_us": pct(plant.as_ref().map(|p| &p.tick_lateness_us)),
            "topics": topics,
        },
        "processes": processes,
        "cpu": {
            "total_s": cpu_total,
            "wall_s": wall_s,
            "share_of_one_core": cpu_total / wall_s.max(1e-9),
            "share_of_machine": cpu_total / wall_s.max(1e-9) / cores,
            "cores": cores,
        },
        "ending": ending_json,
        "run_dir": run_dir.display().to_string(),
        "prefix": prefix,
        "stale_nodes_cleaned": cleaned_nodes,
        "restarts": restarts,
    });
    PipelineOutcome {
        summary,
        ending: ending.clone(),
        samples_lost,
        all_clean,
    }
}

fn f(v: &Value, prec: usize) -> String {
    match v.as_f64() {
        Some(x) => format!("{x:.prec$}"),
        None => "–".to_string(),
    }
}

/// The summary as text for a terminal.
pub fn text(o: &PipelineOutcome) -> String {
    let s = &o.summary;
    let m = &s["metrics"];
    let p = &s["pipeline"];
    let mut out = String::new();
    let mut line = |t: String| {
        out.push_str(&t);
        out.push('\n');
    };
    line(format!(
        "scenario {} ({}): {} periods of Ts = {} s; run directory {}",
        s["scenario"].as_str().unwrap_or("?"),
        s["mode"].as_str().unwrap_or("?"),
        s["steps"],
        s["ts"],
        s["run_dir"].as_str().unwrap_or("?")
    ));
    match &o.ending {
        Ending::Completed => {}
        Ending::Interrupted => line("  ended early: interrupted".to_string()),
        Ending::ProcessFailed { role, how, tick } => line(format!(
            "  FAILED: the {} process {how} (near period {})",
            role.as_str(),
            tick.map_or("–".to_string(), |t| t.to_string())
        )),
    }
    line(format!(
        "  ‖u‖₂ {}  ‖u‖∞ {}  ‖u_c‖∞ {}  ‖e_y‖₂ {}  ‖e_y‖∞ {}  ‖e_x‖∞ {}  (grid Ts)",
        f(&m["u_l2"], 3),
        f(&m["u_inf"], 3),
        f(&m["uc_inf"], 3),
        f(&m["ey_l2"], 4),
        f(&m["ey_inf"], 4),
        f(&m["ex_inf"], 4)
    ));
    line(format!(
        "  t_s = {} s; {}",
        f(&m["settling_time"], 3),
        m["settling_definition"].as_str().unwrap_or("")
    ));
    line(format!(
        "  samples lost {}, duplicates {}, deadline misses {}, late commands {}, safe-command periods {}",
        p["samples_lost"], p["duplicates"], p["deadline_misses"], p["late_commands"], p["safe_command_periods"]
    ));
    for r in s["restarts"].as_array().into_iter().flatten() {
        line(format!(
            "  restarted {} (pid {} -> {}) at period {} after it {}",
            r["role"].as_str().unwrap_or("?"),
            r["old_pid"],
            r["new_pid"],
            r["tick"],
            r["how"].as_str().unwrap_or("?")
        ));
    }
    for (name, key) in [
        ("loop latency", "loop_latency_us"),
        ("tick lateness", "tick_lateness_us"),
    ] {
        let h = &p[key];
        if h["count"].as_u64().unwrap_or(0) > 0 {
            line(format!(
                "  {name:<14} µs: p50 {}  p99 {}  p99.9 {}  max {}",
                f(&h["p50"], 1),
                f(&h["p99"], 1),
                f(&h["p999"], 1),
                f(&h["max"], 1)
            ));
        }
    }
    if let Some(procs) = s["processes"].as_object() {
        for (role, r) in procs {
            let h = &r["handling_us"];
            line(format!(
                "  {role:<10} {:<28} cpu {} s user + {} s sys, handling p50 {} µs p99 {} µs, wait {}, peak RSS {} KiB",
                r["exit"].as_str().unwrap_or("?"),
                f(&r["cpu_user_s"], 3),
                f(&r["cpu_system_s"], 3),
                f(&h["p50"], 1),
                f(&h["p99"], 1),
                r["wait"].as_str().unwrap_or("?"),
                r["peak_rss_kib"]
            ));
        }
    }
    let c = &s["cpu"];
    line(format!(
        "  CPU: {} s over {} s wall = {} of one core, {} of the machine's {} cores",
        f(&c["total_s"], 3),
        f(&c["wall_s"], 3),
        f(&c["share_of_one_core"], 3),
        f(&c["share_of_machine"], 3),
        c["cores"]
    ));
    line(format!(
        "  trajectory digest {}",
        s["trajectory_digest"].as_str().unwrap_or("–")
    ));
    out
}

/// Without the logger's report (it died), the last period up to which every
/// CSV of the log holds every period from 0. Each file is written in order
/// and flushed on its own, so the shortest one decides; a last line cut short
/// by the crash (no newline) does not count.
fn complete_through_on_disk(run_dir: &Path) -> Option<u64> {
    ["trajectory", "measurement", "truth", "estimate", "command"]
        .iter()
        .filter_map(|name| std::fs::read_to_string(run_dir.join(format!("{name}.csv"))).ok())
        .map(|text| {
            let mut rows = 0u64;
            for line in text.split_inclusive('\n').skip(1) {
                let seq = line
                    .strip_suffix('\n')
                    .and_then(|l| l.split(',').next())
                    .and_then(|q| q.parse::<u64>().ok());
                if seq != Some(rows) {
                    break;
                }
                rows += 1;
            }
            rows
        })
        .min()
        .and_then(|rows| rows.checked_sub(1))
}
