//! The loop across two hosts: the rig's long-running agent, and the
//! process that takes the plant's place on the leader's host and bridges
//! its topics to the rig.
//!
//! On the leader, `supervisor run` launches every role as on one host,
//! except that the plant's command line is this executable's hidden
//! `remote plant`: the [`proxy`]. It asks the rig's [`agent`] to run the
//! plant, waits until every port on the rig is connected, then opens the
//! plant's ports here as the bridge, so the leader's own handshake passes
//! only once both hosts are connected. It exits with the rig's plant's
//! status and brings its reports into the run directory; a lost agent is
//! its failure, naming the host.

pub mod admit;
pub mod agent;
pub mod agent_config;
pub mod proxy;

/// The hidden subcommand of the proxy (`<exe> remote plant --scenario ..`).
pub const PROXY_SUBCOMMAND: &str = "remote";

/// The run's name on the link: its service prefix with the separators of
/// a key expression replaced.
pub fn run_name(prefix: &str) -> String {
    prefix.replace('/', "-")
}

/// How long either side waits for the other's answer to a request.
pub const ANSWER_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

/// The real-time options of a side's link (the agent, the proxy): the
/// plant's priority, so the link threads, which Zenoh starts from the
/// thread that opens the session, are not preempted by the loop's stages
/// they serve; `None` when the profile is off.
pub fn link_realtime(
    profile: nbeam_shared::config::RtProfile,
) -> Option<nbeam_shared::config::ProcessConfig> {
    profile
        .enabled()
        .then(|| nbeam_shared::config::ProcessConfig {
            fifo_priority: nbeam_shared::config::profile_priority(nbeam_shared::Role::Plant),
            mlockall: true,
            cpu_dma_latency_us: Some(0),
            timer_slack_ns: Some(1000),
            ..Default::default()
        })
}

/// Apply [`link_realtime`] to the calling thread (and what it starts),
/// saying what was refused.
pub fn apply_link_realtime(profile: nbeam_shared::config::RtProfile, who: &str) {
    let cfg = link_realtime(profile);
    let report = nbeam_shared::rt::apply(cfg.as_ref());
    let refused = report.refused();
    if !refused.is_empty() {
        eprintln!("{who}: real-time options refused: {}", refused.join("; "));
    }
}
