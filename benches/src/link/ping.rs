//! Plain Zenoh on the link: an 8-byte ping every period from the operator's
//! side, answered from the rig in Zenoh's callback; its round trip is what
//! the bridge's two crossings are compared with.

use std::time::{Duration, Instant};

use anyhow::anyhow;
use serde_json::{json, Value};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use nbeam_link::session::{open, SessionSpec, DEFAULT_LEASE};
use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::node::{ns_histogram, Percentiles};

/// What a ping-pong reports: how many came back and their round trips.
fn round_trips(sent: u64, back: u64, h: &hdrhistogram::Histogram<u64>) -> Value {
    json!({"sent": sent, "back": back, "round_trip_us": Percentiles::of(h)})
}

const PING: &str = "nbeam/bench/ping";
const PONG: &str = "nbeam/bench/pong";

fn spec(listen: Vec<String>, connect: Vec<String>) -> SessionSpec {
    SessionSpec {
        listen,
        connect,
        lease: DEFAULT_LEASE,
        ..SessionSpec::default()
    }
}

/// Answer every ping until killed.
pub fn pong(listen: &str) -> anyhow::Result<()> {
    let session = open(&spec(vec![listen.to_string()], Vec::new()))?;
    let publisher = session
        .declare_publisher(PONG)
        .express(true)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow!("publisher on {PONG}: {e}"))?;
    let _sub = session
        .declare_subscriber(PING)
        .callback(move |s| {
            let _ = publisher.put(s.payload().to_bytes().into_owned()).wait();
        })
        .wait()
        .map_err(|e| anyhow!("subscriber on {PING}: {e}"))?;
    eprintln!("pong: listening on {listen}");
    loop {
        std::thread::sleep(Duration::from_secs(3600));
    }
}

/// `count` pings, one per `period`; prints the round trips as JSON.
pub fn ping(connect: &str, count: u64, period: Duration) -> anyhow::Result<Value> {
    let session = open(&spec(Vec::new(), vec![connect.to_string()]))?;
    let publisher = session
        .declare_publisher(PING)
        .express(true)
        .congestion_control(CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow!("publisher on {PING}: {e}"))?;
    let sub = session
        .declare_subscriber(PONG)
        .wait()
        .map_err(|e| anyhow!("subscriber on {PONG}: {e}"))?;
    // Wait until the far side answers before timing anything.
    let t0 = Instant::now();
    loop {
        publisher
            .put(u64::MAX.to_le_bytes().to_vec())
            .wait()
            .map_err(|e| anyhow!("put: {e}"))?;
        if sub
            .recv_timeout(Duration::from_millis(100))
            .map_err(|e| anyhow!("{e}"))?
            .is_some()
        {
            break;
        }
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(10),
            "no pong within 10 s from {connect}"
        );
    }
    while sub.try_recv().map_err(|e| anyhow!("{e}"))?.is_some() {}
    let mut h = ns_histogram();
    let mut back = 0u64;
    for i in 0..count {
        let sent = monotonic_ns();
        publisher
            .put(i.to_le_bytes().to_vec())
            .wait()
            .map_err(|e| anyhow!("put: {e}"))?;
        let deadline = Instant::now() + Duration::from_millis(100);
        while let Some(s) = sub.recv_deadline(deadline).map_err(|e| anyhow!("{e}"))? {
            let bytes = s.payload().to_bytes();
            let seq = bytes
                .get(..8)
                .and_then(|b| b.try_into().ok())
                .map(u64::from_le_bytes);
            if seq == Some(i) {
                let _ = h.record((monotonic_ns() - sent).max(1));
                back += 1;
                break;
            }
        }
        let next = sent + (period.as_nanos() as u64);
        let left = next.saturating_sub(monotonic_ns());
        std::thread::sleep(Duration::from_nanos(left));
    }
    Ok(round_trips(count, back, &h))
}

/// The services of the iceoryx2 ping-pong the tunnel carries.
const IOX_PING: &str = "nbeam-bench/ping";
const IOX_PONG: &str = "nbeam-bench/pong";
/// Between looks at a subscriber: the tunnel polls too.
const IOX_POLL: Duration = Duration::from_micros(20);

type IoxService<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<nbeam_shared::ipc::Ipc, T, ()>;

fn iox_service(
    node: &iceoryx2::node::Node<nbeam_shared::ipc::Ipc>,
    name: &str,
) -> anyhow::Result<IoxService<nbeam_shared::samples::Command>> {
    use iceoryx2::prelude::*;
    let service_name = ServiceName::new(name).map_err(|e| anyhow!("{name}: {e:?}"))?;
    let service = node
        .service_builder(&service_name)
        .publish_subscribe::<nbeam_shared::samples::Command>()
        .open_or_create()
        .map_err(|e| anyhow!("{name}: {e:?}"))?;
    Ok(service)
}

/// Answer every iceoryx2 ping (a command sample) with the same sample.
pub fn iox_pong() -> anyhow::Result<()> {
    let node = nbeam_shared::ipc::node("bench-pong")?;
    let ping = iox_service(&node, IOX_PING)?;
    let pong = iox_service(&node, IOX_PONG)?;
    let sub = ping
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let publisher = pong
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    loop {
        while let Some(s) = sub.receive().map_err(|e| anyhow!("{e:?}"))? {
            publisher.send_copy(*s).map_err(|e| anyhow!("{e:?}"))?;
        }
        std::thread::sleep(IOX_POLL);
    }
}

/// `count` iceoryx2 pings one a millisecond; their round trips as JSON.
pub fn iox_ping(count: u64) -> anyhow::Result<Value> {
    let node = nbeam_shared::ipc::node("bench-ping")?;
    let ping = iox_service(&node, IOX_PING)?;
    let pong = iox_service(&node, IOX_PONG)?;
    let publisher = ping
        .publisher_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let sub = pong
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow!("{e:?}"))?;
    let answer = |seq: u64, deadline: Instant| -> anyhow::Result<bool> {
        while Instant::now() < deadline {
            while let Some(s) = sub.receive().map_err(|e| anyhow!("{e:?}"))? {
                if s.seq == seq {
                    return Ok(true);
                }
            }
            std::thread::sleep(IOX_POLL);
        }
        Ok(false)
    };
    let sample = |seq| nbeam_shared::samples::Command {
        seq,
        ..Default::default()
    };
    // Until the tunnels have found each other's services.
    let t0 = Instant::now();
    loop {
        publisher
            .send_copy(sample(u64::MAX))
            .map_err(|e| anyhow!("{e:?}"))?;
        if answer(u64::MAX, Instant::now() + Duration::from_millis(200))? {
            break;
        }
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(20),
            "no iceoryx2 pong within 20 s"
        );
    }
    let mut h = ns_histogram();
    let mut back = 0;
    for i in 0..count {
        let sent = monotonic_ns();
        publisher
            .send_copy(sample(i))
            .map_err(|e| anyhow!("{e:?}"))?;
        if answer(i, Instant::now() + Duration::from_millis(100))? {
            let _ = h.record((monotonic_ns() - sent).max(1));
            back += 1;
        }
        let left = (sent + 1_000_000).saturating_sub(monotonic_ns());
        std::thread::sleep(Duration::from_nanos(left));
    }
    Ok(round_trips(count, back, &h))
}
