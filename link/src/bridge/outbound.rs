//! iceoryx2 → link: an iceoryx2 listener wakes the pump, which puts every
//! waiting sample on the link as a frame.

use std::time::Duration;

use zenoh::qos::CongestionControl;
use zenoh::Wait;

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{self, topic};
use nbeam_shared::link::encode;
use nbeam_shared::node::ns_histogram;

use super::{announce, delivery_of, stopped, Crossing, Ctx, PumpEnd, ReadyFn, STOP_CHECK};
use crate::keys;
use crate::report::Counters;

/// iceoryx2 → link for one topic.
pub(super) fn outbound<T: Crossing>(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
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
pub(super) fn wait_listener(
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
