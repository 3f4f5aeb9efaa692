//! A lossless publisher's watch on a reader that stops taking samples.
//!
//! A lossless publisher waits while a subscriber's buffer is full. iceoryx2
//! calls the publisher's backpressure handler only then, so a send into
//! buffers with room never reaches it. The handler keeps retrying until the
//! buffer has stayed full for the stall limit, then gives up on that reader
//! and records which one it was; the failed send turns the record into an
//! error that names the reader's node, so the run ends on the real cause
//! instead of downstream stages timing out on a producer that is blocked.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;

use super::{limits, Ipc, IpcError, IpcErrorKind};

/// The reader a send gave up on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Stall {
    /// The iceoryx2 id of the subscriber port whose buffer stayed full.
    receiver_port_id: u128,
    /// How long it stayed full during the failed send.
    elapsed: Duration,
}

/// The limit, and the last stall the handler gave up on.
pub(super) struct StallWatch {
    limit: Duration,
    last: Arc<Mutex<Option<Stall>>>,
}

impl StallWatch {
    pub(super) fn new(limit: Duration) -> StallWatch {
        StallWatch {
            limit,
            last: Arc::new(Mutex::new(None)),
        }
    }

    /// The publisher's backpressure handler: retry within the limit, then
    /// discard the sample for that reader, record it, and fail the send.
    pub(super) fn handler(
        &self,
    ) -> impl Fn(&BackpressureInfo) -> BackpressureAction + Send + 'static {
        let (limit, last) = (self.limit, Arc::clone(&self.last));
        move |info: &BackpressureInfo| {
            if info.elapsed_time < limit {
                return BackpressureAction::Retry;
            }
            let stall = Stall {
                receiver_port_id: info.receiver_port_id,
                elapsed: info.elapsed_time,
            };
            // A poisoned lock still holds a usable record.
            *last.lock().unwrap_or_else(|p| p.into_inner()) = Some(stall);
            BackpressureAction::DiscardDataAndFail
        }
    }

    /// The stall that failed the last send, if one did.
    pub(super) fn take(&self) -> Option<Stall> {
        self.last.lock().unwrap_or_else(|p| p.into_inner()).take()
    }

    pub(super) fn limit(&self) -> Duration {
        self.limit
    }
}

/// Who a subscriber port belongs to, as far as the service knows.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Reader {
    /// Its node's name, and whether that node's process is still alive.
    Node { name: String, alive: bool },
    /// The subscriber is listed but its node is not (or cannot be read).
    UnknownNode,
    /// The subscriber has left the service since.
    Gone,
}

fn reader_of<T: std::fmt::Debug + ZeroCopySend + 'static>(
    service: &publish_subscribe::PortFactory<Ipc, T, ()>,
    port_id: u128,
) -> Reader {
    let mut node_id = None;
    service.dynamic_config().list_subscribers(|s| {
        if s.subscriber_id.value() == port_id {
            node_id = Some(s.node_id);
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    let Some(node_id) = node_id else {
        return Reader::Gone;
    };
    let mut reader = Reader::UnknownNode;
    let _ = service.nodes(|state| {
        if *state.node_id() != node_id {
            return CallbackProgression::Continue;
        }
        let (details, alive) = match &state {
            NodeState::Alive(v) => (v.details().clone(), true),
            NodeState::Dead(v) => (v.details().clone(), false),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => (None, false),
        };
        if let Some(name) = details.map(|d| d.name().as_str().to_string()) {
            reader = Reader::Node { name, alive };
        }
        CallbackProgression::Stop
    });
    reader
}

/// The error of a send that gave up on a stalled reader.
pub(super) fn reader_stalled<T: std::fmt::Debug + ZeroCopySend + 'static>(
    name: &str,
    service: &publish_subscribe::PortFactory<Ipc, T, ()>,
    stall: Stall,
    limit: Duration,
) -> IpcError {
    let who = match reader_of(service, stall.receiver_port_id) {
        Reader::Node { name, alive: true } => format!("node \"{name}\""),
        Reader::Node { name, alive: false } => format!("node \"{name}\" (its process is dead)"),
        Reader::UnknownNode => "a node that cannot be found".to_string(),
        Reader::Gone => "a node that has left the service since".to_string(),
    };
    IpcError {
        service: name.to_string(),
        action: "send sample",
        detail: format!(
            "the subscriber of {who} (port {:#x}) has taken no sample for at least {:.3} s: its \
             buffer of {} samples stayed full that long, past the stall limit of {:.3} s; this \
             sample was not delivered to it",
            stall.receiver_port_id,
            stall.elapsed.as_secs_f64(),
            limits::SUBSCRIBER_BUFFER,
            limit.as_secs_f64()
        ),
        kind: IpcErrorKind::ReaderStalled,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(elapsed: Duration) -> BackpressureInfo {
        BackpressureInfo {
            service_id: 1,
            sender_port_id: 2,
            receiver_port_id: 3,
            retries: 10,
            elapsed_time: elapsed,
        }
    }

    #[test]
    fn the_handler_retries_within_the_limit_and_records_the_reader_past_it() {
        let watch = StallWatch::new(Duration::from_millis(100));
        let handler = watch.handler();
        assert_eq!(
            handler(&info(Duration::from_millis(99))),
            BackpressureAction::Retry
        );
        assert_eq!(watch.take(), None);
        let past = Duration::from_millis(100);
        assert_eq!(handler(&info(past)), BackpressureAction::DiscardDataAndFail);
        let stall = Stall {
            receiver_port_id: 3,
            elapsed: past,
        };
        assert_eq!(watch.take(), Some(stall));
        assert_eq!(watch.take(), None, "a record answers one failed send");
    }
}
