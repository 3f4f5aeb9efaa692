//! Real-time options a process applies to itself at start: CPU affinity,
//! SCHED_FIFO, `mlockall`, timer slack, a CPU wake-up latency request. A
//! refused option does not stop the run; the report says what was asked,
//! what is in force, and why not.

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
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_dma_latency: Option<Applied>,
}

impl RtReport {
    /// The options that were asked for but refused, for a one-line warning.
    pub fn refused(&self) -> Vec<String> {
        [
            ("cpus", &self.affinity),
            ("fifo_priority", &self.fifo),
            ("mlockall", &self.mlockall),
            ("timer_slack_ns", &self.timer_slack),
            ("cpu_dma_latency_us", &self.cpu_dma_latency),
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
    if let Some(us) = cfg.cpu_dma_latency_us {
        let held = hold_cpu_latency(us);
        report.cpu_dma_latency = Some(Applied {
            requested: format!("{us}"),
            in_force: held.is_ok(),
            error: held.err().map(|e| format!("{CPU_DMA_LATENCY}: {e}")),
        });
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

const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// The open request; the kernel drops it when the file closes, at exit.
static CPU_LATENCY_REQUEST: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Ask the kernel's PM QoS for CPU wake-ups within `us` microseconds. On a
/// VM whose idle vCPUs halt, every wake-up of a halted vCPU is a round trip
/// through the hypervisor; with 0 the idle governor polls instead (the
/// machine's idle time then burns its cores), which is what `cyclictest`
/// does by default.
fn hold_cpu_latency(us: u32) -> std::io::Result<()> {
    use std::io::Write;
    if CPU_LATENCY_REQUEST.get().is_some() {
        return Ok(());
    }
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(CPU_DMA_LATENCY)?;
    f.write_all(&(us.min(i32::MAX as u32) as i32).to_ne_bytes())?;
    let _ = CPU_LATENCY_REQUEST.set(f);
    Ok(())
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

    #[test]
    fn a_cpu_latency_request_is_in_force_while_held_or_reported_as_refused() {
        let cfg = ProcessConfig {
            cpu_dma_latency_us: Some(0),
            ..ProcessConfig::default()
        };
        let writable = std::fs::OpenOptions::new()
            .write(true)
            .open(CPU_DMA_LATENCY)
            .is_ok();
        let r = apply(Some(&cfg)).cpu_dma_latency.expect("reported");
        if writable {
            assert!(r.in_force, "{r:?}");
            // Reading the device gives the machine's current target, which
            // the request held by this process bounds.
            let target = std::fs::read(CPU_DMA_LATENCY).expect("readable");
            let target = i32::from_ne_bytes(target[..4].try_into().expect("4 bytes"));
            assert_eq!(target, 0);
        } else {
            assert!(!r.in_force);
            assert!(r.error.is_some_and(|e| e.contains(CPU_DMA_LATENCY)));
        }
    }
}
