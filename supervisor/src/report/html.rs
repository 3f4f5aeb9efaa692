//! `index.html`: the figures beside the run's summary, one self-contained
//! page (no scripts, no external resources) that opens from the run directory.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::Value;

use nbeam_shared::Scenario;

use super::{Figure, FIGURES_DIR};

fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A JSON value as table text: numbers to `prec` significant places.
fn cell(v: &Value, prec: usize) -> String {
    match v {
        Value::Null => "–".to_string(),
        Value::Bool(b) => if *b { "yes" } else { "no" }.to_string(),
        Value::Number(n) => match (n.as_u64(), n.as_i64(), n.as_f64()) {
            (Some(u), ..) => u.to_string(),
            (_, Some(i), _) => i.to_string(),
            (.., Some(f)) => {
                if f != 0.0 && (f.abs() < 1e-3 || f.abs() >= 1e6) {
                    format!("{f:.prec$e}")
                } else {
                    format!("{f:.prec$}")
                }
            }
            _ => n.to_string(),
        },
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn table(out: &mut String, rows: &[(&str, String, &str)]) {
    out.push_str("<table class=\"kv\">\n");
    for (name, value, note) in rows {
        let _ = writeln!(
            out,
            "<tr><th>{}</th><td>{}</td><td class=\"note\">{}</td></tr>",
            esc(name),
            esc(value),
            esc(note)
        );
    }
    out.push_str("</table>\n");
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Verdana,sans-serif;margin:2em auto;max-width:1260px;color:#222;line-height:1.4}\
h1{font-size:1.6em}h2{font-size:1.25em;margin-top:1.6em;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;margin:.6em 0}th,td{padding:.25em .8em;border-bottom:1px solid #eee;text-align:left;vertical-align:top}\
table.kv th{font-weight:normal;color:#555;white-space:nowrap}td.num{text-align:right;font-variant-numeric:tabular-nums}\
td.note{color:#666;font-size:.9em}figure{margin:1.5em 0}figure img{width:100%;max-width:1200px;border:1px solid #ddd}\
figcaption{color:#444;margin-top:.3em}.warn{background:#fff4e0;border-left:4px solid #e89a00;padding:.4em .8em}code{background:#f4f4f4;padding:0 .2em}";

/// The page for a run directory.
pub fn page(
    scenario: &Scenario,
    summary: Option<&Value>,
    figures: &[Figure],
    notes: &[String],
    dir: &Path,
) -> String {
    let null = Value::Null;
    let s = summary.unwrap_or(&null);
    let mut out = String::new();
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{} – run report</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>Run report: {}</h1>\n",
        esc(&scenario.name),
        esc(&scenario.name)
    );
    if !scenario.description.is_empty() {
        let _ = writeln!(out, "<p>{}</p>", esc(&scenario.description));
    }
    for n in notes {
        let _ = writeln!(out, "<p class=\"warn\">{}</p>", esc(n));
    }
    if summary.is_none() {
        out.push_str("<p class=\"warn\">No <code>summary.json</code> in this directory: the tables show the scenario only.</p>\n");
    }

    out.push_str("<h2>Run</h2>\n");
    let ending = match s["ending"]["kind"].as_str() {
        Some("process_failed") => format!(
            "the {} process failed: {}",
            cell(&s["ending"]["process"], 0),
            cell(&s["ending"]["how"], 0)
        ),
        Some(k) => k.to_string(),
        None => "–".to_string(),
    };
    table(
        &mut out,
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
            ("periods logged", cell(&s["steps"], 0), ""),
            ("ending", ending, ""),
            ("run directory", dir.display().to_string(), ""),
            ("service prefix", cell(&s["prefix"], 0), ""),
            (
                "trajectory digest",
                cell(&s["trajectory_digest"], 0),
                "equal digests mean bit-identical runs",
            ),
        ],
    );

    let m = &s["metrics"];
    if !m.is_null() {
        out.push_str("<h2>Metrics (Table 2)</h2>\n");
        let grid = format!("over the sample grid Ts = {}", scenario.timing.ts);
        let rows = [
            ("‖u‖₂", cell(&m["u_l2"], 3), grid.as_str()),
            ("‖u‖∞", cell(&m["u_inf"], 3), "applied input"),
            ("‖u_c‖∞", cell(&m["uc_inf"], 3), "requested input"),
            ("‖e_y‖₂", cell(&m["ey_l2"], 4), grid.as_str()),
            ("‖e_y‖∞", cell(&m["ey_inf"], 4), "e_y = x1 (y_d = 0)"),
            ("‖e_x‖₂", cell(&m["ex_l2"], 4), "EKF runs: e_x = x1 − x̂1"),
            ("‖e_x‖∞", cell(&m["ex_inf"], 4), ""),
            (
                "RMS u / u_c / e_y",
                format!(
                    "{} / {} / {}",
                    cell(&m["u_rms"], 4),
                    cell(&m["uc_rms"], 4),
                    cell(&m["ey_rms"], 5)
                ),
                "grid-independent",
            ),
            (
                "t_s",
                cell(&m["settling_time"], 3),
                m["settling_definition"].as_str().unwrap_or(""),
            ),
            (
                "Lemma 1 bound for s2",
                cell(&m["prescribed_time_bound"], 3),
                "prescribed reaching time from s2(0)",
            ),
            (
                "s2 within the sliding band from",
                cell(&m["lemma1"]["s2"]["reached_at"], 3),
                if m["lemma1"]["s2"]["respected"].as_bool() == Some(true) {
                    "respects the bound"
                } else {
                    ""
                },
            ),
            (
                "K̂1 within 5 % of K1 from",
                cell(&m["k1_within_5pct_at"], 4),
                "",
            ),
        ];
        table(&mut out, &rows);
    }

    let p = &s["pipeline"];
    if !p.is_null() {
        out.push_str("<h2>Pipeline</h2>\n");
        let pct = |k: &str| {
            let h = &p[k];
            if h["count"].as_u64().unwrap_or(0) == 0 {
                "–".to_string()
            } else {
                format!(
                    "{} / {} / {} / {}",
                    cell(&h["p50"], 1),
                    cell(&h["p99"], 1),
                    cell(&h["p999"], 1),
                    cell(&h["max"], 1)
                )
            }
        };
        table(
            &mut out,
            &[
                (
                    "samples lost / duplicated",
                    format!(
                        "{} / {}",
                        cell(&p["samples_lost"], 0),
                        cell(&p["duplicates"], 0)
                    ),
                    "",
                ),
                ("incomplete periods", cell(&p["incomplete_periods"], 0), ""),
                ("ticks", cell(&p["ticks"], 0), ""),
                ("deadline misses", cell(&p["deadline_misses"], 0), ""),
                ("late commands", cell(&p["late_commands"], 0), ""),
                (
                    "safe-command periods",
                    cell(&p["safe_command_periods"], 0),
                    "",
                ),
                (
                    "loop latency, µs",
                    pct("loop_latency_us"),
                    "p50 / p99 / p99.9 / max, measured by the plant",
                ),
                (
                    "tick lateness, µs",
                    pct("tick_lateness_us"),
                    "p50 / p99 / p99.9 / max",
                ),
                (
                    "CPU",
                    format!(
                        "{} s over {} s wall = {} of one core",
                        cell(&s["cpu"]["total_s"], 3),
                        cell(&s["cpu"]["wall_s"], 3),
                        cell(&s["cpu"]["share_of_one_core"], 3)
                    ),
                    "the four processes",
                ),
            ],
        );
    }

    if let Some(procs) = s["processes"].as_object() {
        out.push_str("<h2>Processes</h2>\n<table>\n<tr><th>role</th><th>pid</th><th>exit</th><th>ended by</th><th>handled</th><th>handling p50 / p99, µs</th><th>CPU user / system, s</th></tr>\n");
        for (role, r) in procs {
            let _ = writeln!(
                out,
                "<tr><td>{}</td><td class=\"num\">{}</td><td>{}</td><td>{}</td><td class=\"num\">{}</td><td class=\"num\">{} / {}</td><td class=\"num\">{} / {}</td></tr>",
                esc(role),
                esc(&cell(&r["pid"], 0)),
                esc(&cell(&r["exit"], 0)),
                esc(&cell(&r["ended_by"], 0)),
                esc(&cell(&r["handled"], 0)),
                esc(&cell(&r["handling_us"]["p50"], 1)),
                esc(&cell(&r["handling_us"]["p99"], 1)),
                esc(&cell(&r["cpu_user_s"], 3)),
                esc(&cell(&r["cpu_system_s"], 3)),
            );
        }
        out.push_str("</table>\n");
    }

    out.push_str("<h2>Figures</h2>\n");
    for f in figures {
        let _ = writeln!(
            out,
            "<figure id=\"{id}\"><h3>{title}</h3><a href=\"{dir}/{file}\"><img src=\"{dir}/{file}\" alt=\"{title}\" width=\"1200\" height=\"800\"></a><figcaption>{caption}</figcaption></figure>",
            id = esc(f.file.trim_end_matches(".png")),
            title = esc(&f.title),
            dir = FIGURES_DIR,
            file = esc(&f.file),
            caption = esc(&f.caption),
        );
    }

    out.push_str("<h2>Files</h2>\n<ul>\n");
    for (file, what) in [
        ("scenario.toml", "the scenario the processes ran"),
        ("summary.json", "the summary above, as JSON"),
        (
            "run.mcap",
            "every sample of every topic (MCAP, JSON messages): Foxglove, PlotJuggler, rerun",
        ),
        ("trajectory.csv", "one row per period"),
        ("measurement.csv", "topic measurement"),
        ("truth.csv", "topic truth"),
        ("estimate.csv", "topic estimate"),
        ("command.csv", "topic command"),
    ] {
        if dir.join(file).exists() {
            let _ = writeln!(
                out,
                "<li><a href=\"{f}\"><code>{f}</code></a>: {}</li>",
                esc(what),
                f = esc(file)
            );
        }
    }
    out.push_str("</ul>\n</body>\n</html>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup() {
        assert_eq!(
            esc("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
    }

    #[test]
    fn cells_format_numbers_and_gaps() {
        assert_eq!(cell(&Value::Null, 3), "–");
        assert_eq!(cell(&serde_json::json!(12), 3), "12");
        assert_eq!(cell(&serde_json::json!(1.23456), 2), "1.23");
        assert_eq!(cell(&serde_json::json!(2e-5), 1), "2.0e-5");
    }
}
