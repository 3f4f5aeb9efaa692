//! Benchmarks of the project: criterion micro benchmarks in `benches/`, and
//! binaries that run between real processes: `loop_bench` (the whole
//! pipeline at several rates and wait strategies), `transport_bench` (a
//! three-hop chain over iceoryx2 and over Unix datagram sockets) and
//! `peer_bench` (the same loop on this pipeline, bare iceoryx2, dora-rs,
//! Zenoh and Unix sockets, beside the machine's floor) and `link_bench`
//! (the loop across two hosts over Zenoh, and the delay study).

pub mod breakdown;
pub mod floor;
pub mod link;
pub mod output;
pub mod peer;
pub mod wire;

use serde_json::{json, Value};

/// What machine a result was measured on.
pub fn machine() -> Value {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpuinfo
        .lines()
        .find_map(|l| l.strip_prefix("model name"))
        .map(|l| l.trim_start_matches([' ', '\t', ':']).to_string());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .ok();
    json!({
        "cpus": std::thread::available_parallelism().map_or(1, |n| n.get()),
        "cpu_model": model,
        "kernel": kernel,
        "timer_slack_default_ns": 50_000,
    })
}

/// Format an optional number for a table cell.
pub fn cell(v: &Value, prec: usize) -> String {
    v.as_f64()
        .map_or_else(|| "–".to_string(), |x| format!("{x:.prec$}"))
}

/// `--rt-profile` on a benchmark's command line.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProfileArg {
    Auto,
    On,
    Off,
}

impl ProfileArg {
    pub fn profile(self) -> nbeam_shared::config::RtProfile {
        use nbeam_shared::config::RtProfile;
        match self {
            ProfileArg::Auto => RtProfile::Auto,
            ProfileArg::On => RtProfile::On,
            ProfileArg::Off => RtProfile::Off,
        }
    }
}
