//! One side's bridge between its iceoryx2 topics and the link: a thread per
//! topic and direction, each event-driven. Outbound, an iceoryx2 listener
//! wakes the thread, which puts every waiting sample on the link as a
//! frame; inbound, Zenoh's callback stamps the frame's arrival and hands it
//! to the thread, which passes it through the delay line (when a test asks
//! for one), judges it and publishes it here, waking the readers.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use hdrhistogram::Histogram;
use iceoryx2::prelude::{EventId, ZeroCopySend};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::config::Emulation;
use nbeam_shared::ipc::{self, control, topic};
use nbeam_shared::link::{decode, encode, Frame, Inlet, Rejected, Rejection};
use nbeam_shared::node::Sequenced;
use nbeam_shared::samples::{Command, Described, Measurement, PlantStatus, PlantTruth};

use crate::delay::DelayLine;
use crate::keys;
use crate::report::{Counters, LinkReport};
use crate::session::LinkError;
use nbeam_shared::node::{ns_histogram, Percentiles};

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

/// Periods the rig remembers measurement departure times for.
const BOOK: usize = 1 << 14;

/// When each period's sample passed this side: the rig's departures of
/// measurement k, or the leader's arrivals of it.
struct Book {
    seq: Vec<AtomicU64>,
    at_ns: Vec<AtomicU64>,
}

impl Book {
    fn new() -> Book {
        Book {
            seq: (0..BOOK).map(|_| AtomicU64::new(u64::MAX)).collect(),
            at_ns: (0..BOOK).map(|_| AtomicU64::new(0)).collect(),
        }
    }

    fn put(&self, seq: u64, at_ns: u64) {
        let i = (seq as usize) % BOOK;
        self.at_ns[i].store(at_ns, Ordering::Relaxed);
        self.seq[i].store(seq, Ordering::Release);
    }

    fn get(&self, seq: u64) -> Option<u64> {
        let i = (seq as usize) % BOOK;
        (self.seq[i].load(Ordering::Acquire) == seq).then(|| self.at_ns[i].load(Ordering::Relaxed))
    }
}

/// A sample type that crosses the link: how it is judged on arrival.
pub trait Crossing: Described + Copy + std::fmt::Debug + ZeroCopySend + 'static {
    const TOPIC: &'static str;
    fn seq_of(&self) -> u64;
    fn judge(
        inlet: &mut Inlet,
        frame: &[u8],
        rejected: &mut Rejected,
    ) -> Result<Frame<Self>, Rejection>;
}

macro_rules! sequenced_crossing {
    ($ty:ty, $topic:expr) => {
        impl Crossing for $ty {
            const TOPIC: &'static str = $topic;
            fn seq_of(&self) -> u64 {
                Sequenced::seq(self)
            }
            fn judge(
                inlet: &mut Inlet,
                frame: &[u8],
                _: &mut Rejected,
            ) -> Result<Frame<Self>, Rejection> {
                inlet.accept(frame)
            }
        }
    };
}
sequenced_crossing!(Measurement, topic::MEASUREMENT);
sequenced_crossing!(Command, topic::COMMAND);
sequenced_crossing!(PlantTruth, topic::TRUTH);

impl Crossing for PlantStatus {
    const TOPIC: &'static str = topic::STATUS;
    fn seq_of(&self) -> u64 {
        self.seq
    }
    /// Progress only: form and finiteness, no order (it overwrites).
    fn judge(
        _: &mut Inlet,
        frame: &[u8],
        rejected: &mut Rejected,
    ) -> Result<Frame<Self>, Rejection> {
        match decode::<PlantStatus>(frame) {
            Ok(f) if f.sample.t.is_finite() => Ok(f),
            Ok(f) => {
                rejected.non_finite += 1;
                Err(Rejection::NonFinite {
                    sample: "PlantStatus",
                    seq: f.sample.seq,
                })
            }
            Err(e) => {
                match e {
                    Rejection::TooShort { .. } | Rejection::Length { .. } => {
                        rejected.malformed += 1
                    }
                    _ => rejected.foreign += 1,
                }
                Err(e)
            }
        }
    }
}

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

/// iceoryx2 → link for one topic.
fn outbound<T: Crossing>(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
    let mut end = PumpEnd::default();
    let key = keys::topic(&ctx.spec.run, T::TOPIC);
    let opened = (|| {
        let node = ipc::node(format!("link-out-{}", T::TOPIC)).map_err(|e| e.to_string())?;
        let inlet = ipc::Inlet::<T>::open(&node, &ctx.spec.prefix, T::TOPIC, delivery_of::<T>(ctx))
            .map_err(|e| e.to_string())?;
        let publisher = ctx
            .session
            .declare_publisher(key.clone())
            .express(true)
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| format!("publisher on {key}: {e}"))?;
        Ok::<_, String>((node, inlet, publisher))
    })();
    let Some((_node, inlet, publisher)) = announce(opened, ready, &mut end) else {
        return end;
    };
    let is_command = T::TOPIC == topic::COMMAND;
    let is_measurement = T::TOPIC == topic::MEASUREMENT;
    if is_command {
        end.dwell = Some(ns_histogram());
    }
    let mut buf = Vec::with_capacity(64 + T::DESC.size);
    loop {
        // Once stopped, what is still waiting goes out before the pump ends.
        let last = stopped(ctx);
        loop {
            let sample = match inlet.try_receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    end.error = Some(e.to_string());
                    return end;
                }
            };
            let now = monotonic_ns();
            let seq = sample.seq_of();
            let dwell = if is_command {
                ctx.book
                    .get(seq)
                    .map_or(0, |arrived| now.saturating_sub(arrived))
            } else {
                0
            };
            if let (Some(h), true) = (end.dwell.as_mut(), dwell > 0) {
                let _ = h.record(dwell);
            }
            encode(&sample, dwell, &mut buf);
            if is_measurement {
                ctx.book.put(seq, monotonic_ns());
            }
            if let Err(e) = publisher.put(buf.as_slice()).wait() {
                end.error = Some(format!("put on {key}: {e}"));
                return end;
            }
            Counters::add(&counters.sent, 1);
        }
        if last {
            return end;
        }
        if let Err(e) = wait_listener(inlet.listener(), STOP_CHECK, |_| {}) {
            end.error = Some(e);
            return end;
        }
    }
}

/// Block on a listener for at most `timeout`, handing each event id to
/// `on_event`. Unlike `ipc::wait_events` it leaves the process's
/// termination flag alone (reading it clears it): a bridge's threads stop
/// on their own flag, and the signal stays for the thread that owns it.
fn wait_listener(
    listener: &iceoryx2::port::listener::Listener<ipc::Ipc>,
    timeout: Duration,
    mut on_event: impl FnMut(usize),
) -> Result<(), String> {
    use iceoryx2::port::listener::ListenerWaitError;
    match listener.timed_wait(|e| on_event(e.id.as_value()), timeout) {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(format!("listener wait: {e:?}")),
    }
}

fn delivery_of<T: Crossing>(ctx: &Ctx) -> ipc::Delivery {
    if T::TOPIC == topic::STATUS {
        ipc::Delivery::Overwrite
    } else {
        ctx.spec.delivery
    }
}

type Arrival = (u64, Vec<u8>);

/// Frames an inbound topic holds before it drops (and counts) new ones:
/// four seconds at 1 kHz, far beyond any delay line or stall that leaves
/// the loop alive.
const QUEUE: usize = 4096;

/// A subscriber whose callback stamps each frame and queues it.
fn subscribe(
    ctx: &Ctx,
    topic: &str,
    overflowed: Arc<AtomicU64>,
) -> Result<(zenoh::pubsub::Subscriber<()>, mpsc::Receiver<Arrival>), String> {
    let key = keys::topic(&ctx.spec.run, topic);
    let (tx, rx) = mpsc::sync_channel::<Arrival>(QUEUE);
    let full = overflowed.clone();
    let subscriber = ctx
        .session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let arrival = (monotonic_ns(), sample.payload().to_bytes().into_owned());
            if let Err(mpsc::TrySendError::Full(_)) = tx.try_send(arrival) {
                full.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| format!("subscriber on {key}: {e}"))?;
    Ok((subscriber, rx))
}

/// Sleep until `release_ns` on the monotonic clock, or until the bridge
/// stops.
fn sleep_until(ctx: &Ctx, release_ns: u64) {
    loop {
        let left = release_ns.saturating_sub(monotonic_ns());
        if left == 0 || stopped(ctx) {
            return;
        }
        std::thread::sleep(Duration::from_nanos(left).min(STOP_CHECK));
    }
}

/// link → iceoryx2 for one topic.
fn inbound<T: Crossing>(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
    let mut end = PumpEnd::default();
    let opened = (|| {
        let node = ipc::node(format!("link-in-{}", T::TOPIC)).map_err(|e| e.to_string())?;
        let outlet =
            ipc::Outlet::<T>::open(&node, &ctx.spec.prefix, T::TOPIC, delivery_of::<T>(ctx))
                .map_err(|e| e.to_string())?;
        let (sub, rx) = subscribe(ctx, T::TOPIC, counters.overflowed.clone())?;
        Ok::<_, String>((node, outlet, sub, rx))
    })();
    let Some((_node, outlet, _sub, rx)) = announce(opened, ready, &mut end) else {
        return end;
    };
    let is_command = T::TOPIC == topic::COMMAND;
    let is_measurement = T::TOPIC == topic::MEASUREMENT;
    let gapped = T::TOPIC != topic::STATUS;
    if is_command {
        end.round_trip = Some(ns_histogram());
        end.link = Some(ns_histogram());
    }
    let mut line = ctx.spec.emulation.as_ref().map(DelayLine::new);
    let mut inlet = Inlet::new();
    let mut last_seq: Option<u64> = None;
    let mut last_arrival: Option<u64> = None;
    loop {
        // Once stopped, what already arrived is still delivered (the end
        // marker among it: the link keeps order, so it came before the
        // agent's last word), with no delay.
        let next = if stopped(ctx) {
            line = None;
            match rx.try_recv() {
                Ok(a) => Ok(a),
                Err(_) => break,
            }
        } else {
            rx.recv_timeout(STOP_CHECK)
        };
        let (arrival, bytes) = match next {
            Ok(a) => a,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        if let Some(before) = last_arrival.replace(arrival) {
            let silence = arrival.saturating_sub(before);
            counters
                .longest_silence_ns
                .fetch_max(silence, Ordering::Relaxed);
        }
        if let Some(l) = line.as_mut() {
            match l.admit(arrival) {
                Some(release) => sleep_until(ctx, release),
                None => {
                    Counters::add(&counters.dropped_by_emulation, 1);
                    continue;
                }
            }
        }
        let Ok(frame) = T::judge(&mut inlet, &bytes, &mut end.rejected) else {
            continue;
        };
        let seq = frame.sample.seq_of();
        if gapped {
            if let Some(last) = last_seq {
                let gap = seq.saturating_sub(last + 1);
                counters
                    .longest_gap_periods
                    .fetch_max(gap, Ordering::Relaxed);
            }
            last_seq = Some(seq);
        }
        if let Err(e) = outlet.send(frame.sample) {
            end.error = Some(e.to_string());
            return end;
        }
        let now = monotonic_ns();
        if is_measurement {
            ctx.book.put(seq, now);
        }
        if is_command {
            if let Some(left) = ctx.book.get(seq) {
                let rtt = now.saturating_sub(left);
                record(end.round_trip.as_mut(), rtt);
                record(end.link.as_mut(), rtt.saturating_sub(frame.dwell_ns));
            }
        }
        Counters::add(&counters.delivered, 1);
    }
    // The rejections that `accept` counted.
    let judged = inlet.rejected();
    end.rejected = Rejected {
        malformed: end.rejected.malformed + judged.malformed,
        foreign: end.rejected.foreign + judged.foreign,
        non_finite: end.rejected.non_finite + judged.non_finite,
        stale: end.rejected.stale + judged.stale,
    };
    end
}

fn record(h: Option<&mut Histogram<u64>>, ns: u64) {
    if let Some(h) = h {
        let _ = h.record(ns.max(1));
    }
}

/// Leader: the supervisor's start and stop events go to the rig.
fn control_out(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
    let mut end = PumpEnd::default();
    let key = keys::topic(&ctx.spec.run, topic::CONTROL);
    let opened = (|| {
        let node = ipc::node("link-out-control").map_err(|e| e.to_string())?;
        let listener =
            ipc::listener(&node, &ctx.spec.prefix, topic::CONTROL).map_err(|e| e.to_string())?;
        let publisher = ctx
            .session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| format!("publisher on {key}: {e}"))?;
        Ok::<_, String>((node, listener, publisher))
    })();
    let Some((_node, listener, publisher)) = announce(opened, ready, &mut end) else {
        return end;
    };
    while !stopped(ctx) {
        let mut ids = [0usize; 8];
        let mut n = 0;
        let waited = wait_listener(&listener, STOP_CHECK, |id| {
            if n < ids.len() {
                ids[n] = id;
                n += 1;
            }
        });
        if let Err(e) = waited {
            end.error = Some(e);
            return end;
        }
        for id in &ids[..n] {
            if let Err(e) = publisher.put((*id as u64).to_le_bytes().to_vec()).wait() {
                end.error = Some(format!("put on {key}: {e}"));
                return end;
            }
            Counters::add(&counters.sent, 1);
        }
    }
    end
}

/// Rig: the leader's start and stop events, passed to the plant.
fn control_in(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
    let mut end = PumpEnd::default();
    let name = ipc::service_name_of(&ctx.spec.prefix, topic::CONTROL);
    let opened = (|| {
        let node = ipc::node("link-in-control").map_err(|e| e.to_string())?;
        let (_, service) =
            ipc::open_event(&node, &ctx.spec.prefix, topic::CONTROL).map_err(|e| e.to_string())?;
        let notifier = service
            .notifier_builder()
            .create()
            .map_err(|e| format!("{name}: create notifier: {e:?}"))?;
        let (sub, rx) = subscribe(ctx, topic::CONTROL, counters.overflowed.clone())?;
        Ok::<_, String>((node, service, notifier, sub, rx))
    })();
    let Some((_node, _service, notifier, _sub, rx)) = announce(opened, ready, &mut end) else {
        return end;
    };
    while !stopped(ctx) {
        let bytes = match rx.recv_timeout(STOP_CHECK) {
            Ok((_, b)) => b,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let Some(id) = control_event(&bytes) else {
            end.rejected.malformed += 1;
            continue;
        };
        if let Err(e) = notifier.notify_with_custom_event_id(EventId::new(id)) {
            end.error = Some(format!("{name}: notify: {e:?}"));
            return end;
        }
        Counters::add(&counters.delivered, 1);
    }
    end
}

/// The start or stop event a control frame holds; anything else is `None`.
pub fn control_event(bytes: &[u8]) -> Option<usize> {
    let raw: [u8; 8] = bytes.try_into().ok()?;
    let id = u64::from_le_bytes(raw) as usize;
    [control::START, control::STOP].contains(&id).then_some(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_start_and_stop_cross_as_control_events() {
        let frame = |id: u64| id.to_le_bytes().to_vec();
        assert_eq!(
            control_event(&frame(control::START as u64)),
            Some(control::START)
        );
        assert_eq!(
            control_event(&frame(control::STOP as u64)),
            Some(control::STOP)
        );
        assert_eq!(control_event(&frame(99)), None);
        assert_eq!(control_event(b"\x01"), None);
        assert_eq!(control_event(&[0u8; 9]), None);
    }

    #[test]
    fn the_book_answers_only_for_the_period_it_holds() {
        let b = Book::new();
        b.put(5, 100);
        assert_eq!(b.get(5), Some(100));
        assert_eq!(b.get(5 + BOOK as u64), None);
        b.put(5 + BOOK as u64, 200);
        assert_eq!(b.get(5), None);
    }
}
