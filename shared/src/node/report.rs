//! What every process leaves in the run directory when it ends.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::clock::{cpu_time_s, monotonic_ns};
use crate::config::RoleSettings;
use crate::role::Role;
use crate::rt::RtReport;

/// Percentiles of a histogram of nanoseconds, in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub count: u64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

impl Percentiles {
    pub fn of(h: &Histogram<u64>) -> Percentiles {
        let us = |v: u64| v as f64 / 1000.0;
        if h.is_empty() {
            return Percentiles::default();
        }
        Percentiles {
            count: h.len(),
            p50: us(h.value_at_quantile(0.5)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
        }
    }
}

/// A histogram of nanoseconds from 1 ns to 100 s, 3 significant digits;
/// `record` saturates instead of failing.
pub fn ns_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).expect("static histogram bounds are valid")
}

/// What every process reports when it ends.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    pub role: String,
    pub pid: u32,
    /// Samples handled.
    pub handled: u64,
    /// Time from taking an input to having published the output.
    pub handling_us: Percentiles,
    pub cpu_user_s: f64,
    pub cpu_system_s: f64,
    pub wall_s: f64,
    /// Inputs rejected as invalid (non-finite, seq going backwards).
    pub rejected: u64,
    /// How the process ended: "end of run", "terminated", or an error.
    pub ended_by: String,
    /// What the stage corrected or regularised, by name.
    #[serde(default)]
    pub counters: std::collections::BTreeMap<String, u64>,
    /// The wait strategy in force.
    #[serde(default)]
    pub wait: String,
    /// The real-time options asked for and in force.
    #[serde(default)]
    pub realtime: RtReport,
    /// Peak resident set (VmHWM), KiB, shared memory mappings included.
    #[serde(default)]
    pub peak_rss_kib: Option<u64>,
}

impl ProcessReport {
    pub fn new(role: Role) -> ProcessReport {
        ProcessReport {
            role: role.to_string(),
            pid: std::process::id(),
            ..ProcessReport::default()
        }
    }

    /// Fill in CPU and wall time; `started_ns` is when the process began work.
    pub fn close(&mut self, started_ns: u64, ended_by: &str) {
        let (user, system) = cpu_time_s();
        self.cpu_user_s = user;
        self.cpu_system_s = system;
        self.wall_s = (monotonic_ns().saturating_sub(started_ns)) as f64 * 1e-9;
        self.ended_by = ended_by.to_string();
        self.peak_rss_kib = crate::rt::peak_rss_kib();
    }

    /// Apply the role's real-time options, say once what was refused, and
    /// record what is in force.
    pub fn apply_settings(&mut self, settings: &RoleSettings) {
        self.realtime = crate::rt::apply(settings.realtime.as_ref());
        for refused in self.realtime.refused() {
            eprintln!(
                "{}: real-time option processes.{}.{refused}; continuing without it",
                self.role, self.role
            );
        }
        self.wait = settings.wait.strategy.as_str().to_string();
    }
}

/// `<run_dir>/<role>.report.json`.
pub fn report_path(run_dir: &Path, role: Role) -> PathBuf {
    run_dir.join(format!("{role}.report.json"))
}

/// Write a report atomically (temporary file, then rename) so a reader never
/// sees half of it.
pub fn write_report<R: Serialize>(run_dir: &Path, role: Role, report: &R) -> anyhow::Result<()> {
    let path = report_path(run_dir, role);
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(report).context("serialising the report")?;
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
