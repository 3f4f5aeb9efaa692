//! Run reports: `run.mcap` read back with the `mcap` crate's own reader,
//! what a killed logger leaves, the CSV export and the figures. The runs
//! here set `pipeline.csv = true`, so that the CSV rows the logger writes
//! from the samples themselves check the messages decoded from the file.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{
    assert_files_in, children_matching, config_with, exclusive, run_json, spawn_run, supervisor,
    supervisor_ok, wait_for, wait_json, Scratch, TOPIC_LOGS,
};
use nbeam_logger::mcap_log::{codec, decode_message, CHANNELS};
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};
use serde_json::Value;

const TOPICS: [&str; 4] = ["measurement", "truth", "estimate", "command"];

/// The adaptive scenario with the logger's CSV files switched on, in `dir`.
fn adaptive_with_csv(dir: &Path) -> String {
    let base = "../configs/paper-7.3-adaptive.toml";
    config_with(dir, "adaptive-csv.toml", base, "[pipeline]\ncsv = true\n")
}

/// The arguments of a run of `config` in `mode` for `seconds`.
fn adaptive<'a>(config: &'a str, mode: &'a str, seconds: &'a str) -> [&'a str; 5] {
    [config, "--mode", mode, "--duration", seconds]
}

/// The message `data` of `topic`, decoded as its channel's encoding says,
/// as the fields of the sample by name (the form the CSV checks read).
fn decoded(topic: &str, encoding: &str, data: &[u8]) -> Value {
    fn as_json<T: nbeam_logger::mcap_log::Channel>(encoding: &str, data: &[u8]) -> Value {
        let sample: T = decode_message(encoding, data, 0).expect("a sample of its channel");
        let mut text = Vec::new();
        codec::encode(&sample, &mut text);
        serde_json::from_slice(&text).expect("JSON")
    }
    match topic {
        "measurement" => as_json::<Measurement>(encoding, data),
        "truth" => as_json::<PlantTruth>(encoding, data),
        "estimate" => as_json::<Estimate>(encoding, data),
        "command" => as_json::<Command>(encoding, data),
        other => panic!("a message on {other}, which the logger does not write"),
    }
}

/// A topic's CSV as rows keyed by `seq`, each row by column name.
fn csv_rows(path: &Path) -> BTreeMap<u64, BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let complete = if text.ends_with('\n') {
        &text[..]
    } else {
        // A killed writer's last line may be cut short.
        &text[..text.rfind('\n').map_or(0, |i| i + 1)]
    };
    let mut lines = complete.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    lines
        .map(|l| {
            let row: BTreeMap<String, String> = header
                .iter()
                .zip(l.split(','))
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect();
            (row["seq"].parse().expect("seq"), row)
        })
        .collect()
}

/// The CSV columns of each JSON field of a topic's messages.
fn columns(topic: &str) -> &'static [(&'static str, &'static str)] {
    match topic {
        "measurement" => &[
            ("t", "t"),
            ("y", "y"),
            ("x_measured/0", "x1_measured"),
            ("x_measured/1", "x2_measured"),
            ("u_applied", "u_applied"),
        ],
        "truth" => &[
            ("t", "t"),
            ("x/0", "x1"),
            ("x/1", "x2"),
            ("d", "d"),
            ("u_applied", "u_applied"),
        ],
        "estimate" => &[
            ("x_hat/0", "x1_hat"),
            ("x_hat/1", "x2_hat"),
            ("k1_hat", "k1_hat"),
            ("p_diag/0", "p11"),
            ("p_diag/1", "p22"),
            ("p_diag/2", "p33"),
        ],
        "command" => &[("u", "u"), ("d_hat", "d_hat"), ("s", "s"), ("s2", "s2")],
        _ => &[],
    }
}

/// Every field of a decoded message equals the topic's CSV row, bit for bit.
fn assert_matches_csv(topic: &str, msg: &Value, row: &BTreeMap<String, String>) {
    let seq = msg["seq"].as_u64().expect("seq");
    assert_eq!(row["seq"], seq.to_string(), "{topic}");
    assert_eq!(
        row["stamp_ns"],
        msg["stamp_ns"].to_string(),
        "{topic} {seq}"
    );
    assert_eq!(row["flags"], msg["flags"].to_string(), "{topic} {seq}");
    for (field, column) in columns(topic) {
        let pointer = format!("/{field}");
        let got = msg
            .pointer(&pointer)
            .and_then(Value::as_f64)
            .unwrap_or(f64::NAN);
        let want: f64 = row[*column].parse().expect("number in the CSV");
        assert!(
            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
            "{topic} {seq} {field}: mcap {got:?}, csv {want:?}"
        );
    }
}

/// `(log_time, publish_time, message)` by topic.
type Messages = BTreeMap<String, Vec<(u64, u64, Value)>>;

/// Messages of a (possibly unfinished) MCAP file by topic, read with the
/// `mcap` crate; and the error that ended the stream early, if any.
fn read_messages(bytes: &[u8]) -> (Messages, Option<String>) {
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .expect("starts with the MCAP magic");
    let mut by_topic = Messages::new();
    let mut ended_by = None;
    for msg in stream {
        match msg {
            Ok(m) => {
                assert_eq!(m.channel.message_encoding, "cdr");
                let schema = m
                    .channel
                    .schema
                    .as_ref()
                    .expect("every channel has a schema");
                assert_eq!(schema.encoding, "ros2msg");
                let v = decoded(&m.channel.topic, "cdr", &m.data);
                by_topic.entry(m.channel.topic.clone()).or_default().push((
                    m.log_time,
                    m.publish_time,
                    v,
                ));
            }
            Err(e) => {
                ended_by = Some(e.to_string());
                break;
            }
        }
    }
    (by_topic, ended_by)
}

fn run_dir_of(summary: &Value) -> PathBuf {
    PathBuf::from(summary["run_dir"].as_str().expect("run_dir"))
}

#[test]
fn lockstep_run_writes_an_mcap_with_every_sample_of_every_topic() {
    let _machine = exclusive();
    let scratch = Scratch::new("report-mcap");
    let config = adaptive_with_csv(&scratch.0);
    let f = run_json(scratch.path(), &adaptive(&config, "lockstep", "1"));
    let s = &f.summary;
    assert_eq!(f.code, Some(0), "{s:#}");
    let steps = s["steps"].as_u64().expect("steps");
    assert_eq!(steps, 1000);
    let dir = run_dir_of(s);
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");

    // The summary section, as an indexed reader sees it.
    let summary = mcap::Summary::read(&bytes)
        .expect("summary parses")
        .expect("a finished file has a summary");
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(stats.message_count, 4 * steps);
    assert!(stats.chunk_count >= 2, "chunks: {}", stats.chunk_count);
    assert_eq!(summary.chunk_indexes.len(), stats.chunk_count as usize);
    let mut topics: Vec<&str> = summary
        .channels
        .values()
        .map(|c| c.topic.as_str())
        .collect();
    topics.sort_unstable();
    assert_eq!(topics, ["command", "estimate", "measurement", "truth"]);
    for (id, count) in &stats.channel_message_counts {
        assert_eq!(*count, steps, "channel {}", summary.channels[id].topic);
    }
    for schema in summary.schemas.values() {
        let desc = CHANNELS
            .iter()
            .find(|d| nbeam_logger::mcap_log::cdr::type_name(d) == schema.name)
            .unwrap_or_else(|| panic!("schema {} is no channel's", schema.name));
        let text = std::str::from_utf8(&schema.data).expect("a ros2msg definition is text");
        assert_eq!(text, nbeam_logger::mcap_log::cdr::definition(desc));
    }

    // Every message, streamed, against the CSV rows the logger wrote.
    let (by_topic, ended_by) = read_messages(&bytes);
    assert_eq!(ended_by, None);
    for topic in TOPICS {
        let msgs = &by_topic[topic];
        assert_eq!(msgs.len() as u64, steps, "{topic}");
        let rows = csv_rows(&dir.join(format!("{topic}.csv")));
        for (k, (log_time, publish_time, v)) in msgs.iter().enumerate() {
            assert_eq!(v["seq"], k as u64, "{topic}: in order, none missing");
            let stamp = v["stamp_ns"].as_u64().expect("stamp_ns");
            assert_eq!((*log_time, *publish_time), (stamp, stamp), "{topic} {k}");
        }
        for k in [0, 1, 500, steps - 1] {
            let (.., v) = &msgs[k as usize];
            assert_matches_csv(topic, v, &rows[&k]);
        }
    }

    // The export gives back the logger's CSV files byte for byte.
    let export_dir = scratch.0.join("export");
    let dir_arg = dir.to_str().expect("utf-8");
    let export_arg = export_dir.to_str().expect("utf-8");
    supervisor_ok(&["export", dir_arg, "--csv", "--out", export_arg]);
    for file in TOPIC_LOGS.iter().chain(&["trajectory.csv"]) {
        let original = std::fs::read(dir.join(file)).expect("original");
        let exported = std::fs::read(export_dir.join(file)).expect("exported");
        assert!(original == exported, "{file} differs from the logger's");
    }

    // The run's report: the figures of an adaptive run and the page.
    let page = std::fs::read_to_string(dir.join("index.html")).expect("index.html");
    for fig in [
        "states",
        "phase",
        "control",
        "deflection",
        "sliding",
        "estimates",
    ] {
        let png = dir.join("figures").join(format!("{fig}.png"));
        assert!(png.is_file(), "{} missing", png.display());
        assert!(
            page.contains(&format!("figures/{fig}.png")),
            "{fig} not on the page"
        );
    }
    assert!(page.contains("Metrics") && page.contains("Processes"));
}

#[test]
fn a_killed_logger_leaves_every_flushed_chunk_readable() {
    let _machine = exclusive();
    let scratch = Scratch::new("report-kill");
    let config = adaptive_with_csv(&scratch.0);
    let child = spawn_run(scratch.path(), &adaptive(&config, "realtime", "4"));

    // Wait for the logger, then for a few chunks to reach the file.
    let pid = wait_for(Duration::from_secs(20), Duration::from_millis(10), || {
        let logger = children_matching(child.id(), "node logger ")
            .first()
            .copied();
        logger.ok_or("no logger process appeared".to_string())
    });
    let mcap_path = || -> Option<PathBuf> {
        let dir = std::fs::read_dir(&scratch.0)
            .ok()?
            .flatten()
            .map(|e| e.path())
            .find(|p| p.is_dir())?;
        Some(dir.join("run.mcap"))
    };
    let started = Instant::now();
    loop {
        let size = mcap_path()
            .and_then(|p| std::fs::metadata(p).ok())
            .map_or(0, |m| m.len());
        if size > 150_000 || started.elapsed() > Duration::from_secs(3) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: kill(2) on a pid this test found; it has no memory effects here.
    let killed = unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
    assert_eq!(killed, 0, "SIGKILL the logger {pid}");

    let f = wait_json(child);
    let s = &f.summary;
    assert_eq!(f.code, Some(3), "a process failed: {s:#}");
    assert_eq!(s["ending"]["process"], "logger", "{:#}", s["ending"]);
    let dir = run_dir_of(s);
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");

    // No summary, no footer: an indexed reader has nothing to go on...
    assert!(mcap::read::footer(&bytes).is_err());
    assert!(!matches!(mcap::Summary::read(&bytes), Ok(Some(_))));
    // ...but a linear scan finds every chunk written before the kill.
    let mut chunks = 0;
    for record in mcap::read::LinearReader::new_with_options(
        &bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .expect("starts with the MCAP magic")
    {
        match record {
            Ok(mcap::records::Record::Chunk { .. }) => chunks += 1,
            Ok(_) => {}
            Err(_) => break,
        }
    }
    let (by_topic, ended_by) = read_messages(&bytes);
    let counts: BTreeMap<&str, usize> = TOPICS
        .iter()
        .map(|t| (*t, by_topic.get(*t).map_or(0, Vec::len)))
        .collect();
    println!(
        "killed logger: {} bytes, {chunks} complete chunks, messages {counts:?}, stream ended by {ended_by:?}",
        bytes.len()
    );
    assert!(chunks >= 3, "only {chunks} chunks before the kill");
    assert!(counts["measurement"] >= 100, "{counts:?}");

    // What is readable is consistent: each topic from seq 0 without a gap,
    // periods complete up to the last chunk, and equal to the CSV rows
    // (flushed before the MCAP chunk at every flush point).
    for topic in TOPICS {
        let msgs = by_topic.get(topic).map(Vec::as_slice).unwrap_or_default();
        let rows = csv_rows(&dir.join(format!("{topic}.csv")));
        for (k, (log_time, _, v)) in msgs.iter().enumerate() {
            assert_eq!(v["seq"], k as u64, "{topic}");
            assert_eq!(Some(*log_time), v["stamp_ns"].as_u64());
            let row = rows
                .get(&(k as u64))
                .unwrap_or_else(|| panic!("{topic} {k} is in run.mcap but not in {topic}.csv"));
            assert_matches_csv(topic, v, row);
        }
    }
    let spread = counts.values().max().unwrap_or(&0) - counts.values().min().unwrap_or(&0);
    assert!(spread <= 200, "topics far apart: {counts:?}");

    // The export recovers the same messages and says the file is unfinished.
    let out = supervisor_ok(&["export", dir.to_str().expect("utf-8"), "--csv"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no summary or footer"), "{err}");
    let exported = csv_rows(&dir.join("export").join("measurement.csv"));
    assert_eq!(exported.len(), counts["measurement"]);

    // The report of the failed run is still made, timing figure included.
    assert!(dir.join("index.html").is_file());
    assert!(dir.join("figures").join("timing.png").is_file());
}

#[test]
fn report_and_export_name_what_is_missing() {
    let scratch = Scratch::new("report-missing");
    let out = supervisor(&["report", scratch.path()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("is not a run directory") && err.contains("scenario.toml"),
        "{err}"
    );
    let out = supervisor(&["export", scratch.path(), "--csv"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("run.mcap"));
    let out = supervisor(&["export", scratch.path()]);
    assert_eq!(out.status.code(), Some(2), "a format is required");
}

#[test]
fn simulate_report_writes_a_report_directory() {
    let scratch = Scratch::new("report-simulate");
    let dir = scratch.0.join("sim");
    let tsmc = "../configs/paper-7.1-tsmc.toml";
    supervisor_ok(&["simulate", tsmc, "--report", dir.to_str().expect("utf-8")]);
    let record = [
        "trajectory.csv",
        "scenario.toml",
        "summary.json",
        "index.html",
    ];
    assert_files_in(&dir, &record);
    assert_files_in(&dir, &["figures/states.png", "figures/sliding.png"]);
    // A measured-states run has no EKF figure, an in-process run no timing.
    assert!(!dir.join("figures/estimates.png").exists());
    assert!(!dir.join("figures/timing.png").exists());
    let page = std::fs::read_to_string(dir.join("index.html")).expect("page");
    assert!(page.contains("t_s"), "the metrics table is on the page");
}
