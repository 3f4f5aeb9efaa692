//! Placement across hosts: `[hosts.<name>]` gives each host's Zenoh
//! endpoints, `pipeline.host` names the leader's own, and
//! `processes.<role>.host` places a role elsewhere. With no `[hosts]`
//! everything runs on one host, as it always did.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{ClockMode, Scenario, Validator};
use crate::role::Role;

/// One host's side of the link.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostConfig {
    /// Zenoh endpoints this host's session listens on (`tcp/ADDR:PORT`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub listen: Vec<String>,
    /// Zenoh endpoints this host's session connects to.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub connect: Vec<String>,
    /// The user name this host presents to the others (Zenoh user-password
    /// authentication); with it, `password_file`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub user: Option<String>,
    /// A file holding the password on its first line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub password_file: Option<PathBuf>,
    /// For tests and studies only: delay, jitter and loss applied to what
    /// arrives at this host over the link.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emulate: Option<Emulation>,
}

/// A delay line on the receiving side of a link.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Emulation {
    /// One-way delay added to every sample (ms).
    #[serde(default)]
    pub delay_ms: f64,
    /// Each sample's delay is `delay_ms` plus a uniform draw in
    /// `[0, jitter_ms]`; order is kept, as on one TCP stream.
    #[serde(default)]
    pub jitter_ms: f64,
    /// Percent of the samples dropped on arrival (counted).
    #[serde(default)]
    pub loss_pct: f64,
    /// Seed of the jitter and loss draws.
    #[serde(default)]
    pub seed: u64,
}

/// The longest delay or jitter a delay line takes: a second, ten periods
/// of the slowest loop worth running over a link.
pub const MAX_EMULATED_MS: f64 = 1000.0;

/// The transports this build's Zenoh carries.
pub const ENDPOINT_PROTOCOLS: [&str; 1] = ["tcp"];

/// Where the roles run: `None` when the scenario names no other host.
#[derive(Clone, Debug, PartialEq)]
pub struct Placement<'a> {
    /// The leader's host (`pipeline.host`).
    pub leader: &'a str,
    /// The plant's host, when it is another than the leader's.
    pub remote_plant: Option<&'a str>,
}

impl Scenario {
    /// The host a role runs on (`None`: the leader's).
    pub fn host_of(&self, role: Role) -> Option<&str> {
        self.processes.get(role).and_then(|p| p.host.as_deref())
    }

    /// The placement, if the scenario spans hosts.
    pub fn placement(&self) -> Option<Placement<'_>> {
        let leader = self.pipeline.host.as_deref()?;
        let remote_plant = self.host_of(Role::Plant).filter(|h| *h != leader);
        Some(Placement {
            leader,
            remote_plant,
        })
    }

    /// The scenario runs a role on another host than the leader's.
    pub fn spans_hosts(&self) -> bool {
        self.placement().is_some_and(|p| p.remote_plant.is_some())
    }

    pub(super) fn validate_hosts(&self, v: &mut Validator) {
        for (name, host) in &self.hosts {
            validate_host(v, name, host);
        }
        if let Some(leader) = &self.pipeline.host {
            if !self.hosts.contains_key(leader) {
                v.problem(
                    "pipeline.host",
                    &format!("names `{leader}`, which has no [hosts.{leader}] section"),
                );
            }
        }
        for role in Role::ALL {
            let Some(host) = self.host_of(role) else {
                continue;
            };
            let key = format!("processes.{role}.host");
            if !self.hosts.contains_key(host) {
                v.problem(
                    &key,
                    &format!("names `{host}`, which has no [hosts.{host}] section"),
                );
                continue;
            }
            let leader = self.pipeline.host.as_deref();
            if leader.is_none() {
                v.problem(
                    "pipeline.host",
                    "must name the leader's own host when a process names a host",
                );
            } else if role != Role::Plant && Some(host) != leader {
                v.problem(
                    &key,
                    "only the plant may run on another host than pipeline.host (the rig); \
                     the estimator, controller and logger run with the leader",
                );
            }
        }
        if !self.spans_hosts() {
            return;
        }
        if self.pipeline.mode == ClockMode::Lockstep {
            v.problem(
                "pipeline.mode",
                "lockstep does not run across hosts (its equality with `simulate` is not \
                 shown there); use \"realtime\"",
            );
        }
        if let Some(leader) = self.placement().and_then(|p| self.hosts.get(p.leader)) {
            if leader.connect.is_empty() {
                v.problem(
                    &format!(
                        "hosts.{}.connect",
                        self.pipeline.host.as_deref().unwrap_or("")
                    ),
                    "must give the endpoint of the rig's agent (e.g. \"tcp/10.0.0.2:7447\")",
                );
            }
        }
    }
}

fn validate_host(v: &mut Validator, name: &str, host: &HostConfig) {
    if name.is_empty()
        || !name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        v.problem(
            &format!("hosts.{name}"),
            "a host's name may hold only ASCII letters, digits, '-' and '_'",
        );
    }
    for (what, list) in [("listen", &host.listen), ("connect", &host.connect)] {
        for (i, e) in list.iter().enumerate() {
            if let Err(why) = check_endpoint(e) {
                v.problem(&format!("hosts.{name}.{what}[{i}]"), &why);
            }
        }
    }
    if host.user.is_some() != host.password_file.is_some() {
        v.problem(
            &format!("hosts.{name}"),
            "user and password_file go together (Zenoh user-password authentication)",
        );
    }
    if let Some(e) = &host.emulate {
        let key = |k: &str| format!("hosts.{name}.emulate.{k}");
        for (k, x) in [("delay_ms", e.delay_ms), ("jitter_ms", e.jitter_ms)] {
            if v.non_negative(&key(k), x) && x > MAX_EMULATED_MS {
                v.problem(&key(k), &format!("at most {MAX_EMULATED_MS} ms"));
            }
        }
        if v.non_negative(&key("loss_pct"), e.loss_pct) && e.loss_pct > 100.0 {
            v.problem(&key("loss_pct"), "is a percentage, at most 100");
        }
    }
}

/// A Zenoh endpoint this build can use: `tcp/HOST:PORT`.
pub fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let Some((proto, address)) = endpoint.split_once('/') else {
        return Err(format!(
            "`{endpoint}` is not a Zenoh endpoint (write it as tcp/ADDRESS:PORT)"
        ));
    };
    if !ENDPOINT_PROTOCOLS.contains(&proto) {
        return Err(format!(
            "`{proto}` endpoints are not built in; this build speaks {}",
            ENDPOINT_PROTOCOLS.join(", ")
        ));
    }
    let port = address.rsplit_once(':').map(|(_, p)| p);
    match port.and_then(|p| p.parse::<u16>().ok()) {
        Some(_) => Ok(()),
        None => Err(format!("`{endpoint}` has no port (tcp/ADDRESS:PORT)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_hosts() -> Scenario {
        let mut s = Scenario::from_toml_str(
            include_str!("../../../configs/paper-7.2-tsmc-saturated.toml"),
            "7.2",
        )
        .expect("the paper's 7.2 scenario parses");
        s.pipeline.host = Some("operator".into());
        s.hosts.insert(
            "operator".into(),
            HostConfig {
                connect: vec!["tcp/10.77.0.1:7447".into()],
                ..Default::default()
            },
        );
        s.hosts.insert(
            "rig".into(),
            HostConfig {
                listen: vec!["tcp/10.77.0.1:7447".into()],
                ..Default::default()
            },
        );
        s.processes.plant = Some(crate::config::ProcessConfig {
            host: Some("rig".into()),
            ..Default::default()
        });
        s
    }

    fn keys(s: &Scenario) -> Vec<String> {
        s.validate().into_iter().map(|p| p.key).collect()
    }

    #[test]
    fn a_plant_on_the_rig_is_valid_and_spans_hosts() {
        let s = two_hosts();
        assert!(s.validate().is_empty(), "{:?}", s.validate());
        assert!(s.spans_hosts());
        assert_eq!(s.placement().and_then(|p| p.remote_plant), Some("rig"));
    }

    #[test]
    fn no_hosts_is_one_host() {
        let s = Scenario::from_toml_str(
            include_str!("../../../configs/paper-7.2-tsmc-saturated.toml"),
            "7.2",
        )
        .expect("the paper's 7.2 scenario parses");
        assert!(!s.spans_hosts());
        assert_eq!(s.placement(), None);
    }

    #[test]
    fn every_broken_placement_rule_names_its_key() {
        let mut s = two_hosts();
        if let Some(p) = s.processes.plant.as_mut() {
            p.host = Some("lab".into());
        }
        assert_eq!(keys(&s), vec!["processes.plant.host"]);

        let mut s = two_hosts();
        s.pipeline.host = None;
        assert_eq!(keys(&s), vec!["pipeline.host"]);

        let mut s = two_hosts();
        s.processes.controller = Some(crate::config::ProcessConfig {
            host: Some("rig".into()),
            ..Default::default()
        });
        assert_eq!(keys(&s), vec!["processes.controller.host"]);

        let mut s = two_hosts();
        s.pipeline.host = Some("lab".into());
        assert_eq!(
            keys(&s),
            vec!["pipeline.host"],
            "a leader with no section is named, not a panic"
        );

        let mut s = two_hosts();
        if let Some(h) = s.hosts.get_mut("rig") {
            h.emulate = Some(Emulation {
                delay_ms: 1e9,
                ..Default::default()
            });
        }
        assert_eq!(keys(&s), vec!["hosts.rig.emulate.delay_ms"]);

        let mut s = two_hosts();
        s.pipeline.mode = ClockMode::Lockstep;
        assert_eq!(keys(&s), vec!["pipeline.mode"]);

        let mut s = two_hosts();
        if let Some(h) = s.hosts.get_mut("operator") {
            h.connect.clear();
        }
        assert_eq!(keys(&s), vec!["hosts.operator.connect"]);

        let mut s = two_hosts();
        if let Some(h) = s.hosts.get_mut("rig") {
            h.user = Some("op".into());
        }
        assert_eq!(keys(&s), vec!["hosts.rig"]);

        let mut s = two_hosts();
        if let Some(h) = s.hosts.get_mut("rig") {
            h.emulate = Some(Emulation {
                loss_pct: 150.0,
                ..Default::default()
            });
        }
        assert_eq!(keys(&s), vec!["hosts.rig.emulate.loss_pct"]);
    }

    #[test]
    fn endpoints_need_a_known_protocol_and_a_port() {
        assert!(check_endpoint("tcp/10.0.0.1:7447").is_ok());
        assert!(check_endpoint("tcp/[::1]:7447").is_ok());
        assert!(check_endpoint("10.0.0.1:7447").is_err());
        assert!(check_endpoint("quic/10.0.0.1:7447").is_err());
        assert!(check_endpoint("tcp/10.0.0.1").is_err());
    }
}
