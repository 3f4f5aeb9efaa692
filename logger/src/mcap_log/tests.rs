use std::ops::Range;
use std::path::PathBuf;

use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

use super::*;

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("nbeam-mcap-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn info() -> RunInfo {
    RunInfo {
        scenario: "unit".to_string(),
        mode: "lockstep".to_string(),
        ts: 1e-3,
        prefix: "nbeam/unit/1".to_string(),
        scenario_toml: Some("name = \"unit\"\n".to_string()),
    }
}

fn measurement(seq: u64) -> Measurement {
    Measurement {
        seq,
        t: seq as f64 * 1e-3,
        stamp_ns: 1_000_000 + seq * 1_000,
        y: 0.1 + seq as f64,
        x_measured: [seq as f64, -(seq as f64)],
        u_applied: 0.5,
        flags: 0,
        _pad: 0,
    }
}

/// Log the measurements of `periods`, closing a chunk after each multiple
/// of `flush_every` periods.
fn log_measurements(log: &mut McapLog, periods: Range<u64>, flush_every: Option<u64>) {
    for k in periods {
        log.log(&measurement(k)).expect("write");
        if flush_every.is_some_and(|n| k % n == n - 1) {
            log.flush().expect("flush");
        }
    }
}

#[test]
fn schemas_are_json_schema_objects_with_every_field() {
    for topic in TOPICS {
        let s = schema_of(topic).expect("known topic");
        assert_eq!(s["type"], "object");
        let props = s["properties"].as_object().expect("properties");
        assert_eq!(
            props.len(),
            s["required"].as_array().expect("required").len()
        );
        assert!(
            props.contains_key("seq") && props.contains_key("stamp_ns"),
            "{topic}"
        );
    }
    assert!(schema_of("status").is_none());
}

#[test]
fn each_sample_type_writes_to_the_channel_of_its_topic() {
    use nbeam_shared::ipc::topic;
    let pairs = [
        (Measurement::INDEX, topic::MEASUREMENT),
        (PlantTruth::INDEX, topic::TRUTH),
        (Estimate::INDEX, topic::ESTIMATE),
        (Command::INDEX, topic::COMMAND),
    ];
    for (index, topic) in pairs {
        assert_eq!(TOPICS[index], topic);
    }
}

#[test]
fn message_json_keeps_every_bit_and_writes_non_finite_as_null() {
    let c = Command {
        seq: 3,
        stamp_ns: u64::MAX,
        u: f64::NAN,
        d_hat: 1.0 / 3.0,
        s: -0.0,
        s2: 1e-300,
        flags: 2,
        _pad: 0,
    };
    let text = serde_json::to_string(&CommandMsg::from(&c)).expect("encode");
    assert!(text.contains("\"u\":null"), "{text}");
    let back: CommandMsg = serde_json::from_str(&text).expect("decode");
    assert!(back.u.0.is_nan());
    assert_eq!(back.stamp_ns, u64::MAX);
    for (got, want) in [(back.d_hat, c.d_hat), (back.s, c.s), (back.s2, c.s2)] {
        assert_eq!(got.0.to_bits(), want.to_bits());
    }
}

#[test]
fn finished_file_has_a_summary_and_every_message() {
    let dir = scratch("finished");
    let mut log = McapLog::create(&dir, &info()).expect("create");
    log_measurements(&mut log, 0..1000, Some(300));
    let summary = log.finish().expect("finish");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, 1000);
    assert!(stats.chunk_count >= 4, "{}", stats.chunk_count);

    let bytes = std::fs::read(dir.join(FILE_NAME)).expect("read back");
    let read = mcap::Summary::read(&bytes)
        .expect("summary parses")
        .expect("summary present");
    assert_eq!(read.stats.expect("stats").message_count, 1000);
    let mut n = 0;
    for (k, msg) in mcap::MessageStream::new(&bytes)
        .expect("stream")
        .enumerate()
    {
        let msg = msg.expect("message");
        assert_eq!(msg.channel.topic, "measurement");
        assert_eq!(msg.log_time, 1_000_000 + k as u64 * 1_000);
        let m: MeasurementMsg = serde_json::from_slice(&msg.data).expect("json");
        assert_eq!(m, MeasurementMsg::from(&measurement(k as u64)));
        n += 1;
    }
    assert_eq!(n, 1000);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unfinished_file_keeps_its_flushed_chunks() {
    let dir = scratch("unfinished");
    let mut log = McapLog::create(&dir, &info()).expect("create");
    log_measurements(&mut log, 0..500, None);
    log.flush().expect("flush");
    log_measurements(&mut log, 500..700, None);
    // What a SIGKILL leaves: the process ends without finishing the file.
    std::mem::forget(log);

    let bytes = std::fs::read(dir.join(FILE_NAME)).expect("read back");
    assert!(
        mcap::Summary::read(&bytes).is_err() || matches!(mcap::Summary::read(&bytes), Ok(None))
    );
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .expect("stream");
    let mut n = 0u64;
    for msg in stream {
        let msg = msg.expect("the file ends at a chunk boundary");
        let m: MeasurementMsg = serde_json::from_slice(&msg.data).expect("json");
        assert_eq!(m.seq, n);
        n += 1;
    }
    assert_eq!(
        n, 500,
        "the flushed chunk is readable, the open one is lost"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
