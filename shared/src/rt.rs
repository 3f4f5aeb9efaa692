//! Real-time options a process applies to itself at start: CPU affinity,
//! SCHED_FIFO, `mlockall`, timer slack. A refused option does not stop the
//! run; the report says what was asked, what is in force, and why not.

use serde::{Deserialize, Serialize};

use crate::config::ProcessConfig;

/// One option: what was asked and what happened.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Applied {
    pub requested: String,
    pub in_force: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// What the process has in force.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RtReport {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub affinity: Option<Applied>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fifo: Option<Applied>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mlockall: Option<Applied>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timer_slack: Option<Applied>,
}

impl RtReport {
    /// The options that were asked for but refused, for a one-line warning.
    pub fn refused(&self) -> Vec<String> {
        [
            ("cpus", &self.affinity),
            ("fifo_priority", &self.fifo),
            ("mlockall", &self.mlockall),
            ("timer_slack_ns", &self.timer_slack),
        ]
        .iter()
        .filter_map(|(k, a)| {
            a.as_ref().filter(|a| !a.in_force).map(|a| {
                format!(
                    "{k} = {}: {}",
                    a.requested,
                    a.error.as_deref().unwrap_or("refused")
                )
            })
        })
        .collect()
    }
}

fn last_os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

fn outcome(requested: String, rc: libc::c_int) -> Applied {
    Applied {
        requested,
        in_force: rc == 0,
        error: (rc != 0).then(last_os_error),
    }
}

/// Apply the options of `cfg` to the calling process.
pub fn apply(cfg: Option<&ProcessConfig>) -> RtReport {
    let mut report = RtReport::default();
    let Some(cfg) = cfg else { return report };
    if !cfg.cpus.is_empty() {
        // SAFETY: cpu_set_t is plain data; CPU_SET writes within it for cpu < CPU_SETSIZE,
        // which validation guarantees.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &cpu in &cfg.cpus {
                libc::CPU_SET(cpu, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        report.affinity = Some(outcome(format!("{:?}", cfg.cpus), rc));
    }
    if let Some(ns) = cfg.timer_slack_ns {
        // SAFETY: prctl with an integer argument.
        let rc =
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns.max(1) as libc::c_ulong, 0, 0, 0) };
        report.timer_slack = Some(outcome(format!("{ns}"), rc));
    }
    if cfg.mlockall {
        // SAFETY: mlockall takes flags only.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        report.mlockall = Some(outcome("true".into(), rc));
    }
    if let Some(prio) = cfg.fifo_priority {
        let param = libc::sched_param {
            sched_priority: libc::c_int::from(prio),
        };
        // SAFETY: a valid sched_param for the calling process.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        report.fifo = Some(outcome(format!("{prio}"), rc));
    }
    report
}

/// Peak resident set size of this process (VmHWM), KiB.
pub fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timer_slack_applies_and_nothing_asked_means_nothing_reported() {
        assert_eq!(apply(None), RtReport::default());
        let cfg = ProcessConfig {
            timer_slack_ns: Some(1000),
            ..ProcessConfig::default()
        };
        let r = apply(Some(&cfg));
        let slack = r.timer_slack.expect("reported");
        assert!(slack.in_force, "{slack:?}");
        // SAFETY: prctl query.
        let now = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
        assert_eq!(now, 1000);
        assert!(peak_rss_kib().is_some_and(|k| k > 0));
    }
}
