//! The run's information for anyone who joins it: `<prefix>/run_info`, one
//! `nbeam::RunInfo` kept as history, published before the start request.
//! A subscriber that connects later receives it on its first look, because
//! the supervisor updates the service's connections while it watches.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::ServiceName;
use iceoryx2::service::port_factory::publish_subscribe;

use nbeam_shared::ipc::{self, limits, Ipc, IpcError};
use nbeam_shared::samples::{Described, RunInfo};

/// The topic's settings, as docs/actuator.md gives them to a joiner.
pub const HISTORY: usize = 1;

pub struct RunInfoBoard {
    name: String,
    publisher: Publisher<Ipc, RunInfo, ()>,
    _service: publish_subscribe::PortFactory<Ipc, RunInfo, ()>,
}

impl RunInfoBoard {
    /// Create the service and publish `info` once.
    pub fn publish(
        node: &iceoryx2::node::Node<Ipc>,
        prefix: &str,
        info: RunInfo,
    ) -> Result<RunInfoBoard, IpcError> {
        let name = ipc::service_name_of(prefix, RunInfo::DESC.topic);
        let service_name =
            ServiceName::new(&name).map_err(|e| IpcError::new(&name, "invalid name", e))?;
        let service = node
            .service_builder(&service_name)
            .publish_subscribe::<RunInfo>()
            .history_size(HISTORY)
            .subscriber_max_buffer_size(limits::SUBSCRIBER_BUFFER)
            .enable_safe_overflow(true)
            .max_publishers(1)
            .max_subscribers(limits::MAX_SUBSCRIBERS)
            .max_nodes(limits::MAX_NODES)
            .create()
            .map_err(|e| IpcError::new(&name, "create publish-subscribe service", e))?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| IpcError::new(&name, "create publisher", e))?;
        publisher
            .send_copy(info)
            .map_err(|e| IpcError::new(&name, "send sample", e))?;
        Ok(RunInfoBoard {
            name,
            publisher,
            _service: service,
        })
    }

    /// Hand the history to subscribers that connected since the last look.
    pub fn refresh(&self) {
        if let Err(e) = self.publisher.update_connections() {
            eprintln!("supervisor: {}: update connections: {e:?}", self.name);
        }
    }
}
