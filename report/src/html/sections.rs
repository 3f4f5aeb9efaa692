//! The tables of the page: the run, its metrics, the pipeline, the processes.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use nbeam_logger::metrics::Metrics;
use nbeam_shared::node::Percentiles;
use nbeam_shared::Scenario;

use super::cell::Cell;
use super::{esc, table};
use crate::summary::{CpuSummary, EndingSummary, PipelineStats, ProcessSummary, RunSummary};

fn ending(e: Option<&EndingSummary>) -> String {
    match e {
        Some(EndingSummary::ProcessFailed { process, how, .. }) => {
            format!("the {process} process failed: {how}")
        }
        Some(EndingSummary::Completed) => "completed".to_string(),
        Some(EndingSummary::Interrupted) => "interrupted".to_string(),
        None => "–".to_string(),
    }
}

/// What ran, how it ended, where it is.
pub fn run(out: &mut String, scenario: &Scenario, s: Option<&RunSummary>, dir: &Path) {
    out.push_str("<h2>Run</h2>\n");
    table(
        out,
        &[
            ("scenario", scenario.name.clone(), ""),
            ("mode", scenario.pipeline.mode.as_str().to_string(), ""),
            (
                "controller",
                scenario.controller.kind.as_str().to_string(),
                "",
            ),
            ("Ts", format!("{}", scenario.timing.ts), "control period"),
            ("duration", format!("{}", scenario.timing.duration), ""),
            ("periods logged", s.and_then(|s| s.steps).cell(0), ""),
            ("ending", ending(s.and_then(|s| s.ending.as_ref())), ""),
            ("run directory", dir.display().to_string(), ""),
            (
                "service prefix",
                s.and_then(|s| s.prefix.clone()).cell(0),
                "",
            ),
            (
                "trajectory digest",
                s.and_then(|s| s.trajectory_digest.clone()).cell(0),
                "equal digests mean bit-identical runs",
            ),
        ],
    );
}

/// Table 2's norms, `t_s` and Lemma 1.
pub fn metrics(out: &mut String, scenario: &Scenario, m: &Metrics) {
    out.push_str("<h2>Metrics (Table 2)</h2>\n");
    let grid = format!("over the sample grid Ts = {}", scenario.timing.ts);
    let s2 = m.lemma1.s2.as_ref();
    let rms = format!(
        "{} / {} / {}",
        m.u_rms.cell(4),
        m.uc_rms.cell(4),
        m.ey_rms.cell(5)
    );
    let rows = [
        ("‖u‖₂", m.u_l2.cell(3), grid.as_str()),
        ("‖u‖∞", m.u_inf.cell(3), "applied input"),
        ("‖u_c‖∞", m.uc_inf.cell(3), "requested input"),
        ("‖e_y‖₂", m.ey_l2.cell(4), grid.as_str()),
        ("‖e_y‖∞", m.ey_inf.cell(4), "e_y = x1 (y_d = 0)"),
        ("‖e_x‖₂", m.ex_l2.cell(4), "EKF runs: e_x = x1 − x̂1"),
        ("‖e_x‖∞", m.ex_inf.cell(4), ""),
        ("RMS u / u_c / e_y", rms, "grid-independent"),
        (
            "t_s",
            m.settling_time.cell(3),
            m.settling_definition.as_str(),
        ),
        (
            "Lemma 1 bound for s2",
            m.prescribed_time_bound.cell(3),
            "prescribed reaching time from s2(0)",
        ),
        (
            "s2 within the sliding band from",
            s2.and_then(|c| c.reached_at).cell(3),
            if s2.is_some_and(|c| c.respected) {
                "respects the bound"
            } else {
                ""
            },
        ),
        ("K̂1 within 5 % of K1 from", m.k1_within_5pct_at.cell(4), ""),
    ];
    table(out, &rows);
}

/// p50 / p99 / p99.9 / max, or `–` without samples.
fn percentiles(h: Option<&Percentiles>) -> String {
    match h.filter(|h| h.count > 0) {
        Some(h) => format!(
            "{} / {} / {} / {}",
            h.p50.cell(1),
            h.p99.cell(1),
            h.p999.cell(1),
            h.max.cell(1)
        ),
        None => "–".to_string(),
    }
}

/// The transport, the plant's clock and the CPU.
pub fn pipeline(out: &mut String, p: &PipelineStats, cpu: Option<&CpuSummary>) {
    out.push_str("<h2>Pipeline</h2>\n");
    let cpu_text = format!(
        "{} s over {} s wall = {} of one core",
        cpu.map(|c| c.total_s).cell(3),
        cpu.map(|c| c.wall_s).cell(3),
        cpu.map(|c| c.share_of_one_core).cell(3)
    );
    table(
        out,
        &[
            (
                "samples lost / duplicated",
                format!("{} / {}", p.samples_lost.cell(0), p.duplicates.cell(0)),
                "",
            ),
            ("incomplete periods", p.incomplete_periods.cell(0), ""),
            ("ticks", p.ticks.cell(0), ""),
            ("deadline misses", p.deadline_misses.cell(0), ""),
            ("late commands", p.late_commands.cell(0), ""),
            ("safe-command periods", p.safe_command_periods.cell(0), ""),
            (
                "loop latency, µs",
                percentiles(p.loop_latency_us.as_ref()),
                "p50 / p99 / p99.9 / max, measured by the plant",
            ),
            (
                "tick lateness, µs",
                percentiles(p.tick_lateness_us.as_ref()),
                "p50 / p99 / p99.9 / max",
            ),
            ("CPU", cpu_text, "the four processes"),
        ],
    );
}

/// One row per process.
pub fn processes(out: &mut String, procs: &BTreeMap<String, ProcessSummary>) {
    out.push_str("<h2>Processes</h2>\n<table>\n<tr><th>role</th><th>pid</th><th>exit</th><th>ended by</th><th>handled</th><th>handling p50 / p99, µs</th><th>CPU user / system, s</th></tr>\n");
    for (role, r) in procs {
        let h = r.handling_us.as_ref();
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"num\">{}</td><td>{}</td><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{} / {}</td><td class=\"num\">{} / {}</td></tr>",
            esc(role),
            esc(&r.pid.cell(0)),
            esc(&r.exit.cell(0)),
            esc(&r.ended_by.cell(0)),
            esc(&r.handled.cell(0)),
            esc(&h.map(|h| h.p50).cell(1)),
            esc(&h.map(|h| h.p99).cell(1)),
            esc(&r.cpu_user_s.cell(3)),
            esc(&r.cpu_system_s.cell(3)),
        );
    }
    out.push_str("</table>\n");
}
