//! The loop's clock and what it measures: tick `k` due at `t0 + k Ts` in
//! real time, as soon as command `k-1` was applied in lockstep.

use hdrhistogram::Histogram;

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::config::{ClockMode, PipelineConfig, RoleSettings};
use nbeam_shared::node::ns_histogram;

/// Lead time between the start request and tick 0.
const START_LEAD_NS: u64 = 2_000_000;

pub struct Clock {
    pub mode: ClockMode,
    pub settings: RoleSettings,
    pub t0: u64,
    pub ts_ns: u64,
    pub deadline_ns: u64,
    pub latency: Histogram<u64>,
    pub lateness: Histogram<u64>,
    pub handling: Histogram<u64>,
    /// When the loop began: tick 0's time in real time, now in lockstep.
    pub loop_start: u64,
}

impl Clock {
    /// A clock whose tick 0 is shortly after now.
    pub fn start(pipeline: &PipelineConfig, settings: RoleSettings, ts: f64) -> Clock {
        let ts_ns = (ts * 1e9).round() as u64;
        let t0 = monotonic_ns() + START_LEAD_NS;
        let realtime = pipeline.mode == ClockMode::Realtime;
        Clock {
            mode: pipeline.mode,
            settings,
            t0,
            ts_ns,
            deadline_ns: (pipeline.deadline_fraction * ts_ns as f64) as u64,
            latency: ns_histogram(),
            lateness: ns_histogram(),
            handling: ns_histogram(),
            loop_start: if realtime { t0 } else { monotonic_ns() },
        }
    }

    pub fn realtime(&self) -> bool {
        self.mode == ClockMode::Realtime
    }

    /// Begin tick `k` on time (real time) and record how late it began.
    /// Returns when it was scheduled and, in real time, how late it began.
    pub fn start_tick(&mut self, k: u64) -> (u64, Option<u64>) {
        let scheduled = self.t0 + k * self.ts_ns;
        if !self.realtime() {
            return (scheduled, None);
        }
        self.settings.wait.start_tick(scheduled);
        let late = monotonic_ns().saturating_sub(scheduled);
        self.lateness.saturating_record(late);
        (scheduled, Some(late))
    }

    /// When command `k` is due: its deadline in real time, the input
    /// timeout in lockstep.
    pub fn due(&self, scheduled: u64, sent: u64) -> u64 {
        if self.realtime() {
            scheduled + self.deadline_ns
        } else {
            sent + (self.settings.input_timeout_s * 1e9) as u64
        }
    }
}
