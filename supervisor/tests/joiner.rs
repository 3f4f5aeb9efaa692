//! A third party joins a running pipeline from what docs/actuator.md and
//! the ABI tables say, with iceoryx2's own API and nothing of the project's
//! transport code: it learns the run from `run_info`, reads the topics, and
//! when it stops reading in lockstep the run ends naming it, at the exact
//! period, within the input timeout.

mod common;

use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use common::faults::{Run, ADAPTIVE, EXIT_PROCESS_FAILED};
use common::{domain_config, exclusive, wait_for, Scratch};
use nbeam_shared::samples::{run_modes, Measurement, PlantStatus, RunInfo, ABI_VERSION, FLAG_END};

fn node(name: &str) -> Node<ipc::Service> {
    NodeBuilder::new()
        .name(&NodeName::new(name).expect("node name"))
        .config(domain_config())
        .create::<ipc::Service>()
        .expect("node")
}

fn service(prefix: &str, topic: &str) -> ServiceName {
    ServiceName::new(&format!("{prefix}/{topic}")).expect("service name")
}

/// The run's information, as a joiner gets it: open without stating any
/// attribute, subscribe, and find the one sample of history.
fn run_info(node: &Node<ipc::Service>, prefix: &str) -> RunInfo {
    let svc = wait_for(Duration::from_secs(15), Duration::from_millis(5), || {
        node.service_builder(&service(prefix, "run_info"))
            .publish_subscribe::<RunInfo>()
            .open()
            .map_err(|e| format!("run_info opens with no attributes stated: {e:?}"))
    });
    let sub = svc.subscriber_builder().create().expect("subscriber");
    wait_for(
        Duration::from_secs(5),
        Duration::from_millis(5),
        || match sub.receive().expect("receive") {
            Some(s) => Ok(*s),
            None => Err("no run information yet".to_string()),
        },
    )
}

/// A subscriber to `topic` opened with the attributes docs/actuator.md
/// gives; `safe_overflow` is the run's mode (or true for `status`).
fn subscriber<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    prefix: &str,
    topic: &str,
    safe_overflow: bool,
) -> iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()> {
    // The service exists once the plant has started.
    let svc = wait_for(Duration::from_secs(15), Duration::from_millis(5), || {
        node.service_builder(&service(prefix, topic))
            .publish_subscribe::<T>()
            .max_publishers(2)
            .max_subscribers(6)
            .subscriber_max_buffer_size(4096)
            .history_size(0)
            .max_nodes(16)
            .enable_safe_overflow(safe_overflow)
            .open()
            .map_err(|e| format!("{topic} opens as documented: {e:?}"))
    });
    svc.subscriber_builder()
        .buffer_size(4096)
        .create()
        .expect("subscriber")
}

/// A long lockstep run of the adaptive scenario in this test's scratch.
fn lockstep_run(scratch: &Scratch, tag: &str, duration: &str) -> Run {
    Run::start(
        scratch,
        tag,
        &[ADAPTIVE, "--mode", "lockstep", "--duration", duration],
    )
}

#[test]
fn a_process_joins_a_running_pipeline_from_the_documented_abi() {
    let _machine = exclusive();
    let scratch = Scratch::new("joiner");
    let mut run = lockstep_run(&scratch, "joiner", "60");
    let prefix = run.prefix();
    let observer = node("observer");
    let info = run_info(&observer, &prefix);
    assert_eq!(info.abi_version, ABI_VERSION);
    assert_eq!(info.mode, run_modes::LOCKSTEP);
    assert_eq!(info.ts, 1e-3);
    assert_eq!(info.steps, 60_000);
    assert_eq!(info.has_truth, 1);
    let status = subscriber::<PlantStatus>(&observer, &prefix, "status", true);
    let measurements = subscriber::<Measurement>(&observer, &prefix, "measurement", false);
    let mut seen = Vec::new();
    let mut progress = None;
    let deadline = Instant::now() + Duration::from_secs(30);
    // Status is published on a timer, not per period: wait for both.
    while (seen.len() < 1000 || progress.is_none()) && Instant::now() < deadline {
        while let Some(m) = measurements.receive().expect("receive") {
            seen.push(*m);
        }
        if let Some(s) = status.receive().expect("receive status") {
            progress = Some(s.seq);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(seen.len() >= 1000, "only {} measurements", seen.len());
    assert!(progress.is_some(), "no status sample");
    for pair in seen.windows(2) {
        assert_eq!(
            pair[1].seq,
            pair[0].seq + 1,
            "a reader that keeps up misses nothing"
        );
    }
    for m in seen.iter().filter(|m| m.flags & FLAG_END == 0) {
        assert!(m.y.is_finite() && m.t == m.seq as f64 * info.ts, "{m:?}");
    }
    drop(measurements);
    let finished = run.finish(Duration::from_secs(120));
    assert_eq!(finished.code, Some(0), "{}", finished.stderr);
}

#[test]
fn a_reader_that_stops_reading_is_named_at_the_exact_period_within_the_input_timeout() {
    let _machine = exclusive();
    let scratch = Scratch::new("stalled-reader");
    let mut run = lockstep_run(&scratch, "stalled", "600");
    let prefix = run.prefix();
    let observer = node("stalled-observer");
    let measurements = subscriber::<Measurement>(&observer, &prefix, "measurement", false);
    // Take one sample to know where this reader stands, then stop reading.
    let first = wait_for(Duration::from_secs(10), Duration::from_millis(1), || {
        measurements
            .receive()
            .expect("receive")
            .map(|m| m.seq)
            .ok_or("no measurement yet".to_string())
    });
    let stopped_at = Instant::now();
    let finished = run.finish(Duration::from_secs(60));
    let blocked_for = stopped_at.elapsed();
    let err = finished.summary["ending"]["how"]
        .as_str()
        .unwrap_or("")
        .to_string();
    assert_eq!(
        finished.code,
        Some(EXIT_PROCESS_FAILED),
        "{:#}",
        finished.summary
    );
    assert_eq!(finished.summary["ending"]["process"], "plant", "{err}");
    assert!(
        err.contains(&format!("{prefix}/measurement")),
        "names the service: {err}"
    );
    assert!(
        err.contains("stalled-observer"),
        "names the reader's node: {err}"
    );
    // Its buffer holds 4096 samples after `first`: the send of the next
    // one is the one that waited.
    let period = first + 1 + 4096;
    assert_eq!(finished.summary["ending"]["tick"], period, "{err}");
    assert!(
        err.contains(&format!("period {period}: publishing measurement {period}")),
        "the exact period {period}: {err}"
    );
    assert!(
        !err.contains("producer is dead or hung"),
        "no stage downstream blamed the plant: {err}"
    );
    // Half the input timeout (5 s) after the buffer filled, not the 5 s
    // after which the stages downstream would have given up.
    assert!(
        blocked_for < Duration::from_secs(5) + Duration::from_secs(3),
        "took {blocked_for:?}"
    );
    drop(measurements);
}
