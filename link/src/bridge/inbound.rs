//! link → iceoryx2: Zenoh's callback stamps each frame's arrival and
//! queues it; the pump passes it through the delay line (when a test asks
//! for one), judges it and publishes it here, waking the readers.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use hdrhistogram::Histogram;
use zenoh::Wait;

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{self, topic};
use nbeam_shared::link::Inlet;
use nbeam_shared::node::ns_histogram;

use super::{announce, delivery_of, stopped, Crossing, Ctx, PumpEnd, ReadyFn, STOP_CHECK};
use crate::delay::DelayLine;
use crate::keys;
use crate::report::Counters;

type Arrival = (u64, Vec<u8>);

/// Frames an inbound topic holds before it drops (and counts) new ones:
/// four seconds at 1 kHz, far beyond any delay line or stall that leaves
/// the loop alive.
const QUEUE: usize = 4096;

/// A subscriber whose callback stamps each frame and queues it.
pub(super) fn subscribe(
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
pub(super) fn inbound<T: Crossing>(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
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
        let Ok(frame) = T::judge(&mut inlet, &bytes) else {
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
    end.rejected = inlet.rejected();
    end
}

fn record(h: Option<&mut Histogram<u64>>, ns: u64) {
    if let Some(h) = h {
        let _ = h.record(ns.max(1));
    }
}
