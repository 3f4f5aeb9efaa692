//! A pipeline run's summary as text for a terminal.

use serde::Serialize;

use nbeam_logger::metrics::Metrics;
use nbeam_shared::node::Percentiles;

use super::{CpuSummary, EndingSummary, PipelineStats, RunSummary};

/// A number to `prec` places; `–` where there is none or it is not finite
/// (the file holds `null` there).
fn fixed(v: Option<f64>, prec: usize) -> String {
    match v.filter(|x| x.is_finite()) {
        Some(x) => format!("{x:.prec$}"),
        None => "–".to_string(),
    }
}

/// A value as it stands in the JSON (`null` for none, `2.0` for a float).
fn as_json<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "?".to_string())
}

/// The summary as text for a terminal.
pub fn text(s: &RunSummary) -> String {
    let m = s.metrics.as_ref();
    let p = s.pipeline.as_ref();
    let mut lines = vec![format!(
        "scenario {} ({}): {} periods of Ts = {} s; run directory {}",
        s.scenario,
        s.mode,
        as_json(&s.steps),
        as_json(&s.ts),
        s.run_dir.as_deref().unwrap_or("?")
    )];
    lines.extend(ending_line(s.ending.as_ref()));
    lines.push(norms_line(m));
    lines.push(settling_line(m));
    lines.push(transport_line(p));
    lines.extend(s.restarts.iter().flatten().map(|r| {
        format!(
            "  restarted {} (pid {} -> {}) at period {} after it {}",
            r.role,
            r.old_pid,
            r.new_pid,
            as_json(&r.tick),
            r.how
        )
    }));
    for (name, h) in [
        ("loop latency", p.and_then(|p| p.loop_latency_us.as_ref())),
        ("tick lateness", p.and_then(|p| p.tick_lateness_us.as_ref())),
    ] {
        lines.extend(h.filter(|h| h.count > 0).map(|h| {
            format!(
                "  {name:<14} µs: p50 {}  p99 {}  p99.9 {}  max {}",
                fixed(Some(h.p50), 1),
                fixed(Some(h.p99), 1),
                fixed(Some(h.p999), 1),
                fixed(Some(h.max), 1)
            )
        }));
    }
    lines.extend(s.link.as_ref().map(link_line));
    lines.extend(process_lines(s));
    lines.push(cpu_line(s.cpu.as_ref()));
    lines.push(format!(
        "  trajectory digest {}",
        s.trajectory_digest.as_deref().unwrap_or("–")
    ));
    lines.iter().map(|l| format!("{l}\n")).collect()
}

/// Across hosts: what the link lost, the rig's round trip and the link's
/// share of it.
fn link_line(l: &nbeam_shared::link_report::LinkSummary) -> String {
    let rig = l.sides.iter().find(|s| s.side == "rig");
    let p50 = |h: Option<&nbeam_shared::node::Percentiles>| fixed(h.map(|h| h.p50), 1);
    let rejected: u64 = l
        .sides
        .iter()
        .flat_map(|s| &s.topics)
        .map(|t| t.rejected.total())
        .sum();
    format!(
        "  link           lost {}, rejected {rejected}; round trip p50 {} µs, the link's share p50 {} µs",
        l.total_lost(),
        p50(rig.and_then(|r| r.round_trip_us.as_ref())),
        p50(rig.and_then(|r| r.link_us.as_ref())),
    )
}

fn ending_line(ending: Option<&EndingSummary>) -> Option<String> {
    match ending? {
        EndingSummary::Completed => None,
        EndingSummary::Interrupted => Some("  ended early: interrupted".to_string()),
        EndingSummary::ProcessFailed { process, how, tick } => Some(format!(
            "  FAILED: the {process} process {how} (near period {})",
            tick.map_or("–".to_string(), |t| t.to_string())
        )),
    }
}

fn norms_line(m: Option<&Metrics>) -> String {
    let [u_l2, u_inf, uc_inf, ey_l2, ey_inf] = m.map_or([None; 5], |m| {
        [m.u_l2, m.u_inf, m.uc_inf, m.ey_l2, m.ey_inf].map(Some)
    });
    format!(
        "  ‖u‖₂ {}  ‖u‖∞ {}  ‖u_c‖∞ {}  ‖e_y‖₂ {}  ‖e_y‖∞ {}  ‖e_x‖∞ {}  (grid Ts)",
        fixed(u_l2, 3),
        fixed(u_inf, 3),
        fixed(uc_inf, 3),
        fixed(ey_l2, 4),
        fixed(ey_inf, 4),
        fixed(m.and_then(|m| m.ex_inf), 4)
    )
}

/// `t_s`, and when there is none, why: the band it never stays within.
pub fn settling_line(m: Option<&Metrics>) -> String {
    let Some(m) = m else {
        return "  t_s = – s; ".to_string();
    };
    let why = match m.settling_time.filter(|t| t.is_finite()) {
        Some(_) => String::new(),
        None => format!(
            " (|x1| never stays within the band {} before the end)",
            m.settling_band
        ),
    };
    format!(
        "  t_s = {} s{why}; {}",
        fixed(m.settling_time, 3),
        m.settling_definition
    )
}

fn transport_line(p: Option<&PipelineStats>) -> String {
    let counts = p.map_or([None; 5], |p| {
        [
            Some(p.samples_lost),
            Some(p.duplicates),
            p.deadline_misses,
            p.late_commands,
            p.safe_command_periods,
        ]
    });
    let [lost, duplicates, misses, late, safe] = counts.map(|c| as_json(&c));
    format!(
        "  samples lost {lost}, duplicates {duplicates}, deadline misses {misses}, late commands {late}, safe-command periods {safe}"
    )
}

fn process_lines(s: &RunSummary) -> Vec<String> {
    let pct = |h: Option<&Percentiles>, f: fn(&Percentiles) -> f64| fixed(h.map(f), 1);
    s.processes
        .iter()
        .flatten()
        .map(|(role, r)| {
            let h = r.handling_us.as_ref();
            format!(
                "  {role:<10} {:<28} cpu {} s user + {} s sys, handling p50 {} µs p99 {} µs, wait {}, peak RSS {} KiB",
                r.exit.as_deref().unwrap_or("?"),
                fixed(r.cpu_user_s, 3),
                fixed(r.cpu_system_s, 3),
                pct(h, |h| h.p50),
                pct(h, |h| h.p99),
                r.wait.as_deref().unwrap_or("?"),
                as_json(&r.peak_rss_kib)
            )
        })
        .collect()
}

fn cpu_line(c: Option<&CpuSummary>) -> String {
    let [total, wall, one_core, machine] = c.map_or([None; 4], |c| {
        [c.total_s, c.wall_s, c.share_of_one_core, c.share_of_machine].map(Some)
    });
    format!(
        "  CPU: {} s over {} s wall = {} of one core, {} of the machine's {} cores",
        fixed(total, 3),
        fixed(wall, 3),
        fixed(one_core, 3),
        fixed(machine, 3),
        as_json(&c.map(|c| c.cores))
    )
}
