//! A reader that stops taking samples from a lossless topic. Its buffer
//! fills, the publisher waits on it, and once the buffer has stayed full for
//! the stall limit the send fails naming the service and the reader's node,
//! instead of blocking forever (and the downstream stages blaming the
//! publisher once their input timeout passes).

use std::time::{Duration, Instant};

use nbeam_shared::config::ClockMode;
use nbeam_shared::ipc::{self, limits, topic, Delivery, IpcErrorKind, Outlet, Tap};
use nbeam_shared::samples::Measurement;

const STALL_LIMIT: Duration = Duration::from_millis(300);
/// Scheduling slack on top of the limit before the error must have come.
const MARGIN: Duration = Duration::from_millis(700);
const OBSERVER: &str = "stalled-observer";

fn prefix(tag: &str) -> String {
    format!("nbeam-test/stalled-{tag}/{}", std::process::id())
}

fn measurement(seq: u64) -> Measurement {
    Measurement {
        seq,
        ..Measurement::default()
    }
}

#[test]
fn a_reader_that_stops_taking_is_named_within_the_stall_limit() {
    ipc::quiet_logging();
    let p = prefix("named");
    let delivery = Delivery::for_mode_within(ClockMode::Lockstep, STALL_LIMIT);
    let writer = ipc::node("stalled-writer").expect("writer's node");
    let outlet =
        Outlet::<Measurement>::open(&writer, &p, topic::MEASUREMENT, delivery).expect("outlet");
    let observer = ipc::node(OBSERVER).expect("observer's node");
    let _never_taken = Tap::<Measurement>::open(&observer, &p, topic::MEASUREMENT, delivery)
        .expect("the observer's subscriber");

    let mut delivered = 0u64;
    let (error, blocked) = loop {
        let started = Instant::now();
        match outlet.send(measurement(delivered)) {
            Ok(()) => delivered += 1,
            Err(e) => break (e, started.elapsed()),
        }
        assert!(
            delivered <= 2 * limits::SUBSCRIBER_BUFFER as u64,
            "{delivered} sends into a reader that takes nothing did not fail"
        );
    };

    assert_eq!(error.kind, IpcErrorKind::ReaderStalled, "{error}");
    let message = error.to_string();
    eprintln!("{message} (after {delivered} sends, the last waited {blocked:?})");
    let service = ipc::service_name_of(&p, topic::MEASUREMENT);
    assert!(message.contains(&service), "names the service: {message}");
    assert!(
        message.contains(&format!("\"{OBSERVER}\"")),
        "names the reader: {message}"
    );
    assert_eq!(
        delivered,
        limits::SUBSCRIBER_BUFFER as u64,
        "the buffer fills, then the next send waits"
    );
    assert!(
        blocked >= STALL_LIMIT && blocked < STALL_LIMIT + MARGIN,
        "the failing send waited {blocked:?}; the limit is {STALL_LIMIT:?}"
    );
}

/// The limit belongs to the publisher: a subscriber opened with another one
/// (or the default) is on the same service.
#[test]
fn ports_with_different_stall_limits_share_one_lossless_service() {
    ipc::quiet_logging();
    let p = prefix("limits");
    let node = ipc::node("stalled-limits").expect("node");
    let short = Delivery::for_mode_within(ClockMode::Lockstep, STALL_LIMIT);
    let _outlet =
        Outlet::<Measurement>::open(&node, &p, topic::MEASUREMENT, short).expect("outlet");
    let default = Delivery::for_mode(ClockMode::Lockstep);
    assert_eq!(
        default,
        Delivery::Lossless {
            stall_limit: ipc::DEFAULT_STALL_LIMIT
        }
    );
    Tap::<Measurement>::open(&node, &p, topic::MEASUREMENT, default)
        .expect("a subscriber with the default limit opens the same service");
}
