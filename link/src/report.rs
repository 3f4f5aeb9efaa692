//! The counters a pump thread updates and its side reads at the end.

use std::sync::atomic::{AtomicU64, Ordering};

use nbeam_shared::link::Rejected;
pub use nbeam_shared::link_report::{LinkReport, TopicCounts};

/// Counters a pump thread updates and the side reads at the end.
#[derive(Debug, Default)]
pub struct Counters {
    pub sent: AtomicU64,
    pub delivered: AtomicU64,
    pub dropped_by_emulation: AtomicU64,
    pub longest_gap_periods: AtomicU64,
    pub longest_silence_ns: AtomicU64,
    /// Frames that found the inbound queue full (set from Zenoh's callback).
    pub overflowed: std::sync::Arc<AtomicU64>,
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
            longest_silence_ms: get(&self.longest_silence_ns) as f64 / 1e6,
            overflowed: get(&self.overflowed),
        }
    }
}

/// Write `report` into `dir` as `link.<host>.json`, where the run's summary
/// reads it; a failure is said on stderr (the summary then has no link
/// section for this side).
pub fn write(dir: &std::path::Path, report: &LinkReport) {
    let path = dir.join(LinkReport::file_name(&report.host));
    let written = serde_json::to_string_pretty(report)
        .map_err(|e| e.to_string())
        .and_then(|text| std::fs::write(&path, text).map_err(|e| e.to_string()));
    if let Err(e) = written {
        eprintln!("writing {}: {e}", path.display());
    }
}
