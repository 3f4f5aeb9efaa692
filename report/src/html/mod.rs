//! `index.html`: the figures beside the run's summary, one self-contained
//! page (no scripts, no external resources) that opens from the run directory.

mod cell;
mod sections;

use std::fmt::Write as _;
use std::path::Path;

use nbeam_shared::Scenario;

use crate::summary::RunSummary;
use crate::{Figure, FIGURES_DIR};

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
    summary: Option<&RunSummary>,
    figures: &[Figure],
    notes: &[String],
    dir: &Path,
) -> String {
    let mut out = String::new();
    head(&mut out, scenario, notes, summary.is_some());
    sections::run(&mut out, scenario, summary, dir);
    if let Some(m) = summary.and_then(|s| s.metrics.as_ref()) {
        sections::metrics(&mut out, scenario, m);
    }
    if let Some(s) = summary {
        if let Some(p) = &s.pipeline {
            sections::pipeline(&mut out, p, s.cpu.as_ref());
        }
        if let Some(procs) = &s.processes {
            sections::processes(&mut out, procs);
        }
    }
    figures_section(&mut out, figures);
    files_section(&mut out, dir);
    out.push_str("</body>\n</html>\n");
    out
}

/// The document's head, the heading and the notes.
fn head(out: &mut String, scenario: &Scenario, notes: &[String], has_summary: bool) {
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
    if !has_summary {
        out.push_str("<p class=\"warn\">No <code>summary.json</code> in this directory: the tables show the scenario only.</p>\n");
    }
}

fn figures_section(out: &mut String, figures: &[Figure]) {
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
}

/// The run directory's files that exist, with what each holds.
const FILES: [(&str, &str); 8] = [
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
];

fn files_section(out: &mut String, dir: &Path) {
    out.push_str("<h2>Files</h2>\n<ul>\n");
    for (file, what) in FILES {
        if dir.join(file).exists() {
            let _ = writeln!(
                out,
                "<li><a href=\"{f}\"><code>{f}</code></a>: {}</li>",
                esc(what),
                f = esc(file)
            );
        }
    }
    out.push_str("</ul>\n");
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
}
