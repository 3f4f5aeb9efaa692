//! The run summary, as JSON and as text.

use serde::Serialize;
use serde_json::{json, Value};

use nbeam_report::summary::Counters;
use nbeam_report::RunSummary;
use nbeam_shared::Scenario;

use crate::inproc::RunOutcome;
use crate::scenarios::PaperRow;

/// The summary of one in-process run: the same type as a pipeline run's,
/// without the pipeline's sections.
pub fn run_summary(scenario: &Scenario, mode: &str, outcome: &RunOutcome) -> RunSummary {
    RunSummary {
        scenario: scenario.name.clone(),
        mode: mode.to_string(),
        ts: scenario.timing.ts,
        duration: scenario.timing.duration,
        steps: Some(outcome.steps),
        metrics: Some(outcome.metrics.clone()),
        final_state: Some(outcome.final_state),
        trajectory_digest: Some(outcome.digest.hex()),
        counters: Counters {
            plant_saturated: Some(outcome.plant.saturated),
            plant_non_finite_replaced: Some(outcome.plant.non_finite_replaced),
            controller_singularity_floored: Some(outcome.controller.singularity_floored),
            controller_non_finite_replaced: Some(outcome.controller.non_finite_replaced),
        },
        pipeline: None,
        processes: None,
        cpu: None,
        ending: None,
        run_dir: None,
        prefix: None,
        stale_nodes_cleaned: None,
        restarts: None,
        link: None,
    }
}

/// The JSON object of one run (keys sorted, as a JSON value keeps them).
pub fn run_json(scenario: &Scenario, mode: &str, outcome: &RunOutcome) -> Value {
    serde_json::to_value(run_summary(scenario, mode, outcome))
        .expect("a run summary always serialises")
}

fn opt(v: Option<f64>, prec: usize) -> String {
    match v {
        Some(x) => format!("{x:.prec$}"),
        None => "–".to_string(),
    }
}

/// A human-readable summary of one run.
pub fn run_text(scenario: &Scenario, mode: &str, outcome: &RunOutcome) -> String {
    let m = &outcome.metrics;
    let mut out = String::new();
    let mut line = |s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    line(format!(
        "scenario {} ({mode}): {} steps of Ts = {} s, {} s",
        scenario.name, outcome.steps, scenario.timing.ts, scenario.timing.duration
    ));
    line(format!(
        "  ‖u‖₂ {:.4}  ‖u‖∞ {:.4}  ‖u_c‖₂ {:.4}  ‖u_c‖∞ {:.4}   (sample grid Ts = {})",
        m.u_l2, m.u_inf, m.uc_l2, m.uc_inf, m.ts
    ));
    line(format!(
        "  ‖e_y‖₂ {:.4}  ‖e_y‖∞ {:.4}  ‖e_x‖₂ {}  ‖e_x‖∞ {}",
        m.ey_l2,
        m.ey_inf,
        opt(m.ex_l2, 4),
        opt(m.ex_inf, 4)
    ));
    line(format!(
        "  RMS: u {:.4}  u_c {:.4}  e_y {:.5}  e_x {}",
        m.u_rms,
        m.uc_rms,
        m.ey_rms,
        opt(m.ex_rms, 5)
    ));
    line(nbeam_report::summary::settling_line(Some(m)));
    for (name, check) in [("s2", &m.lemma1.s2), ("observer s", &m.lemma1.observer_s)] {
        if let Some(c) = check {
            line(format!(
                "  Lemma 1 for {name}: from {:.4}, bound {:.3} s, within ±{} from {} s: {}",
                c.initial,
                c.bound,
                scenario.metrics.sliding_band,
                opt(c.reached_at, 3),
                match (c.trivial, c.respected) {
                    (true, _) => "respected (trivially: it starts at 0)",
                    (false, true) => "respected",
                    (false, false) => "NOT respected",
                }
            ));
        }
    }
    if let Some(t) = m.k1_within_5pct_at {
        line(format!("  K̂1 within 5 % of K1 from t = {t:.4} s"));
    }
    for w in &m.k1_error_windows {
        line(format!(
            "  |K̂1 - K1| over [{}, {}) s: mean {:.3}, max {:.3}",
            w.from, w.to, w.mean_abs_error, w.max_abs_error
        ));
    }
    let f = &outcome.final_state;
    line(format!(
        "  final x1 {:.3e}  x2 {:.3e}  K̂1 {:.4}",
        f.x1, f.x2, f.k1_hat
    ));
    line(format!(
        "  counters: saturated {}, singular term floored {}, non-finite commands replaced {} (controller) / {} (plant)",
        outcome.plant.saturated,
        outcome.controller.singularity_floored,
        outcome.controller.non_finite_replaced,
        outcome.plant.non_finite_replaced
    ));
    line(format!("  trajectory digest {}", outcome.digest.hex()));
    out
}

#[derive(Serialize)]
struct Cell {
    ours: Option<f64>,
    paper: Option<f64>,
}

/// Table 2 beside this run's numbers.
pub fn table2_text(rows: &[(PaperRow, &Scenario, &RunOutcome)]) -> String {
    let mut out = String::new();
    out.push_str(
        "Table 2: this run / paper. Norms over the sample grid; the paper's grid is not stated.\n",
    );
    out.push_str(&format!(
        "{:<30} {:>19} {:>19} {:>19} {:>19} {:>19} {:>19} {:>15} {:>15}\n",
        "", "‖u‖₂", "‖u‖∞", "‖u_c‖∞", "‖e_y‖₂", "‖e_y‖∞", "‖e_x‖₂", "‖e_x‖∞", "t_s"
    ));
    for (paper, scenario, o) in rows {
        let m = &o.metrics;
        let pair = |ours: Option<f64>, theirs: Option<f64>, p: usize| {
            format!("{} / {}", opt(ours, p), opt(theirs, p))
        };
        out.push_str(&format!(
            "{:<30} {:>19} {:>19} {:>19} {:>19} {:>19} {:>19} {:>15} {:>15}\n",
            paper.label,
            pair(Some(m.u_l2), Some(paper.u_l2), 1),
            pair(Some(m.u_inf), Some(paper.u_inf), 2),
            pair(Some(m.uc_inf), None, 2),
            pair(Some(m.ey_l2), Some(paper.ey_l2), 3),
            pair(Some(m.ey_inf), Some(paper.ey_inf), 4),
            pair(m.ex_l2, paper.ex_l2, 4),
            pair(m.ex_inf, paper.ex_inf, 4),
            pair(m.settling_time, paper.settling_time, 2),
        ));
        let _ = scenario;
    }
    out
}

/// Relative deviation from the paper, for the JSON rows.
pub fn paper_comparison(paper: &PaperRow, outcome: &RunOutcome) -> Value {
    let m = &outcome.metrics;
    let cell = |ours: Option<f64>, paper: Option<f64>| Cell { ours, paper };
    json!({
        "u_l2": cell(Some(m.u_l2), Some(paper.u_l2)),
        "u_inf": cell(Some(m.u_inf), Some(paper.u_inf)),
        "ey_l2": cell(Some(m.ey_l2), Some(paper.ey_l2)),
        "ey_inf": cell(Some(m.ey_inf), Some(paper.ey_inf)),
        "ex_l2": cell(m.ex_l2, paper.ex_l2),
        "ex_inf": cell(m.ex_inf, paper.ex_inf),
        "settling_time": cell(m.settling_time, paper.settling_time),
    })
}
