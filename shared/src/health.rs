//! Every process's health report: one [`Health`] sample about once a second
//! on `<prefix>/health/<role>`, for `supervisor top` and any other observer.
//!
//! A [`HealthMeter`] collects what a process measures while it works: the
//! handling time of each sample and, for the plant, loop latency, tick
//! lateness and deadline misses, into histograms made once at start. Its
//! [`report`](HealthMeter::report) turns the current window into a sample
//! and starts the next window; neither recording nor reporting allocates, so
//! both may sit on a loop's hot path. A [`HealthOutlet`] publishes the
//! reports. The service keeps the latest one as history and overwrites when
//! a reader falls behind, so a late subscriber still gets a report and a
//! reader never holds the process back; a failed send is counted, never an
//! error, because health must never fail or slow the loop.
//!
//! ```no_run
//! use nbeam_shared::clock::monotonic_ns;
//! use nbeam_shared::health::{HealthMeter, HealthOutlet};
//! use nbeam_shared::{ipc, Role};
//!
//! # fn main() -> anyhow::Result<()> {
//! # let (prefix, restarts) = ("nbeam/adaptive/1-0-0", 0);
//! let node = ipc::node(Role::Logger)?;
//! // `restarts` is the process's `--restarts` argument (NodeArgs::restarts).
//! let mut meter = HealthMeter::new(Role::Logger, restarts);
//! let mut outlet = HealthOutlet::open_or_warn(&node, prefix, Role::Logger);
//! loop {
//!     let taken = monotonic_ns();
//!     let n = 3; // ... handle a batch of samples ...
//!     let now = monotonic_ns();
//!     // `n` samples, each taking its share of the batch's time.
//!     meter.record_handling((now - taken) / n, n);
//!     if let Some(out) = outlet.as_mut() {
//!         out.publish_due(&mut meter, now);
//!     }
//! #   break;
//! }
//! // The last report says the process is ending on purpose.
//! if let Some(out) = outlet.as_mut() {
//!     out.publish(&meter.final_report(monotonic_ns()));
//! }
//! # Ok(())
//! # }
//! ```

use hdrhistogram::Histogram;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;

use crate::ipc::{self, limits, Ipc, IpcError};
use crate::role::Role;
use crate::samples::{Health, FLAG_END};

/// How often a process reports: the length of a full window.
pub const REPORT_PERIOD_NS: u64 = 1_000_000_000;

/// The topic under a run's prefix; each role's service is `health/<role>`.
pub const TOPIC: &str = "health";

/// The service's history: a subscriber that connects receives the latest
/// report with the publisher's next send.
pub const HISTORY: usize = 1;

/// Reports a subscriber can hold before the oldest is overwritten: health
/// readers want the latest, not every report.
pub const SUBSCRIBER_BUFFER: usize = 4;

/// Largest value a health histogram resolves (10 s); longer times saturate.
const HISTOGRAM_MAX_NS: u64 = 10_000_000_000;

/// `<prefix>/health/<role>`.
pub fn service_name(prefix: &str, role: Role) -> String {
    ipc::service_name_of(prefix, &format!("{TOPIC}/{role}"))
}

/// The run prefix and role of a health service's name, if it is one.
pub fn parse_service_name(name: &str) -> Option<(&str, Role)> {
    let (rest, role) = name.rsplit_once('/')?;
    let prefix = rest.strip_suffix(TOPIC)?.strip_suffix('/')?;
    if prefix.is_empty() {
        return None;
    }
    Some((prefix, role.parse().ok()?))
}

/// `Health::role` of `role`: its index in [`Role::ALL`].
pub fn role_index(role: Role) -> u32 {
    Role::ALL.iter().position(|r| *r == role).unwrap_or(0) as u32
}

/// The role `Health::role` names, if any.
pub fn role_of(index: u32) -> Option<Role> {
    Role::ALL.get(index as usize).copied()
}

use crate::clock::process_cpu_ns;

/// A histogram of one window: 1 ns to 10 s, 2 significant digits (about
/// 30 KiB), enough for percentiles on a screen.
fn window_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, HISTOGRAM_MAX_NS, 2).expect("static histogram bounds are valid")
}

fn quantile(h: &Histogram<u64>, q: f64) -> u64 {
    if h.is_empty() {
        0
    } else {
        h.value_at_quantile(q)
    }
}

/// What one process measures for its health reports, window by window.
pub struct HealthMeter {
    role: Role,
    restarts: u32,
    seq: u64,
    window_start_ns: u64,
    next_due_ns: u64,
    handled: u64,
    handled_window: u64,
    periods: u64,
    deadline_misses: u64,
    deadline_misses_window: u64,
    handling: Histogram<u64>,
    loop_latency: Histogram<u64>,
    tick_lateness: Histogram<u64>,
}

impl HealthMeter {
    /// A meter for `role`, restarted `restarts` times in this run (the
    /// process's `--restarts`); its first window starts now.
    pub fn new(role: Role, restarts: u32) -> HealthMeter {
        HealthMeter::starting_at(role, restarts, crate::clock::monotonic_ns())
    }

    /// [`new`](HealthMeter::new) with the first window starting at `now_ns`.
    pub fn starting_at(role: Role, restarts: u32, now_ns: u64) -> HealthMeter {
        HealthMeter {
            role,
            restarts,
            seq: 0,
            window_start_ns: now_ns,
            next_due_ns: now_ns.saturating_add(REPORT_PERIOD_NS),
            handled: 0,
            handled_window: 0,
            periods: 0,
            deadline_misses: 0,
            deadline_misses_window: 0,
            handling: window_histogram(),
            loop_latency: window_histogram(),
            tick_lateness: window_histogram(),
        }
    }

    /// `n` samples were handled, each in `ns` (input taken to output
    /// published); for a batch, pass the batch's time divided by `n`.
    #[inline]
    pub fn record_handling(&mut self, ns: u64, n: u64) {
        if n == 0 {
            return;
        }
        self.handled += n;
        self.handled_window += n;
        let _ = self.handling.record_n(ns.min(HISTOGRAM_MAX_NS), n);
    }

    /// Plant: one period ran; `missed` when its command missed the deadline.
    #[inline]
    pub fn record_period(&mut self, missed: bool) {
        self.periods += 1;
        let m = u64::from(missed);
        self.deadline_misses += m;
        self.deadline_misses_window += m;
    }

    /// Plant: command `k` arrived `ns` after measurement `k` was sent.
    #[inline]
    pub fn record_loop_latency(&mut self, ns: u64) {
        self.loop_latency.saturating_record(ns);
    }

    /// Plant: a tick began `ns` after it was scheduled (real time).
    #[inline]
    pub fn record_tick_lateness(&mut self, ns: u64) {
        self.tick_lateness.saturating_record(ns);
    }

    /// Whether a report is due: a second after the previous one.
    #[inline]
    pub fn due(&self, now_ns: u64) -> bool {
        now_ns >= self.next_due_ns
    }

    /// The report of the window ending at `now_ns`; the next window starts
    /// there. Allocates nothing.
    pub fn report(&mut self, now_ns: u64) -> Health {
        let is_plant = self.role == Role::Plant;
        let plant = |v: u64| if is_plant { v } else { 0 };
        let health = Health {
            seq: self.seq,
            stamp_ns: now_ns,
            window_ns: now_ns.saturating_sub(self.window_start_ns),
            handled: self.handled,
            handled_window: self.handled_window,
            handling_p50_ns: quantile(&self.handling, 0.5),
            handling_p99_ns: quantile(&self.handling, 0.99),
            cpu_ns: process_cpu_ns(),
            periods: plant(self.periods),
            loop_latency_p50_ns: plant(quantile(&self.loop_latency, 0.5)),
            loop_latency_p99_ns: plant(quantile(&self.loop_latency, 0.99)),
            tick_lateness_p99_ns: plant(quantile(&self.tick_lateness, 0.99)),
            deadline_misses: plant(self.deadline_misses),
            deadline_misses_window: plant(self.deadline_misses_window),
            restarts: self.restarts,
            role: role_index(self.role),
            flags: 0,
            _pad: 0,
        };
        self.start_window(now_ns);
        health
    }

    /// The last report, as the process exits: [`report`](HealthMeter::report)
    /// with `FLAG_END`.
    pub fn final_report(&mut self, now_ns: u64) -> Health {
        Health {
            flags: FLAG_END,
            ..self.report(now_ns)
        }
    }

    fn start_window(&mut self, now_ns: u64) {
        self.seq += 1;
        self.window_start_ns = now_ns;
        self.next_due_ns = now_ns.saturating_add(REPORT_PERIOD_NS);
        self.handled_window = 0;
        self.deadline_misses_window = 0;
        // reset() zeroes the counts in place: no allocation.
        self.handling.reset();
        self.loop_latency.reset();
        self.tick_lateness.reset();
    }
}

/// The publishing end of a process's health service.
pub struct HealthOutlet {
    name: String,
    publisher: Publisher<Ipc, Health, ()>,
    failed_sends: u64,
    _service: HealthService,
}

type HealthService = publish_subscribe::PortFactory<Ipc, Health, ()>;

/// Open (or create) `<prefix>/health/<role>`: history 1, safe overflow, no
/// event service. Its name, for errors, and the service.
fn open_service(
    node: &Node<Ipc>,
    prefix: &str,
    role: Role,
) -> Result<(String, HealthService), IpcError> {
    let name = service_name(prefix, role);
    let service_name =
        ServiceName::new(&name).map_err(|e| IpcError::new(&name, "invalid name", e))?;
    let service = node
        .service_builder(&service_name)
        .publish_subscribe::<Health>()
        .history_size(HISTORY)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .enable_safe_overflow(true)
        // Room for a restarted process whose predecessor's port is not
        // yet cleaned up.
        .max_publishers(limits::MAX_PUBLISHERS)
        .max_subscribers(limits::MAX_SUBSCRIBERS)
        .max_nodes(limits::MAX_NODES)
        .open_or_create()
        .map_err(|e| IpcError::new(&name, "open publish-subscribe service", e))?;
    Ok((name, service))
}

/// A reader of one role's health reports, for a process of the run (the
/// logger's live stream); `supervisor top` opens the services it finds.
pub struct HealthInlet {
    subscriber: iceoryx2::port::subscriber::Subscriber<Ipc, Health, ()>,
    _service: HealthService,
}

impl HealthInlet {
    /// Subscribe to `<prefix>/health/<role>`, creating it if its process
    /// has not yet.
    pub fn open(node: &Node<Ipc>, prefix: &str, role: Role) -> Result<HealthInlet, IpcError> {
        let (name, service) = open_service(node, prefix, role)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| IpcError::new(&name, "create subscriber", e))?;
        Ok(HealthInlet {
            subscriber,
            _service: service,
        })
    }

    /// The next report waiting, if any; a failed receive reads as none.
    pub fn try_receive(&self) -> Option<Health> {
        self.subscriber
            .receive()
            .ok()
            .flatten()
            .map(|s| *s.payload())
    }
}

impl HealthOutlet {
    /// Open (or create) `<prefix>/health/<role>` and its publisher: history
    /// 1, safe overflow, no event service.
    pub fn open(node: &Node<Ipc>, prefix: &str, role: Role) -> Result<HealthOutlet, IpcError> {
        let (name, service) = open_service(node, prefix, role)?;
        let publisher = service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| IpcError::new(&name, "create publisher", e))?;
        Ok(HealthOutlet {
            name,
            publisher,
            failed_sends: 0,
            _service: service,
        })
    }

    /// [`open`](HealthOutlet::open), or `None` after a warning on stderr: a
    /// process without health reports still runs.
    pub fn open_or_warn(node: &Node<Ipc>, prefix: &str, role: Role) -> Option<HealthOutlet> {
        match HealthOutlet::open(node, prefix, role) {
            Ok(outlet) => Some(outlet),
            Err(e) => {
                eprintln!("{role}: no health reports: {e}; continuing without them");
                None
            }
        }
    }

    /// Publish one report; a failure is counted ([`failed_sends`]) and
    /// otherwise ignored. Returns whether it was sent.
    ///
    /// [`failed_sends`]: HealthOutlet::failed_sends
    pub fn publish(&mut self, health: &Health) -> bool {
        let sent = self
            .publisher
            .loan_uninit()
            .is_ok_and(|sample| sample.write_payload(*health).send().is_ok());
        self.failed_sends += u64::from(!sent);
        sent
    }

    /// Publish the meter's report if one is due at `now_ns`.
    #[inline]
    pub fn publish_due(&mut self, meter: &mut HealthMeter, now_ns: u64) {
        if meter.due(now_ns) {
            let health = meter.report(now_ns);
            self.publish(&health);
        }
    }

    /// Reports that could not be sent.
    pub fn failed_sends(&self) -> u64 {
        self.failed_sends
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    /// Two significant digits: a percentile is within 1 % of the value.
    fn near(got: u64, want: u64) -> bool {
        got.abs_diff(want) * 100 <= want
    }

    #[test]
    fn a_report_is_due_once_a_second() {
        let mut m = HealthMeter::starting_at(Role::Estimator, 0, 10 * S);
        assert!(!m.due(10 * S));
        assert!(!m.due(11 * S - 1));
        assert!(m.due(11 * S));
        let r = m.report(11 * S + 5);
        assert_eq!((r.seq, r.window_ns), (0, S + 5));
        assert!(!m.due(12 * S));
        assert!(m.due(12 * S + 5));
        assert_eq!(m.report(12 * S + 5).seq, 1);
    }

    #[test]
    fn the_window_resets_and_the_totals_do_not() {
        let mut m = HealthMeter::starting_at(Role::Controller, 2, 0);
        for ns in 1..=100 {
            m.record_handling(ns * 1000, 1);
        }
        let r = m.report(S);
        assert_eq!((r.handled, r.handled_window), (100, 100));
        assert!(near(r.handling_p50_ns, 50_000), "{r:?}");
        assert!(near(r.handling_p99_ns, 99_000), "{r:?}");
        assert_eq!((r.restarts, r.role, r.flags), (2, 2, 0));
        let r = m.report(2 * S);
        assert_eq!((r.handled, r.handled_window), (100, 0));
        assert_eq!((r.handling_p50_ns, r.handling_p99_ns), (0, 0));
    }

    #[test]
    fn a_batch_counts_each_of_its_samples() {
        let mut m = HealthMeter::starting_at(Role::Logger, 0, 0);
        m.record_handling(2_000, 5);
        m.record_handling(1_000, 0);
        let r = m.report(S);
        assert_eq!((r.handled, r.handled_window), (5, 5));
        assert!(near(r.handling_p99_ns, 2_000), "{r:?}");
        assert_eq!(r.role, 3);
    }

    #[test]
    fn only_the_plant_reports_periods_latency_and_misses() {
        for role in [Role::Plant, Role::Estimator] {
            let mut m = HealthMeter::starting_at(role, 0, 0);
            for k in 0..10 {
                m.record_period(k % 5 == 0);
                m.record_loop_latency(30_000);
                m.record_tick_lateness(4_000);
            }
            let r = m.report(S);
            let plant = role == Role::Plant;
            assert_eq!(r.periods, if plant { 10 } else { 0 }, "{role}");
            assert_eq!(r.deadline_misses, if plant { 2 } else { 0 }, "{role}");
            assert_eq!(r.deadline_misses_window, r.deadline_misses, "{role}");
            assert!(near(r.loop_latency_p99_ns, if plant { 30_000 } else { 0 }));
            assert!(near(r.tick_lateness_p99_ns, if plant { 4_000 } else { 0 }));
            let r = m.report(2 * S);
            assert_eq!(r.deadline_misses, if plant { 2 } else { 0 }, "{role}");
            assert_eq!((r.deadline_misses_window, r.loop_latency_p99_ns), (0, 0));
        }
    }

    #[test]
    fn the_last_report_carries_the_end_flag() {
        let mut m = HealthMeter::starting_at(Role::Plant, 0, 0);
        let r = m.final_report(S / 2);
        assert_eq!(r.flags, FLAG_END);
        assert_eq!(r.window_ns, S / 2);
    }

    /// The clock counts the whole process (the test binary's other threads
    /// too), so only a lower bound holds: this thread's fixed amount of work
    /// (about 0.1 s, however busy the machine) is in it.
    #[test]
    fn cpu_time_counts_this_threads_work() {
        let before = process_cpu_ns();
        let mut x = 0u64;
        for _ in 0..100_000_000u64 {
            x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(7));
        }
        let worked = process_cpu_ns() - before;
        assert!(
            worked > 20_000_000,
            "1e8 steps took {worked} ns of CPU ({x})"
        );
    }

    #[test]
    fn service_names_parse_back_to_prefix_and_role() {
        let prefix = "nbeam/adaptive/41873-0-5f3a9c2b1d40";
        for role in Role::ALL {
            let name = service_name(prefix, role);
            assert_eq!(name, format!("{prefix}/health/{role}"));
            assert_eq!(parse_service_name(&name), Some((prefix, role)));
            assert_eq!(role_of(role_index(role)), Some(role));
        }
        assert_eq!(parse_service_name("nbeam/a/1/measurement"), None);
        assert_eq!(parse_service_name("nbeam/a/1/health/actuator"), None);
        assert_eq!(parse_service_name("nbeam/a/1/xhealth/plant"), None);
        assert_eq!(parse_service_name("health/plant"), None);
        assert_eq!(role_of(4), None);
    }
}
