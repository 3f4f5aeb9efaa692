//! What each side of the link counted, written beside the processes'
//! reports as `link.<host>.json`.

use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use nbeam_shared::link::Rejected;

/// One topic's counts on one side.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TopicCounts {
    pub topic: String,
    /// Frames put on the link (outbound topics).
    pub sent: u64,
    /// Frames taken from the link and published here (inbound topics).
    pub delivered: u64,
    /// Frames rejected on arrival, by reason.
    pub rejected: Rejected,
    /// Frames the delay line dropped (`emulate.loss_pct`).
    pub dropped_by_emulation: u64,
    /// The longest run of periods with no frame of this topic, once the
    /// first arrived (inbound topics).
    pub longest_gap_periods: u64,
}

/// Percentiles in µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    pub count: u64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl Spread {
    pub fn of(h: &hdrhistogram::Histogram<u64>) -> Spread {
        let us = |ns: u64| ns as f64 / 1000.0;
        Spread {
            count: h.len(),
            p50: us(h.value_at_quantile(0.5)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
        }
    }
}

/// One side's report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    pub host: String,
    /// `rig` or `leader`.
    pub side: String,
    pub topics: Vec<TopicCounts>,
    /// Rig: measurement k leaving this bridge to command k arriving at it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub round_trip_us: Option<Spread>,
    /// Rig: the round trip less the leader's dwell (measurement k arriving
    /// there to command k leaving), i.e. the link's share, both ways.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link_us: Option<Spread>,
    /// Leader: measurement k arriving to command k leaving.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dwell_us: Option<Spread>,
    /// Why the side ended, if not by the run's end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

impl LinkReport {
    pub fn file_name(host: &str) -> String {
        format!("link.{host}.json")
    }
}

/// Counters a pump thread updates and the side reads at the end.
#[derive(Debug, Default)]
pub struct Counters {
    pub sent: AtomicU64,
    pub delivered: AtomicU64,
    pub dropped_by_emulation: AtomicU64,
    pub longest_gap_periods: AtomicU64,
}

impl Counters {
    pub fn add(c: &AtomicU64, n: u64) {
        c.fetch_add(n, Ordering::Relaxed);
    }

    pub fn counts(&self, topic: &str, rejected: Rejected) -> TopicCounts {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        TopicCounts {
            topic: topic.to_string(),
            sent: get(&self.sent),
            delivered: get(&self.delivered),
            rejected,
            dropped_by_emulation: get(&self.dropped_by_emulation),
            longest_gap_periods: get(&self.longest_gap_periods),
        }
    }
}
