//! `run.mcap` read by a third party: Python's `mcap` package with the ROS 2
//! decoder (tests/mcap/read_run.py), from the schemas the file carries.
//! Every topic holds one message per period, and every decoded value equals
//! the logger's CSV row of the same sample (`pipeline.csv = true`, written
//! from the sample itself, not from the CDR bytes).

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{config_with, exclusive, run_json, Scratch};
use serde_json::Value;

/// A CSV file's rows by `seq`, each by column.
fn csv_rows(path: &Path) -> BTreeMap<u64, BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            let row: BTreeMap<String, String> = header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect();
            (row["seq"].parse().expect("seq"), row)
        })
        .collect()
}

/// The decoded fields flattened as the CSV names its columns: an array
/// field's elements take the description's column names.
fn columns_of(topic: &str) -> Vec<(String, String, Option<usize>)> {
    let desc = nbeam_logger::mcap_log::CHANNELS
        .iter()
        .find(|d| d.topic == topic)
        .unwrap_or_else(|| panic!("{topic} is no channel"));
    let mut out = Vec::new();
    for f in desc.value_fields() {
        match f.kind.len {
            0 => out.push((f.name.to_string(), f.name.to_string(), None)),
            n => {
                for i in 0..n {
                    out.push((f.name.to_string(), f.columns[i].to_string(), Some(i)));
                }
            }
        }
    }
    out
}

/// The decoded value equals the CSV's text of it: integers exactly, floats
/// bit for bit (the CSV writes the shortest text that reads back), NaN as
/// `null` against the CSV's NaN.
fn equal(decoded: &Value, text: &str) -> bool {
    if let Some(n) = decoded.as_u64() {
        return text.parse::<u64>() == Ok(n);
    }
    let want: f64 = match text.parse() {
        Ok(x) => x,
        Err(_) => return false,
    };
    match decoded.as_f64() {
        Some(x) => x.to_bits() == want.to_bits(),
        None => decoded.is_null() && want.is_nan(),
    }
}

#[test]
fn run_mcap_read_by_python() {
    let Some(python) = nbeam_testkit::python::interpreter(&common::workspace()) else {
        panic!("this test needs Python 3 (python3 -m venv)");
    };
    let _machine = exclusive();
    let scratch = Scratch::new("mcap-python");
    let config = config_with(
        &scratch.0,
        "adaptive-csv.toml",
        "../configs/paper-7.3-adaptive.toml",
        "[pipeline]\ncsv = true\n",
    );
    let f = run_json(
        scratch.path(),
        &[
            &config,
            "--mode",
            "lockstep",
            "--duration",
            "1",
            "--no-report",
        ],
    );
    assert_eq!(f.code, Some(0), "{:#}", f.summary);
    let steps = f.summary["steps"].as_u64().expect("steps");
    let dir = PathBuf::from(f.summary["run_dir"].as_str().expect("run_dir"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mcap/read_run.py");
    let out = Command::new(&python)
        .arg(script)
        .arg(dir.join("run.mcap"))
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let topics: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let names: Vec<&String> = topics.as_object().expect("topics").keys().collect();
    assert_eq!(names, ["command", "estimate", "measurement", "truth"]);
    for (topic, t) in topics.as_object().expect("topics") {
        assert_eq!(
            (&t["message_encoding"], &t["schema_encoding"]),
            (&Value::from("cdr"), &Value::from("ros2msg")),
            "{topic}"
        );
        let messages = t["messages"].as_array().expect("messages");
        assert_eq!(
            messages.len() as u64,
            steps,
            "{topic}: one message a period"
        );
        let rows = csv_rows(&dir.join(format!("{topic}.csv")));
        assert_eq!(rows.len() as u64, steps, "{topic}.csv");
        let columns = columns_of(topic);
        for (k, m) in messages.iter().enumerate() {
            let fields = &m["fields"];
            assert_eq!(fields["seq"], k as u64, "{topic}: in order");
            assert_eq!(m["log_time"], fields["stamp_ns"], "{topic} {k}");
            let row = &rows[&(k as u64)];
            for (field, column, index) in &columns {
                let v = match index {
                    Some(i) => &fields[field][i],
                    None => &fields[field],
                };
                assert!(
                    equal(v, &row[column]),
                    "{topic} {k} {column}: decoded {v}, csv {}",
                    row[column]
                );
            }
        }
    }
}
