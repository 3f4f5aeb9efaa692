//! The supervisor's start and stop events across the link: the leader's
//! listened to and put on the link, the rig's notified to the plant.

use std::sync::mpsc;

use iceoryx2::prelude::EventId;
use zenoh::qos::CongestionControl;
use zenoh::Wait;

use nbeam_shared::ipc::{self, control, topic};

use super::inbound::subscribe;
use super::outbound::wait_listener;
use super::{announce, stopped, Ctx, PumpEnd, ReadyFn, STOP_CHECK};
use crate::keys;
use crate::report::Counters;

/// Leader: the supervisor's start and stop events go to the rig.
pub(super) fn control_out(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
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
pub(super) fn control_in(ctx: &Ctx, counters: &Counters, ready: &ReadyFn) -> PumpEnd {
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
}
