//! What each side of the link counted, written beside the processes'
//! reports as `link.<host>.json`, and what the run's summary makes of both.

use serde::{Deserialize, Serialize};

use crate::link::Rejected;
use crate::node::Percentiles;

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
    /// The longest time between two frames of this topic arriving, once
    /// the first arrived (ms): a cut link shows here even when the link
    /// delivers every frame late.
    #[serde(default)]
    pub longest_silence_ms: f64,
    /// Frames dropped because this side's inbound queue was full (they
    /// also show as lost).
    #[serde(default)]
    pub overflowed: u64,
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
    pub round_trip_us: Option<Percentiles>,
    /// Rig: the round trip less the leader's dwell (measurement k arriving
    /// there to command k leaving), i.e. the link's share, both ways.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link_us: Option<Percentiles>,
    /// Leader: measurement k arriving to command k leaving.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dwell_us: Option<Percentiles>,
    /// Why the side ended, if not by the run's end.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

impl LinkReport {
    pub fn file_name(host: &str) -> String {
        format!("link.{host}.json")
    }
}

/// The link's part of a run's summary: both sides' reports and, per topic,
/// the frames one side sent that the other neither delivered, rejected
/// nor dropped on purpose.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkSummary {
    pub sides: Vec<LinkReport>,
    pub lost: std::collections::BTreeMap<String, u64>,
}

impl LinkSummary {
    /// Pair each side's outbound topic with the other's inbound one.
    pub fn of(sides: Vec<LinkReport>) -> LinkSummary {
        let mut lost = std::collections::BTreeMap::new();
        for from in &sides {
            for out in from.topics.iter().filter(|t| t.sent > 0) {
                let arrived = sides
                    .iter()
                    .filter(|s| s.host != from.host)
                    .flat_map(|s| s.topics.iter())
                    .find(|t| t.topic == out.topic && t.sent == 0);
                if let Some(t) = arrived {
                    let accounted = t.delivered + t.rejected.total() + t.dropped_by_emulation;
                    lost.insert(out.topic.clone(), out.sent.saturating_sub(accounted));
                }
            }
        }
        LinkSummary { sides, lost }
    }

    pub fn total_lost(&self) -> u64 {
        self.lost.values().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(host: &str, topics: Vec<TopicCounts>) -> LinkReport {
        LinkReport {
            host: host.into(),
            topics,
            ..LinkReport::default()
        }
    }

    #[test]
    fn a_frame_is_lost_only_if_the_far_side_did_not_account_for_it() {
        let t = |topic: &str, sent, delivered, stale, dropped| TopicCounts {
            topic: topic.into(),
            sent,
            delivered,
            rejected: Rejected {
                stale,
                ..Rejected::default()
            },
            dropped_by_emulation: dropped,
            longest_gap_periods: 0,
            longest_silence_ms: 0.0,
            overflowed: 0,
        };
        let s = LinkSummary::of(vec![
            side(
                "rig",
                vec![t("measurement", 100, 0, 0, 0), t("command", 0, 95, 2, 1)],
            ),
            side(
                "op",
                vec![t("measurement", 0, 97, 0, 0), t("command", 99, 0, 0, 0)],
            ),
        ]);
        assert_eq!(s.lost.get("measurement"), Some(&3));
        assert_eq!(s.lost.get("command"), Some(&1));
        assert_eq!(s.total_lost(), 4);
    }
}
