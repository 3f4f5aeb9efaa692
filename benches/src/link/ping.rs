//! Plain Zenoh on the link: an 8-byte ping every period from the operator's
//! side, answered from the rig in Zenoh's callback; its round trip is what
//! the bridge's two crossings are compared with.

use std::time::{Duration, Instant};

use anyhow::{anyhow, Context};
use serde_json::{json, Value};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use nbeam_link::session::{open, SessionSpec, DEFAULT_LEASE};
use nbeam_shared::clock::monotonic_ns;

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
    let mut h = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)
        .context("histogram")?;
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
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    Ok(json!({
        "sent": count,
        "back": back,
        "round_trip_us": {"p50": us(0.5), "p99": us(0.99), "p999": us(0.999), "max": h.max() as f64 / 1000.0},
    }))
}
