//! The pipeline's transport: iceoryx2 services named `<prefix>/<topic>`,
//! each a publish-subscribe service paired with an event service of the same
//! name. A sender publishes then notifies; a loop stage blocks on its one
//! input's listener ([`wait_one`], which allocates nothing), a receiver of
//! several inputs in a WaitSet ([`wait`]); either drains the listener, then
//! takes every waiting sample.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::EventActivation;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::waitset::WaitSetRunResult;

mod stall;

use stall::StallWatch;

/// The inter-process service type of every port.
pub type Ipc = ipc::Service;

/// Topic names under a run's prefix.
pub mod topic {
    pub const MEASUREMENT: &str = "measurement";
    pub const TRUTH: &str = "truth";
    pub const ESTIMATE: &str = "estimate";
    pub const COMMAND: &str = "command";
    pub const STATUS: &str = "status";
    /// Event only: the supervisor's start and stop requests to the plant.
    pub const CONTROL: &str = "control";
}

/// Event ids on the control service.
pub mod control {
    pub const START: usize = 1;
    pub const STOP: usize = 2;
}

/// Service limits; every process opens a service with the same values, and a
/// foreign process must ask for no more than these.
pub mod limits {
    /// Samples a subscriber can hold before the oldest is overwritten.
    pub const SUBSCRIBER_BUFFER: usize = 4096;
    pub const MAX_SUBSCRIBERS: usize = 6;
    pub const MAX_PUBLISHERS: usize = 2;
    pub const MAX_LISTENERS: usize = 6;
    pub const MAX_NOTIFIERS: usize = 4;
    pub const MAX_NODES: usize = 16;
}

/// How long a lossless publisher waits on a full subscriber buffer when its
/// caller has no input timeout to derive a limit from: half the default
/// `pipeline.input_timeout` (5 s), so the stalled reader is named before a
/// downstream stage gives up on its input.
pub const DEFAULT_STALL_LIMIT: Duration = Duration::from_millis(2500);

/// Delivery semantics of a topic's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// A full subscriber buffer drops its oldest sample: a publisher never
    /// waits (real time; losses show as gaps in `seq`).
    Overwrite,
    /// A full subscriber buffer makes the publisher wait: nothing is lost
    /// (lockstep, where no deadline exists). A buffer that stays full for
    /// `stall_limit` fails the send with [`IpcErrorKind::ReaderStalled`],
    /// naming the reader. Only a publisher uses the limit; subscribers and
    /// the service ignore it.
    Lossless { stall_limit: Duration },
}

impl Delivery {
    /// The delivery of a clock mode, with [`DEFAULT_STALL_LIMIT`].
    pub fn for_mode(mode: crate::config::ClockMode) -> Delivery {
        Delivery::for_mode_within(mode, DEFAULT_STALL_LIMIT)
    }

    /// The delivery of a clock mode; in lockstep a reader whose buffer stays
    /// full for `stall_limit` fails the send.
    pub fn for_mode_within(mode: crate::config::ClockMode, stall_limit: Duration) -> Delivery {
        match mode {
            crate::config::ClockMode::Realtime => Delivery::Overwrite,
            crate::config::ClockMode::Lockstep => Delivery::Lossless { stall_limit },
        }
    }

    /// Whether a full buffer drops its oldest sample (iceoryx2's safe overflow).
    pub fn overwrites(self) -> bool {
        self == Delivery::Overwrite
    }
}

/// What kind of transport failure it was, where a caller branches on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IpcErrorKind {
    /// The two sides of a service disagree on the sample type.
    IncompatibleTypes,
    /// The two sides disagree on overflow (the delivery of the clock mode).
    IncompatibleOverflow,
    /// A lossless send gave up on a subscriber whose buffer stayed full
    /// past the stall limit: that reader stopped taking samples.
    ReaderStalled,
    Other,
}

impl From<&PublishSubscribeOpenOrCreateError> for IpcErrorKind {
    fn from(e: &PublishSubscribeOpenOrCreateError) -> IpcErrorKind {
        use PublishSubscribeOpenError as Open;
        match e {
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                Open::IncompatibleTypes,
            ) => IpcErrorKind::IncompatibleTypes,
            PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                Open::IncompatibleOverflowBehavior,
            ) => IpcErrorKind::IncompatibleOverflow,
            _ => IpcErrorKind::Other,
        }
    }
}

/// A transport failure, naming the service and what was being done.
#[derive(Debug, thiserror::Error)]
#[error("service {service}: {action}: {detail}")]
pub struct IpcError {
    pub service: String,
    pub action: &'static str,
    pub detail: String,
    pub kind: IpcErrorKind,
}

impl IpcError {
    pub fn new(service: &str, action: &'static str, detail: impl Debug) -> IpcError {
        IpcError {
            service: service.to_string(),
            action,
            detail: format!("{detail:?}"),
            kind: IpcErrorKind::Other,
        }
    }

    fn opening(service: &str, e: PublishSubscribeOpenOrCreateError) -> IpcError {
        IpcError {
            kind: IpcErrorKind::from(&e),
            ..IpcError::new(service, "open publish-subscribe service", e)
        }
    }
}

/// `<prefix>/<topic>`.
pub fn service_name_of(prefix: &str, topic: &str) -> String {
    format!("{prefix}/{topic}")
}

fn service_name(prefix: &str, topic: &str) -> Result<(String, ServiceName), IpcError> {
    let text = service_name_of(prefix, topic);
    let name = ServiceName::new(&text).map_err(|e| IpcError::new(&text, "invalid name", e))?;
    Ok((text, name))
}

/// An iceoryx2 config file for every process of a run (the supervisor's
/// children inherit it): its own `[global] prefix` and `root-path` make a
/// separate iceoryx2 domain, so several users' pipelines, or several test
/// suites, share one machine without seeing each other's services.
pub const DOMAIN_ENV: &str = "NBEAM_ICEORYX2_CONFIG";

/// Why the domain's config could not be loaded.
#[derive(Debug, thiserror::Error)]
#[error("{DOMAIN_ENV}={path}: {detail} (point it at an iceoryx2 TOML config file, or unset it for the default domain)")]
pub struct DomainError {
    pub path: String,
    pub detail: String,
}

/// Load the domain named by [`DOMAIN_ENV`], if set, as the global config;
/// without it iceoryx2 looks up its config as usual.
pub fn load_domain() -> Result<(), DomainError> {
    let Ok(path) = std::env::var(DOMAIN_ENV) else {
        return Ok(());
    };
    let error = |detail: String| DomainError {
        path: path.clone(),
        detail,
    };
    let file =
        FilePath::new(path.as_bytes()).map_err(|e| error(format!("not a file path: {e:?}")))?;
    Config::setup_global_config_from_file(&file)
        .map(|_| ())
        .map_err(|e| error(format!("{e:?}")))
}

/// Quiet iceoryx2's own logging unless the user asks for it
/// (`IOX2_LOG_LEVEL`): by default every process warns that it loaded no
/// config file. Then load the run's domain; a process that cannot use it
/// must not run in another one, so it stops with the configuration status.
pub fn quiet_logging() {
    set_log_level_from_env_or(LogLevel::Error);
    if let Err(e) = load_domain() {
        eprintln!("{e}");
        std::process::exit(i32::from(crate::exit::Exit::Config.code()));
    }
}

/// A node named after the process's role (or a tool's name).
pub fn node(name: impl AsRef<str>) -> Result<Node<Ipc>, IpcError> {
    let text = name.as_ref();
    let name = NodeName::new(text).map_err(|e| IpcError::new(text, "invalid node name", e))?;
    NodeBuilder::new()
        .name(&name)
        .create::<Ipc>()
        .map_err(|e| IpcError::new(text, "create node", e))
}

/// The publish-subscribe half of a topic.
pub fn open_topic<T: Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    prefix: &str,
    topic: &str,
    delivery: Delivery,
) -> Result<(String, publish_subscribe::PortFactory<Ipc, T, ()>), IpcError> {
    let (text, name) = service_name(prefix, topic)?;
    let service = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(limits::MAX_PUBLISHERS)
        .max_subscribers(limits::MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(limits::SUBSCRIBER_BUFFER)
        .history_size(0)
        .enable_safe_overflow(delivery.overwrites())
        .max_nodes(limits::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::opening(&text, e))?;
    Ok((text, service))
}

/// The event half of a topic.
pub fn open_event(
    node: &Node<Ipc>,
    prefix: &str,
    topic: &str,
) -> Result<(String, event::PortFactory<Ipc>), IpcError> {
    let (text, name) = service_name(prefix, topic)?;
    let service = node
        .service_builder(&name)
        .event()
        .max_listeners(limits::MAX_LISTENERS)
        .max_notifiers(limits::MAX_NOTIFIERS)
        .max_nodes(limits::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::new(&text, "open event service", e))?;
    Ok((text, service))
}

/// The sending end of a topic.
pub struct Outlet<T: Debug + ZeroCopySend + 'static> {
    name: String,
    publisher: Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    /// Lossless only: what gave up on a stalled reader.
    stall: Option<StallWatch>,
    service: publish_subscribe::PortFactory<Ipc, T, ()>,
    _event: event::PortFactory<Ipc>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Outlet<T> {
    pub fn open(
        node: &Node<Ipc>,
        prefix: &str,
        topic: &str,
        delivery: Delivery,
    ) -> Result<Outlet<T>, IpcError> {
        let (name, service) = open_topic::<T>(node, prefix, topic, delivery)?;
        let (_, event) = open_event(node, prefix, topic)?;
        let builder = service.publisher_builder();
        let (builder, stall) = match delivery {
            Delivery::Overwrite => (
                builder.backpressure_strategy(BackpressureStrategy::DiscardData),
                None,
            ),
            Delivery::Lossless { stall_limit } => {
                let watch = StallWatch::new(stall_limit);
                let builder = builder
                    .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                    .set_backpressure_handler(watch.handler());
                (builder, Some(watch))
            }
        };
        let publisher = builder
            .create()
            .map_err(|e| IpcError::new(&name, "create publisher", e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::new(&name, "create notifier", e))?;
        Ok(Outlet {
            name,
            publisher,
            notifier,
            stall,
            service,
            _event: event,
        })
    }

    /// Publish one sample (written in place into shared memory) and wake the
    /// receivers. Lossless: waits while a subscriber's buffer is full, and
    /// fails with [`IpcErrorKind::ReaderStalled`] once it has stayed full for
    /// the stall limit (the other subscribers still get the sample).
    #[inline]
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| IpcError::new(&self.name, "loan sample", e))?;
        if let Err(e) = sample.write_payload(value).send() {
            return Err(self.send_failed(e));
        }
        self.notifier
            .notify()
            .map_err(|e| IpcError::new(&self.name, "notify", e))?;
        Ok(())
    }

    #[cold]
    fn send_failed(&self, e: impl Debug) -> IpcError {
        match self
            .stall
            .as_ref()
            .and_then(|w| w.take().map(|s| (s, w.limit())))
        {
            Some((stall, limit)) => stall::reader_stalled(&self.name, &self.service, stall, limit),
            None => IpcError::new(&self.name, "send sample", e),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

/// The subscribing half of a topic without a listener: its owner looks for
/// samples when it chooses, and the publishers' notifications never reach
/// it, so they cost the loop nothing (the logger, which polls).
pub struct Tap<T: Debug + ZeroCopySend + 'static> {
    name: String,
    subscriber: Subscriber<Ipc, T, ()>,
    _service: publish_subscribe::PortFactory<Ipc, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Tap<T> {
    pub fn open(
        node: &Node<Ipc>,
        prefix: &str,
        topic: &str,
        delivery: Delivery,
    ) -> Result<Tap<T>, IpcError> {
        let (name, service) = open_topic::<T>(node, prefix, topic, delivery)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(limits::SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| IpcError::new(&name, "create subscriber", e))?;
        Ok(Tap {
            name,
            subscriber,
            _service: service,
        })
    }

    /// The next waiting sample, if any (a copy: samples are small).
    #[inline]
    pub fn try_receive(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample)),
            Ok(None) => Ok(None),
            Err(e) => Err(IpcError::new(&self.name, "receive", e)),
        }
    }

    /// Whether a sample is waiting, without taking it.
    #[inline]
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

/// A listener on a topic's event: what a receiver blocks on.
pub fn listener(node: &Node<Ipc>, prefix: &str, topic: &str) -> Result<Listener<Ipc>, IpcError> {
    let (name, event) = open_event(node, prefix, topic)?;
    event
        .listener_builder()
        .create()
        .map_err(|e| IpcError::new(&name, "create listener", e))
}

/// Consume a listener's pending wake-ups, so that the next wait blocks.
#[inline]
pub fn drain(listener: &Listener<Ipc>) {
    // A failed drain shows up as an early wake-up, which every caller
    // tolerates by re-checking its own deadline.
    let _ = listener.try_wait(|_| {});
}

/// The receiving end of a topic: a subscriber and a listener on its event.
pub struct Inlet<T: Debug + ZeroCopySend + 'static> {
    tap: Tap<T>,
    listener: Listener<Ipc>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Inlet<T> {
    pub fn open(
        node: &Node<Ipc>,
        prefix: &str,
        topic: &str,
        delivery: Delivery,
    ) -> Result<Inlet<T>, IpcError> {
        Ok(Inlet {
            tap: Tap::open(node, prefix, topic, delivery)?,
            listener: listener(node, prefix, topic)?,
        })
    }

    /// The next waiting sample, if any (a copy: samples are small).
    #[inline]
    pub fn try_receive(&self) -> Result<Option<T>, IpcError> {
        self.tap.try_receive()
    }

    /// Whether a sample is waiting, without taking it.
    #[inline]
    pub fn has_samples(&self) -> bool {
        self.tap.has_samples()
    }

    pub fn listener(&self) -> &Listener<Ipc> {
        &self.listener
    }

    /// Consume pending wake-ups, so that the next wait blocks.
    #[inline]
    pub fn drain(&self) {
        drain(&self.listener);
    }

    pub fn name(&self) -> &str {
        self.tap.name()
    }
}

/// Why a wait ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// An event arrived or the timeout passed: look at the inputs.
    Checked,
    /// SIGTERM or SIGINT reached this process.
    TerminationRequested,
}

/// Block on a WaitSet until an attached event arrives or `timeout` passes.
/// Attach the listeners first; `drain` must consume their pending events.
pub fn wait(
    waitset: &WaitSet<Ipc>,
    timeout: Duration,
    mut drain: impl FnMut(),
) -> Result<Wake, IpcError> {
    let result = waitset
        .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
        .map_err(|e| IpcError::new("waitset", "wait", e))?;
    drain();
    Ok(match result {
        WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt => {
            Wake::TerminationRequested
        }
        WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => Wake::Checked,
    })
}

/// Longest single block in [`wait_events`] between looks at the termination flag.
const SIGNAL_CHECK: Duration = Duration::from_millis(50);

/// Block on one listener until an event arrives or `timeout` passes, and
/// consume its pending events. Unlike a WaitSet's wait, which collects the
/// triggered attachments into a fresh `Vec` on every wake-up, this allocates
/// nothing.
pub fn wait_one(listener: &Listener<Ipc>, timeout: Duration) -> Result<Wake, IpcError> {
    wait_events(listener, timeout, |_| {})
}

/// [`wait_one`], handing each consumed event to `on_event`. SIGTERM and
/// SIGINT interrupt the socket wait (a receive timeout is never restarted),
/// and the wait never blocks longer than 50 ms between looks at the
/// termination flag.
pub fn wait_events(
    listener: &Listener<Ipc>,
    timeout: Duration,
    mut on_event: impl FnMut(EventActivation),
) -> Result<Wake, IpcError> {
    use iceoryx2_bb_posix::signal::SignalHandler;
    let deadline = crate::clock::monotonic_ns().saturating_add(timeout.as_nanos() as u64);
    loop {
        if SignalHandler::termination_requested() {
            return Ok(Wake::TerminationRequested);
        }
        let left = crate::clock::until(deadline);
        if left.is_zero() {
            return Ok(Wake::Checked);
        }
        // A listener's timeout is a socket timeout in whole microseconds,
        // where 0 means forever.
        let slice = left.min(SIGNAL_CHECK).max(Duration::from_micros(1));
        match listener.timed_wait(&mut on_event, slice) {
            Ok(0) => {}
            Ok(_) => return Ok(Wake::Checked),
            Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => return Err(IpcError::new("listener", "wait", e)),
        }
    }
}

/// A WaitSet that reports SIGTERM and SIGINT as [`Wake::TerminationRequested`].
pub fn waitset() -> Result<WaitSet<Ipc>, IpcError> {
    WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| IpcError::new("waitset", "create", e))
}

/// Attach a listener to a WaitSet.
pub fn attach<'w, 'a>(
    waitset: &'w WaitSet<Ipc>,
    listener: &'a Listener<Ipc>,
) -> Result<WaitSetGuard<'w, 'a, Ipc>, IpcError> {
    waitset
        .attach_notification(listener)
        .map_err(|e| IpcError::new("waitset", "attach listener", e))
}

#[cfg(test)]
mod tests;
