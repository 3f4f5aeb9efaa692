//! The start-up handshake: wait until every role's ports are connected,
//! then tell the plant to start, so no sample is sent before its reader
//! listens.

use std::time::{Duration, Instant};

use iceoryx2::prelude::PortFactory;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use nbeam_shared::ipc::{self, topic, Ipc};
use nbeam_shared::samples::{Command as CommandSample, Estimate, Measurement, PlantTruth};
use nbeam_shared::Role;

use super::launch::Process;

/// Port counts the handshake waits for on one service.
pub struct Expect {
    topic: &'static str,
    publishers: usize,
    subscribers: usize,
    listeners: usize,
}

/// The ports every role opens: the plant publishes measurement and truth and
/// subscribes to command; the estimator turns measurement into estimate; the
/// controller estimate into command; the logger subscribes to all four, and
/// listens to them unless it polls (the counts below include its listeners).
pub const EXPECT: [Expect; 4] = [
    Expect {
        topic: topic::MEASUREMENT,
        publishers: 1,
        subscribers: 2,
        listeners: 2,
    },
    Expect {
        topic: topic::TRUTH,
        publishers: 0,
        subscribers: 1,
        listeners: 1,
    },
    Expect {
        topic: topic::ESTIMATE,
        publishers: 1,
        subscribers: 2,
        listeners: 2,
    },
    Expect {
        topic: topic::COMMAND,
        publishers: 1,
        subscribers: 2,
        listeners: 2,
    },
];

/// The rig's share of a run across hosts: the plant and the rig's bridge,
/// which reads measurement and truth (with a listener each) and publishes
/// command.
pub const RIG: [Expect; 4] = [
    Expect {
        topic: topic::MEASUREMENT,
        publishers: 1,
        subscribers: 1,
        listeners: 1,
    },
    Expect {
        topic: topic::TRUTH,
        publishers: 0,
        subscribers: 1,
        listeners: 1,
    },
    Expect {
        topic: topic::ESTIMATE,
        publishers: 0,
        subscribers: 0,
        listeners: 0,
    },
    Expect {
        topic: topic::COMMAND,
        publishers: 1,
        subscribers: 1,
        listeners: 1,
    },
];

/// Why the handshake did not complete.
#[derive(Debug, thiserror::Error)]
pub enum HandshakeError {
    #[error("the {role} process exited during start-up ({status}); see {log}")]
    Exited {
        role: Role,
        status: String,
        log: String,
    },
    #[error(
        "not every process connected within {timeout:.1} s (pipeline.startup_timeout): {missing}"
    )]
    Timeout { timeout: f64, missing: String },
    #[error("{0}")]
    Ipc(#[from] ipc::IpcError),
    #[error("interrupted during start-up")]
    Interrupted,
}

/// The run's services, as the handshake looks for them.
pub struct Ports<'a> {
    pub prefix: &'a str,
    pub delivery: ipc::Delivery,
    /// The logger waits on events (`event`) rather than polling.
    pub logger_listens: bool,
    /// The ports to wait for: [`EXPECT`], or [`RIG`] on a rig.
    pub expect: &'static [Expect; 4],
}

/// What is connected to one topic: publishers, subscribers, listeners.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Connected {
    pub publishers: usize,
    pub subscribers: usize,
    pub listeners: usize,
}

/// What is still missing, one line per service (empty: everyone is there).
/// `counts` follows [`EXPECT`]'s order of topics.
fn missing(
    expect: &[Expect; 4],
    prefix: &str,
    counts: [Connected; 4],
    logger_listens: bool,
    plant_listening: bool,
) -> Vec<String> {
    let polling_logger = usize::from(!logger_listens);
    let mut missing = Vec::new();
    for (e, c) in expect.iter().zip(counts) {
        let wanted = e.listeners.saturating_sub(polling_logger);
        if c.publishers < e.publishers || c.subscribers < e.subscribers || c.listeners < wanted {
            missing.push(format!(
                "{}: {}/{} publishers, {}/{} subscribers, {}/{} listeners",
                ipc::service_name_of(prefix, e.topic),
                c.publishers,
                e.publishers,
                c.subscribers,
                e.subscribers,
                c.listeners,
                wanted
            ));
        }
    }
    if !plant_listening {
        missing.push(format!(
            "{}: the plant is not listening",
            ipc::service_name_of(prefix, topic::CONTROL)
        ));
    }
    missing
}

/// The supervisor's view of the run's services.
struct Services {
    measurement: publish_subscribe::PortFactory<Ipc, Measurement, ()>,
    truth: publish_subscribe::PortFactory<Ipc, PlantTruth, ()>,
    estimate: publish_subscribe::PortFactory<Ipc, Estimate, ()>,
    command: publish_subscribe::PortFactory<Ipc, CommandSample, ()>,
    events: Vec<event::PortFactory<Ipc>>,
    control: event::PortFactory<Ipc>,
}

impl Services {
    fn open(node: &iceoryx2::node::Node<Ipc>, ports: &Ports) -> Result<Services, ipc::IpcError> {
        let (prefix, delivery) = (ports.prefix, ports.delivery);
        let mut events = Vec::new();
        for e in ports.expect {
            events.push(ipc::open_event(node, prefix, e.topic)?.1);
        }
        Ok(Services {
            measurement: ipc::open_topic(node, prefix, topic::MEASUREMENT, delivery)?.1,
            truth: ipc::open_topic(node, prefix, topic::TRUTH, delivery)?.1,
            estimate: ipc::open_topic(node, prefix, topic::ESTIMATE, delivery)?.1,
            command: ipc::open_topic(node, prefix, topic::COMMAND, delivery)?.1,
            events,
            control: ipc::open_event(node, prefix, topic::CONTROL)?.1,
        })
    }

    fn connected(&self) -> [Connected; 4] {
        let pubsub = [
            self.measurement.dynamic_config().number_of_publishers(),
            self.truth.dynamic_config().number_of_publishers(),
            self.estimate.dynamic_config().number_of_publishers(),
            self.command.dynamic_config().number_of_publishers(),
        ];
        let subs = [
            self.measurement.dynamic_config().number_of_subscribers(),
            self.truth.dynamic_config().number_of_subscribers(),
            self.estimate.dynamic_config().number_of_subscribers(),
            self.command.dynamic_config().number_of_subscribers(),
        ];
        std::array::from_fn(|i| Connected {
            publishers: pubsub[i],
            subscribers: subs[i],
            listeners: self.events[i].dynamic_config().number_of_listeners(),
        })
    }

    fn plant_listening(&self) -> bool {
        self.control.dynamic_config().number_of_listeners() >= 1
    }
}

/// A process that exited during start-up.
fn exited(processes: &mut [Process]) -> Option<HandshakeError> {
    processes.iter_mut().find_map(|p| {
        let status = p.child.try_wait().ok().flatten()?;
        Some(HandshakeError::Exited {
            role: p.role,
            status: status.to_string(),
            log: p.log.display().to_string(),
        })
    })
}

/// Wait until every role's ports are connected, then tell the plant to start.
pub fn handshake(
    node: &iceoryx2::node::Node<Ipc>,
    ports: &Ports,
    processes: &mut [Process],
    timeout: Duration,
    interrupted: &dyn Fn() -> bool,
) -> Result<(), HandshakeError> {
    let services = connected(node, ports, processes, timeout, interrupted)?;
    let control_name = ipc::service_name_of(ports.prefix, topic::CONTROL);
    let notifier = services
        .control
        .notifier_builder()
        .create()
        .map_err(|e| ipc::IpcError::new(&control_name, "create notifier", e))?;
    notifier
        .notify_with_custom_event_id(iceoryx2::prelude::EventId::new(ipc::control::START))
        .map_err(|e| ipc::IpcError::new(&control_name, "notify start", e))?;
    Ok(())
}

/// Wait until every port of `ports.expect` is connected, without starting
/// anything: a rig's share of a run starts when its leader says.
pub fn wait_connected(
    node: &iceoryx2::node::Node<Ipc>,
    ports: &Ports,
    processes: &mut [Process],
    timeout: Duration,
    interrupted: &dyn Fn() -> bool,
) -> Result<(), HandshakeError> {
    connected(node, ports, processes, timeout, interrupted).map(|_| ())
}

fn connected(
    node: &iceoryx2::node::Node<Ipc>,
    ports: &Ports,
    processes: &mut [Process],
    timeout: Duration,
    interrupted: &dyn Fn() -> bool,
) -> Result<Services, HandshakeError> {
    let services = Services::open(node, ports)?;
    let started = Instant::now();
    loop {
        if let Some(e) = exited(processes) {
            return Err(e);
        }
        let missing = missing(
            ports.expect,
            ports.prefix,
            services.connected(),
            ports.logger_listens,
            services.plant_listening(),
        );
        if missing.is_empty() {
            return Ok(services);
        }
        if interrupted() {
            return Err(HandshakeError::Interrupted);
        }
        if started.elapsed() >= timeout {
            return Err(HandshakeError::Timeout {
                timeout: timeout.as_secs_f64(),
                missing: missing.join("; "),
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all(publishers: usize, subscribers: usize, listeners: usize) -> [Connected; 4] {
        [Connected {
            publishers,
            subscribers,
            listeners,
        }; 4]
    }

    #[test]
    fn start_waits_for_every_port_and_the_plant() {
        assert!(missing(&EXPECT, "p", all(1, 2, 2), true, true).is_empty());
        // A polling logger opens no listeners.
        assert!(missing(&EXPECT, "p", all(1, 2, 1), false, true).is_empty());
        let m = missing(&EXPECT, "p", all(1, 2, 1), true, true);
        assert_eq!(m.len(), 3, "{m:?}");
        assert!(m[0].starts_with("p/measurement: 1/1 publishers, 2/2 subscribers, 1/2 listeners"));
        let m = missing(&EXPECT, "p", all(1, 2, 2), true, false);
        assert_eq!(m, vec!["p/control: the plant is not listening".to_string()]);
        // Truth has no publisher to wait for (the plant publishes it only
        // when it simulates), but its subscriber and listener count.
        let m = missing(&EXPECT, "p", all(0, 1, 1), true, true);
        assert_eq!(m.len(), 3, "{m:?}");
        assert!(m.iter().all(|l| !l.starts_with("p/truth")), "{m:?}");
    }
}
