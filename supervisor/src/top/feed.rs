//! The subscriptions of `supervisor top`: one subscriber per health
//! service found and one to each pipeline's `run_info`. Every service is
//! opened without stating attributes and only read: top holds no
//! publisher and no lossless port, so it can never hold a pipeline back.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;

use nbeam_shared::health::{self, SUBSCRIBER_BUFFER};
use nbeam_shared::ipc::{self, Ipc, IpcError};
use nbeam_shared::samples::{Described, Health, RunInfo};
use nbeam_shared::Role;

use super::discover;
use super::snapshot::{Observed, PipelineObs};

/// How long a pipeline stays on screen once none of its processes
/// publishes health any more.
const LINGER: Duration = Duration::from_secs(10);

/// A subscriber and the service it keeps open.
struct Reader<T: std::fmt::Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<Ipc, T, ()>,
    service: publish_subscribe::PortFactory<Ipc, T, ()>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Reader<T> {
    fn open(node: &Node<Ipc>, name: &str) -> Result<Reader<T>, IpcError> {
        let service_name =
            ServiceName::new(name).map_err(|e| IpcError::new(name, "invalid name", e))?;
        let service = node
            .service_builder(&service_name)
            .publish_subscribe::<T>()
            .open()
            .map_err(|e| IpcError::new(name, "open publish-subscribe service", e))?;
        let buffer = service
            .static_config()
            .subscriber_max_buffer_size()
            .min(SUBSCRIBER_BUFFER);
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|e| IpcError::new(name, "create subscriber", e))?;
        Ok(Reader {
            subscriber,
            service,
        })
    }

    /// Hand every waiting sample to `f`, oldest first.
    fn drain(&self, mut f: impl FnMut(T)) {
        while let Ok(Some(sample)) = self.subscriber.receive() {
            f(*sample);
        }
    }

    fn has_publisher(&self) -> bool {
        self.service.dynamic_config().number_of_publishers() > 0
    }
}

/// One pipeline's readers and what they gave.
struct PipelineFeed {
    obs: PipelineObs,
    health: [Option<Reader<Health>>; 4],
    run_info: Option<Reader<RunInfo>>,
    /// Since when no health service of it has had a publisher.
    silent_since: Option<Instant>,
}

/// Every pipeline followed.
pub struct Feeds {
    node: Node<Ipc>,
    filter: Option<String>,
    pipelines: BTreeMap<String, PipelineFeed>,
}

fn index(role: Role) -> usize {
    health::role_index(role) as usize
}

impl Feeds {
    /// A node of its own in the domain this process uses.
    pub fn new(filter: Option<String>) -> Result<Feeds, IpcError> {
        Ok(Feeds {
            node: ipc::node("top")?,
            filter,
            pipelines: BTreeMap::new(),
        })
    }

    /// Whether SIGTERM or SIGINT reached this process.
    pub fn interrupted(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    pub fn is_empty(&self) -> bool {
        self.pipelines.is_empty()
    }

    /// Subscribe to the health services that appeared, retry `run_info`
    /// where it is missing, and forget pipelines silent for [`LINGER`].
    pub fn discover(&mut self) -> Result<(), IpcError> {
        let found = discover::health_services(self.filter.as_deref())?;
        for (prefix, roles) in found {
            let feed = self
                .pipelines
                .entry(prefix.clone())
                .or_insert_with(|| PipelineFeed {
                    obs: PipelineObs::new(&prefix),
                    health: Default::default(),
                    run_info: None,
                    silent_since: None,
                });
            for role in roles {
                let i = index(role);
                if feed.health[i].is_none() {
                    let name = health::service_name(&prefix, role);
                    // A service that cannot be opened now (going away, or
                    // of another layout) is tried again on the next look.
                    if let Ok(reader) = Reader::open(&self.node, &name) {
                        feed.health[i] = Some(reader);
                        feed.obs
                            .process_mut(role)
                            .get_or_insert_with(Observed::default);
                    }
                }
            }
            if feed.run_info.is_none() {
                let name = ipc::service_name_of(&prefix, RunInfo::DESC.topic);
                feed.run_info = Reader::open(&self.node, &name).ok();
            }
        }
        self.forget_silent();
        Ok(())
    }

    fn forget_silent(&mut self) {
        let now = Instant::now();
        self.pipelines.retain(|_, feed| {
            let publishing = feed.health.iter().flatten().any(Reader::has_publisher);
            if publishing {
                feed.silent_since = None;
                return true;
            }
            let since = *feed.silent_since.get_or_insert(now);
            now.duration_since(since) < LINGER
        });
    }

    /// Take every waiting report and run information.
    pub fn poll(&mut self) {
        for feed in self.pipelines.values_mut() {
            for role in Role::ALL {
                if let Some(reader) = &feed.health[index(role)] {
                    let obs = feed
                        .obs
                        .process_mut(role)
                        .get_or_insert_with(Observed::default);
                    reader.drain(|h| obs.push(h));
                }
            }
            if let Some(reader) = &feed.run_info {
                reader.drain(|info| feed.obs.run_info = Some(info));
            }
        }
    }

    /// Whether every process followed has given what a snapshot needs: two
    /// reports (for its CPU share), or its last one.
    pub fn settled(&self) -> bool {
        self.pipelines.values().all(|feed| {
            feed.obs.processes.iter().flatten().all(|o| match o.latest {
                None => false,
                Some(h) => o.previous.is_some() || h.flags & nbeam_shared::samples::FLAG_END != 0,
            })
        })
    }

    /// What has been observed, pipeline by pipeline (sorted by prefix).
    pub fn observed(&self) -> Vec<PipelineObs> {
        self.pipelines.values().map(|f| f.obs.clone()).collect()
    }
}
