//! One side's bridge between its iceoryx2 topics and the link: a thread per
//! topic and direction, each event-driven. Outbound, an iceoryx2 listener
//! wakes the thread, which puts every waiting sample on the link as a
//! frame; inbound, Zenoh's callback stamps the frame's arrival and hands it
//! to the thread, which passes it through the delay line (when a test asks
//! for one), judges it and publishes it here, waking the readers.

mod book;
mod control;
mod crossing;
mod inbound;
mod outbound;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use hdrhistogram::Histogram;
use zenoh::Session;

use nbeam_shared::config::Emulation;
use nbeam_shared::ipc::{self, topic};
use nbeam_shared::link::Rejected;
use nbeam_shared::node::Percentiles;
use nbeam_shared::samples::{Command, Measurement, PlantStatus, PlantTruth};

use crate::report::{Counters, LinkReport};
use crate::session::LinkError;
use book::Book;
pub use control::control_event;
use control::{control_in, control_out};
pub use crossing::Crossing;
use inbound::inbound;
use outbound::outbound;

/// Which side of the link a bridge serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The plant's host: measurement, truth and status go out; command and
    /// the start/stop events come in.
    Rig,
    /// The leader's host: the reverse.
    Leader,
}

impl Side {
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Rig => "rig",
            Side::Leader => "leader",
        }
    }
}

/// Everything a bridge needs to know.
#[derive(Debug, Clone)]
pub struct BridgeSpec {
    pub side: Side,
    /// This host's name.
    pub host: String,
    /// The run's name on the link.
    pub run: String,
    /// The run's iceoryx2 service prefix on this host.
    pub prefix: String,
    pub delivery: ipc::Delivery,
    /// The delay line on what arrives here, if a test asks for one.
    pub emulation: Option<Emulation>,
}

/// How long a pump may take to open its ports.
const OPEN_TIMEOUT: Duration = Duration::from_secs(10);

/// How often a blocked pump looks at the stop flag.
const STOP_CHECK: Duration = Duration::from_millis(20);

/// What a pump hands back when it ends.
#[derive(Default)]
struct PumpEnd {
    rejected: Rejected,
    round_trip: Option<Histogram<u64>>,
    link: Option<Histogram<u64>>,
    dwell: Option<Histogram<u64>>,
    error: Option<String>,
}

struct Pump {
    topic: &'static str,
    counters: Arc<Counters>,
    thread: JoinHandle<PumpEnd>,
}

/// How a pump says its ports are open (or why not).
type ReadyFn = dyn Fn(Result<(), String>);
/// A pump's body.
type PumpFn = Box<dyn FnOnce(&Ctx, &Counters, &ReadyFn) -> PumpEnd + Send>;

/// A running bridge.
pub struct Bridge {
    spec: BridgeSpec,
    stop: Arc<AtomicBool>,
    pumps: Vec<Pump>,
    /// Declared by `start`, kept for the bridge's lifetime.
    _session: Session,
}

struct Ctx {
    spec: BridgeSpec,
    session: Session,
    stop: Arc<AtomicBool>,
    book: Arc<Book>,
}

impl Bridge {
    /// Open every port of this side and start its pumps; returns once every
    /// port exists (so the host's handshake sees them) or one failed.
    pub fn start(session: &Session, spec: BridgeSpec) -> Result<Bridge, LinkError> {
        let ctx = Arc::new(Ctx {
            spec: spec.clone(),
            session: session.clone(),
            stop: Arc::new(AtomicBool::new(false)),
            book: Arc::new(Book::new()),
        });
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
        let mut pumps = Vec::new();
        let mut spawn = |topic: &'static str, f: PumpFn| {
            let counters = Arc::new(Counters::default());
            let (c, k, tx) = (ctx.clone(), counters.clone(), ready_tx.clone());
            let thread = std::thread::Builder::new()
                .name(format!("link-{topic}"))
                .spawn(move || {
                    let ready = move |r| {
                        let _ = tx.send(r);
                    };
                    f(&c, &k, &ready)
                });
            thread.map(|thread| {
                pumps.push(Pump {
                    topic,
                    counters,
                    thread,
                })
            })
        };
        let spawned = match spec.side {
            Side::Rig => [
                spawn(topic::MEASUREMENT, Box::new(outbound::<Measurement>)),
                spawn(topic::TRUTH, Box::new(outbound::<PlantTruth>)),
                spawn(topic::STATUS, Box::new(outbound::<PlantStatus>)),
                spawn(topic::COMMAND, Box::new(inbound::<Command>)),
                spawn(topic::CONTROL, Box::new(control_in)),
            ],
            Side::Leader => [
                spawn(topic::MEASUREMENT, Box::new(inbound::<Measurement>)),
                spawn(topic::TRUTH, Box::new(inbound::<PlantTruth>)),
                spawn(topic::STATUS, Box::new(inbound::<PlantStatus>)),
                spawn(topic::COMMAND, Box::new(outbound::<Command>)),
                spawn(topic::CONTROL, Box::new(control_out)),
            ],
        };
        drop(ready_tx);
        let bridge = Bridge {
            spec,
            stop: ctx.stop.clone(),
            pumps,
            _session: session.clone(),
        };
        if let Some(Err(e)) = spawned.into_iter().find(Result::is_err) {
            bridge.stop();
            return Err(LinkError::zenoh(
                "starting a bridge thread",
                &ctx.spec.run,
                e,
            ));
        }
        for _ in 0..bridge.pumps.len() {
            let failed = match ready_rx.recv_timeout(OPEN_TIMEOUT) {
                Ok(Ok(())) => continue,
                Ok(Err(e)) => e,
                Err(_) => format!(
                    "a pump did not open its ports within {} s",
                    OPEN_TIMEOUT.as_secs()
                ),
            };
            bridge.stop();
            return Err(LinkError::zenoh(
                "opening the bridge",
                &ctx.spec.run,
                failed,
            ));
        }
        Ok(bridge)
    }

    /// Counts so far of topic `topic` (delivered or sent).
    pub fn delivered(&self, topic: &str) -> u64 {
        self.pumps
            .iter()
            .find(|p| p.topic == topic)
            .map_or(0, |p| p.counters.delivered.load(Ordering::Relaxed))
    }

    /// Stop every pump and report what crossed.
    pub fn stop(mut self) -> LinkReport {
        self.stop.store(true, Ordering::Relaxed);
        let pumps = std::mem::take(&mut self.pumps);
        let mut report = LinkReport {
            host: self.spec.host.clone(),
            side: self.spec.side.as_str().to_string(),
            ..LinkReport::default()
        };
        for p in pumps {
            let end = p.thread.join().unwrap_or_else(|_| PumpEnd {
                error: Some("the pump thread panicked".into()),
                ..PumpEnd::default()
            });
            report.topics.push(p.counters.counts(p.topic, end.rejected));
            report.round_trip_us = report
                .round_trip_us
                .or(end.round_trip.as_ref().map(Percentiles::of));
            report.link_us = report.link_us.or(end.link.as_ref().map(Percentiles::of));
            report.dwell_us = report.dwell_us.or(end.dwell.as_ref().map(Percentiles::of));
            if let Some(e) = end.error {
                report.failure.get_or_insert(format!("{}: {e}", p.topic));
            }
        }
        report
    }
}

impl Drop for Bridge {
    /// A bridge dropped without `stop` (an early return) still ends its
    /// pumps; they notice within `STOP_CHECK`.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Say whether a pump's ports opened; on failure its end carries why.
fn announce<V>(opened: Result<V, String>, ready: &ReadyFn, end: &mut PumpEnd) -> Option<V> {
    match opened {
        Ok(v) => {
            ready(Ok(()));
            Some(v)
        }
        Err(e) => {
            ready(Err(e.clone()));
            end.error = Some(e);
            None
        }
    }
}

fn stopped(ctx: &Ctx) -> bool {
    ctx.stop.load(Ordering::Relaxed)
}

fn delivery_of<T: Crossing>(ctx: &Ctx) -> ipc::Delivery {
    if T::TOPIC == topic::STATUS {
        ipc::Delivery::Overwrite
    } else {
        ctx.spec.delivery
    }
}
