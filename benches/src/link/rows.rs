//! One row of `link_bench`: a configuration of the link (none: one host;
//! else a one-way delay, jitter and loss on each side's delay line), the
//! scenario run under it, and what its summary says.

use serde_json::{json, Value};

/// A configuration of the link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// `false`: the whole loop on the operator's host, no link.
    pub across: bool,
    pub delay_ms: f64,
    pub jitter_ms: f64,
    pub loss_pct: f64,
}

impl LinkConfig {
    pub const ONE_HOST: LinkConfig = LinkConfig {
        across: false,
        delay_ms: 0.0,
        jitter_ms: 0.0,
        loss_pct: 0.0,
    };

    pub fn across(delay_ms: f64, jitter_ms: f64, loss_pct: f64) -> LinkConfig {
        LinkConfig {
            across: true,
            delay_ms,
            jitter_ms,
            loss_pct,
        }
    }

    pub fn label(&self) -> String {
        if !self.across {
            return "one host".into();
        }
        let mut l = format!("two hosts, delay {} ms", self.delay_ms);
        if self.jitter_ms > 0.0 {
            l.push_str(&format!(" + jitter {} ms", self.jitter_ms));
        }
        if self.loss_pct > 0.0 {
            l.push_str(&format!(", loss {} %", self.loss_pct));
        }
        l
    }

    /// The scenario text for this configuration: `base` with the placement
    /// and, across hosts, the same delay line on both sides (the delay is
    /// one way: a period's round trip crosses it twice).
    pub fn scenario(&self, base: &str, rig: &str, seed: u64) -> String {
        if !self.across {
            return base.to_string();
        }
        let emulate = |side_seed: u64| {
            format!(
                "[hosts.{{}}.emulate]\ndelay_ms = {:?}\njitter_ms = {:?}\nloss_pct = {:?}\nseed = {side_seed}\n",
                self.delay_ms, self.jitter_ms, self.loss_pct
            )
        };
        let on = |host: &str, s: u64| emulate(s).replace("{}", host);
        format!(
            "{base}\n[pipeline]\nhost = \"operator\"\n\n[processes.plant]\nhost = \"rig\"\n\n\
             [hosts.rig]\nlisten = [\"tcp/{rig}:7447\"]\n\n{}\n\
             [hosts.operator]\nconnect = [\"tcp/{rig}:7447\"]\n\n{}",
            on("rig", seed),
            on("operator", seed + 1)
        )
    }
}

fn pick(v: &Value, path: &[&str]) -> Value {
    path.iter()
        .fold(v.clone(), |v, k| v.get(*k).cloned().unwrap_or(Value::Null))
}

/// The row of a run's summary under `c`.
pub fn row(c: &LinkConfig, round: usize, summary: &Value) -> Value {
    let p = |k: &str| pick(summary, &["pipeline", k]);
    let rig = summary["link"]["sides"]
        .as_array()
        .and_then(|s| s.iter().find(|x| x["side"] == "rig"))
        .cloned()
        .unwrap_or(Value::Null);
    let dropped: u64 = summary["link"]["sides"]
        .as_array()
        .map(|sides| {
            sides
                .iter()
                .flat_map(|s| s["topics"].as_array().cloned().unwrap_or_default())
                .filter_map(|t| t["dropped_by_emulation"].as_u64())
                .sum()
        })
        .unwrap_or(0);
    json!({
        "config": c.label(),
        "round": round,
        "delay_ms": c.delay_ms,
        "jitter_ms": c.jitter_ms,
        "loss_pct": c.loss_pct,
        "samples_lost": p("samples_lost"),
        "link_lost": summary["link"]["lost"].clone(),
        "dropped_by_emulation": dropped,
        "ending": pick(summary, &["ending", "kind"]),
        "loop_latency_us": p("loop_latency_us"),
        "tick_lateness_us": p("tick_lateness_us"),
        "deadline_misses": p("deadline_misses"),
        "safe_command_periods": p("safe_command_periods"),
        "settling_time": pick(summary, &["metrics", "settling_time"]),
        "ey_inf": pick(summary, &["metrics", "ey_inf"]),
        "round_trip_us": rig["round_trip_us"].clone(),
        "link_us": rig["link_us"].clone(),
        "run_dir": summary["run_dir"].clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_configuration_across_hosts_places_the_plant_and_delays_both_sides() {
        let base = include_str!("../../../configs/paper-7.2-tsmc-saturated.toml");
        assert_eq!(LinkConfig::ONE_HOST.scenario(base, "10.77.0.1", 1), base);
        let text = LinkConfig::across(0.25, 0.1, 1.0).scenario(base, "10.77.0.1", 7);
        let s = nbeam_shared::Scenario::from_toml_str(&text, "row").expect("valid scenario");
        assert!(s.spans_hosts());
        for host in ["rig", "operator"] {
            let e = s.hosts[host].emulate.expect("a delay line");
            assert_eq!((e.delay_ms, e.jitter_ms, e.loss_pct), (0.25, 0.1, 1.0));
        }
        assert_ne!(
            s.hosts["rig"].emulate.map(|e| e.seed),
            s.hosts["operator"].emulate.map(|e| e.seed)
        );
    }
}
