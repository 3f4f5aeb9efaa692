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
fn json_schemas_of_older_files_have_one_property_per_value_field_with_its_type_and_unit() {
    for desc in CHANNELS {
        let s = schema_of(desc.topic).expect("known topic");
        assert_eq!(
            (&s["type"], &s["title"]),
            (&"object".into(), &desc.type_name.into())
        );
        assert_eq!(s["description"], desc.meaning());
        let props = s["properties"].as_object().expect("properties");
        let names: Vec<&str> = props.keys().map(String::as_str).collect();
        let mut fields: Vec<&str> = desc.value_fields().map(|f| f.name).collect();
        assert_eq!(s["required"], serde_json::json!(fields), "{}", desc.topic);
        fields.sort_unstable();
        assert_eq!(
            names, fields,
            "{}: every value field, no padding",
            desc.topic
        );
        for f in desc.value_fields() {
            let p = &props[f.name];
            let text = p["description"].as_str().expect("description");
            assert!(
                text.contains(&f.meaning()) && text.contains(f.unit),
                "{}: {text}",
                f.name
            );
            let element = if f.kind.len == 0 {
                p
            } else {
                assert_eq!(
                    (&p["minItems"], &p["maxItems"]),
                    (&f.kind.len.into(), &f.kind.len.into())
                );
                &p["items"]
            };
            let want = if f.kind.scalar.is_float() {
                serde_json::json!(["number", "null"])
            } else {
                serde_json::json!("integer")
            };
            assert_eq!(element["type"], want, "{}.{}", desc.topic, f.name);
        }
    }
    assert!(schema_of("status").is_none());
}

#[test]
fn each_sample_type_writes_to_the_channel_of_its_topic() {
    use nbeam_shared::abi::Described;
    use nbeam_shared::ipc::topic;
    let pairs = [
        (Measurement::INDEX, Measurement::DESC, topic::MEASUREMENT),
        (PlantTruth::INDEX, PlantTruth::DESC, topic::TRUTH),
        (Estimate::INDEX, Estimate::DESC, topic::ESTIMATE),
        (Command::INDEX, Command::DESC, topic::COMMAND),
    ];
    for (index, desc, topic) in pairs {
        assert_eq!((TOPICS[index], CHANNELS[index]), (topic, desc));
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
        assert_eq!(
            (
                msg.channel.message_encoding.as_str(),
                msg.channel.schema.as_ref().map(|s| s.encoding.as_str())
            ),
            ("cdr", Some("ros2msg"))
        );
        let m: Measurement = decode_message("cdr", &msg.data, k as u64).expect("a measurement");
        assert_eq!(m, measurement(k as u64));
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
        let m: Measurement = decode_message("cdr", &msg.data, n).expect("a measurement");
        assert_eq!(m.seq, n);
        n += 1;
    }
    assert_eq!(
        n, 500,
        "the flushed chunk is readable, the open one is lost"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
