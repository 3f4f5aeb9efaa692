//! The kinds of transport failure a caller branches on, and a full buffer's order.

use super::*;
use crate::samples::{Command, Measurement};

fn prefix(tag: &str) -> String {
    format!("nbeam-test/{tag}/{}", std::process::id())
}

#[test]
fn a_slow_subscriber_keeps_a_full_buffer_of_samples_in_order() {
    quiet_logging();
    let node = node("ipc-test").expect("node");
    let p = prefix("buffer");
    let d = Delivery::Overwrite;
    let inlet = Inlet::<Measurement>::open(&node, &p, topic::MEASUREMENT, d).expect("inlet");
    let outlet = Outlet::<Measurement>::open(&node, &p, topic::MEASUREMENT, d).expect("outlet");
    let n = limits::SUBSCRIBER_BUFFER as u64;
    for seq in 0..n {
        outlet
            .send(Measurement {
                seq,
                ..Measurement::default()
            })
            .expect("send");
    }
    let mut got = Vec::new();
    while let Some(m) = inlet.try_receive().expect("receive") {
        got.push(m.seq);
    }
    assert_eq!(got, (0..n).collect::<Vec<_>>());
}

/// The kind is what a caller branches on: a peer built with other
/// sample types is a different fault from a broken transport.
#[test]
fn a_second_payload_type_on_one_service_is_incompatible_types() {
    quiet_logging();
    let node = node("ipc-types-test").expect("node");
    let p = prefix("types");
    let d = Delivery::Overwrite;
    let _measurements = open_topic::<Measurement>(&node, &p, topic::MEASUREMENT, d)
        .expect("the first payload type creates the service");
    let Err(e) = open_topic::<Command>(&node, &p, topic::MEASUREMENT, d) else {
        panic!("a second payload type opened the service");
    };
    assert_eq!(e.kind, IpcErrorKind::IncompatibleTypes, "{e}");
    assert_eq!(e.service, service_name_of(&p, topic::MEASUREMENT));
}

/// Likewise a peer in the other clock mode.
#[test]
fn a_second_delivery_on_one_service_is_incompatible_overflow() {
    quiet_logging();
    let node = node("ipc-overflow-test").expect("node");
    let p = prefix("overflow");
    let _overwrite = open_topic::<Measurement>(&node, &p, topic::MEASUREMENT, Delivery::Overwrite)
        .expect("the first delivery creates the service");
    let lossless = Delivery::for_mode(crate::config::ClockMode::Lockstep);
    let Err(e) = open_topic::<Measurement>(&node, &p, topic::MEASUREMENT, lossless) else {
        panic!("a second delivery opened the service");
    };
    assert_eq!(e.kind, IpcErrorKind::IncompatibleOverflow, "{e}");
}
