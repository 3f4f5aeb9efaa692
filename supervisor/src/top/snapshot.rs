//! What `supervisor top` shows, as pure functions of the health reports it
//! received: each process's state and rates, and the plant's loop figures,
//! as one [`Snapshot`] that the JSON output and the table are made from.

use serde::Serialize;

use nbeam_shared::samples::{run_modes, Health, RunInfo, FLAG_END};
use nbeam_shared::Role;

/// A process that sent no report for this long is stale (three report
/// periods: it is hung, stopped, or died without its last report).
pub const STALE_AFTER_NS: u64 = 3_000_000_000;

/// What has been received from one process's health service.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Observed {
    /// The newest report.
    pub latest: Option<Health>,
    /// The report before it, for rates over the last window.
    pub previous: Option<Health>,
}

impl Observed {
    /// Take `h` as the newest report.
    pub fn push(&mut self, h: Health) {
        self.previous = self.latest.replace(h);
    }
}

/// One pipeline as discovered: its prefix, its run information if
/// published, and what each role's health service gave (`None`: the role
/// has no health service).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PipelineObs {
    pub prefix: String,
    pub run_info: Option<RunInfo>,
    pub processes: [Option<Observed>; 4],
}

impl PipelineObs {
    pub fn new(prefix: &str) -> PipelineObs {
        PipelineObs {
            prefix: prefix.to_string(),
            ..PipelineObs::default()
        }
    }

    pub fn process(&self, role: Role) -> Option<&Observed> {
        self.processes[index(role)].as_ref()
    }

    pub fn process_mut(&mut self, role: Role) -> &mut Option<Observed> {
        &mut self.processes[index(role)]
    }
}

fn index(role: Role) -> usize {
    nbeam_shared::health::role_index(role) as usize
}

/// Where a process stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    /// Reporting.
    Running,
    /// Its last report said it was ending (`FLAG_END`).
    Ended,
    /// No report for [`STALE_AFTER_NS`].
    Stale,
    /// Its health service exists, but no report has arrived yet.
    Waiting,
    /// No health service for this role.
    Absent,
}

impl State {
    pub fn as_str(self) -> &'static str {
        match self {
            State::Running => "running",
            State::Ended => "ended",
            State::Stale => "stale",
            State::Waiting => "waiting",
            State::Absent => "absent",
        }
    }
}

/// One process as shown; the figures are `None` until a report gives them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcessSnapshot {
    pub state: State,
    pub handled: Option<u64>,
    pub handled_per_s: Option<f64>,
    pub handling_p50_us: Option<f64>,
    pub handling_p99_us: Option<f64>,
    /// CPU time over the last window as a share of one core; needs two
    /// reports of one process instance.
    pub cpu_percent: Option<f64>,
    pub cpu_s: Option<f64>,
    pub restarts: Option<u32>,
}

/// Loop latency percentiles, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatencyUs {
    pub p50: f64,
    pub p99: f64,
}

/// One pipeline as shown.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PipelineSnapshot {
    pub prefix: String,
    pub scenario: String,
    /// From `<prefix>/run_info`; `None` when it is not (or no longer)
    /// published: the prefix does not say.
    pub mode: Option<&'static str>,
    pub processes: Processes,
    pub periods: Option<u64>,
    pub periods_per_s: Option<f64>,
    pub loop_latency_us: Option<LatencyUs>,
    pub tick_lateness_p99_us: Option<f64>,
    pub deadline_misses: Option<u64>,
    pub deadline_misses_last_window: Option<u64>,
}

/// The four roles by name, in pipeline order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Processes {
    pub plant: ProcessSnapshot,
    pub estimator: ProcessSnapshot,
    pub controller: ProcessSnapshot,
    pub logger: ProcessSnapshot,
}

impl Processes {
    pub fn get(&self, role: Role) -> &ProcessSnapshot {
        match role {
            Role::Plant => &self.plant,
            Role::Estimator => &self.estimator,
            Role::Controller => &self.controller,
            Role::Logger => &self.logger,
        }
    }
}

/// Every pipeline found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    pub pipelines: Vec<PipelineSnapshot>,
}

/// The scenario of a prefix `nbeam/<scenario>/<pid>-<n>-<clock>`: what lies
/// between its first and last `/` (the whole prefix if it has no such part).
pub fn scenario_of(prefix: &str) -> &str {
    match (prefix.find('/'), prefix.rfind('/')) {
        (Some(first), Some(last)) if first < last => &prefix[first + 1..last],
        _ => prefix,
    }
}

/// `RunInfo::mode` as the JSON names it.
pub fn mode_name(info: &RunInfo) -> Option<&'static str> {
    match info.mode {
        run_modes::LOCKSTEP => Some("lockstep"),
        run_modes::REALTIME => Some("realtime"),
        _ => None,
    }
}

/// Where a process stands at `now_ns` (CLOCK_MONOTONIC).
pub fn state_of(obs: Option<&Observed>, now_ns: u64) -> State {
    match obs.map(|o| o.latest) {
        None => State::Absent,
        Some(None) => State::Waiting,
        Some(Some(h)) if h.flags & FLAG_END != 0 => State::Ended,
        Some(Some(h)) if now_ns.saturating_sub(h.stamp_ns) > STALE_AFTER_NS => State::Stale,
        Some(Some(_)) => State::Running,
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

/// Events per second of `n` over a window of `window_ns`.
fn per_s(n: u64, window_ns: u64) -> Option<f64> {
    (window_ns > 0).then(|| n as f64 * 1e9 / window_ns as f64)
}

/// CPU time between two reports of one process instance as a percentage of
/// one core; `None` when they are not consecutive reports of one instance
/// (a restart starts the counts again).
pub fn cpu_percent(previous: &Health, latest: &Health) -> Option<f64> {
    let same_instance = latest.restarts == previous.restarts
        && latest.seq > previous.seq
        && latest.cpu_ns >= previous.cpu_ns;
    let wall = latest.stamp_ns.checked_sub(previous.stamp_ns)?;
    (same_instance && wall > 0)
        .then(|| (latest.cpu_ns - previous.cpu_ns) as f64 * 100.0 / wall as f64)
}

/// One process at `now_ns`.
pub fn process_snapshot(obs: Option<&Observed>, now_ns: u64) -> ProcessSnapshot {
    let state = state_of(obs, now_ns);
    let latest = obs.and_then(|o| o.latest);
    let previous = obs.and_then(|o| o.previous);
    let handled = latest.filter(|h| h.handled_window > 0);
    ProcessSnapshot {
        state,
        handled: latest.map(|h| h.handled),
        handled_per_s: latest.and_then(|h| per_s(h.handled_window, h.window_ns)),
        handling_p50_us: handled.map(|h| us(h.handling_p50_ns)),
        handling_p99_us: handled.map(|h| us(h.handling_p99_ns)),
        cpu_percent: previous.zip(latest).and_then(|(p, l)| cpu_percent(&p, &l)),
        cpu_s: latest.map(|h| h.cpu_ns as f64 * 1e-9),
        restarts: latest.map(|h| h.restarts),
    }
}

/// One pipeline at `now_ns`.
pub fn pipeline_snapshot(p: &PipelineObs, now_ns: u64) -> PipelineSnapshot {
    let at = |role| process_snapshot(p.process(role), now_ns);
    let plant = p.process(Role::Plant).and_then(|o| o.latest);
    let latency = plant.filter(|h| h.loop_latency_p99_ns > 0 || h.loop_latency_p50_ns > 0);
    PipelineSnapshot {
        prefix: p.prefix.clone(),
        scenario: scenario_of(&p.prefix).to_string(),
        mode: p.run_info.as_ref().and_then(mode_name),
        processes: Processes {
            plant: at(Role::Plant),
            estimator: at(Role::Estimator),
            controller: at(Role::Controller),
            logger: at(Role::Logger),
        },
        periods: plant.map(|h| h.periods),
        periods_per_s: plant.and_then(|h| per_s(h.handled_window, h.window_ns)),
        loop_latency_us: latency.map(|h| LatencyUs {
            p50: us(h.loop_latency_p50_ns),
            p99: us(h.loop_latency_p99_ns),
        }),
        tick_lateness_p99_us: plant.map(|h| us(h.tick_lateness_p99_ns)),
        deadline_misses: plant.map(|h| h.deadline_misses),
        deadline_misses_last_window: plant.map(|h| h.deadline_misses_window),
    }
}

/// Every pipeline at `now_ns`, in the order given.
pub fn snapshot(pipelines: &[PipelineObs], now_ns: u64) -> Snapshot {
    Snapshot {
        pipelines: pipelines
            .iter()
            .map(|p| pipeline_snapshot(p, now_ns))
            .collect(),
    }
}

/// The snapshot as `supervisor top --once --json` prints it.
pub fn to_json(s: &Snapshot) -> serde_json::Value {
    serde_json::to_value(s).unwrap_or_else(|_| serde_json::json!({ "pipelines": [] }))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nbeam_shared::health::role_index;

    const S: u64 = 1_000_000_000;
    pub const PREFIX: &str = "nbeam/adaptive/41873-0-5f3a9c2b1d40";

    /// A report of `role` with figures that tell the fields apart.
    pub fn report(role: Role, seq: u64, stamp_ns: u64) -> Health {
        let plant = role == Role::Plant;
        Health {
            seq,
            stamp_ns,
            window_ns: S,
            handled: 1000 * (seq + 1),
            handled_window: 1000,
            handling_p50_ns: 2_000,
            handling_p99_ns: 9_000,
            cpu_ns: 250_000_000 * (seq + 1),
            periods: if plant { 1000 * (seq + 1) } else { 0 },
            loop_latency_p50_ns: if plant { 40_000 } else { 0 },
            loop_latency_p99_ns: if plant { 80_000 } else { 0 },
            tick_lateness_p99_ns: if plant { 12_000 } else { 0 },
            deadline_misses: if plant { 3 } else { 0 },
            deadline_misses_window: if plant { 1 } else { 0 },
            restarts: 0,
            role: role_index(role),
            flags: 0,
            _pad: 0,
        }
    }

    /// A pipeline every role of which has sent two reports, the last at `t`.
    pub fn running_pipeline(t: u64) -> PipelineObs {
        let mut p = PipelineObs::new(PREFIX);
        p.run_info = Some(RunInfo {
            mode: run_modes::REALTIME,
            ..RunInfo::default()
        });
        for role in Role::ALL {
            let mut o = Observed::default();
            o.push(report(role, 0, t - S));
            o.push(report(role, 1, t));
            *p.process_mut(role) = Some(o);
        }
        p
    }

    #[test]
    fn the_scenario_is_the_middle_of_the_prefix() {
        assert_eq!(scenario_of(PREFIX), "adaptive");
        assert_eq!(scenario_of("nbeam-test/contract-x/12"), "contract-x");
        assert_eq!(scenario_of("solo"), "solo");
        assert_eq!(scenario_of("a/b"), "a/b");
    }

    #[test]
    fn a_process_is_running_ended_stale_waiting_or_absent() {
        let t = 100 * S;
        let mut o = Observed::default();
        assert_eq!(state_of(None, t), State::Absent);
        assert_eq!(state_of(Some(&o), t), State::Waiting);
        o.push(report(Role::Estimator, 0, t - S));
        assert_eq!(state_of(Some(&o), t), State::Running);
        assert_eq!(state_of(Some(&o), t - S + STALE_AFTER_NS + 1), State::Stale);
        o.push(Health {
            flags: FLAG_END,
            ..report(Role::Estimator, 1, t)
        });
        // The end flag wins over silence: the process said it was going.
        assert_eq!(state_of(Some(&o), t + 10 * STALE_AFTER_NS), State::Ended);
    }

    #[test]
    fn cpu_share_needs_two_reports_of_one_instance() {
        let a = report(Role::Controller, 0, 10 * S);
        let b = report(Role::Controller, 1, 11 * S);
        // A quarter of a second of CPU in one second.
        assert_eq!(cpu_percent(&a, &b), Some(25.0));
        assert_eq!(cpu_percent(&b, &a), None);
        let restarted = Health {
            restarts: 1,
            seq: 0,
            cpu_ns: 1_000,
            ..b
        };
        assert_eq!(cpu_percent(&a, &restarted), None);
        let one = Observed {
            latest: Some(a),
            previous: None,
        };
        assert_eq!(process_snapshot(Some(&one), 10 * S).cpu_percent, None);
    }

    #[test]
    fn rates_come_from_the_window() {
        let t = 50 * S;
        let s = pipeline_snapshot(&running_pipeline(t), t);
        let c = &s.processes.controller;
        assert_eq!(c.state, State::Running);
        assert_eq!(c.handled, Some(2000));
        assert_eq!(c.handled_per_s, Some(1000.0));
        assert_eq!(
            (c.handling_p50_us, c.handling_p99_us),
            (Some(2.0), Some(9.0))
        );
        assert_eq!((c.cpu_percent, c.cpu_s), (Some(25.0), Some(0.5)));
        assert_eq!(s.periods, Some(2000));
        assert_eq!(s.periods_per_s, Some(1000.0));
        assert_eq!(
            s.loop_latency_us,
            Some(LatencyUs {
                p50: 40.0,
                p99: 80.0
            })
        );
        assert_eq!(s.tick_lateness_p99_us, Some(12.0));
        assert_eq!(
            (s.deadline_misses, s.deadline_misses_last_window),
            (Some(3), Some(1))
        );
        assert_eq!(
            (s.scenario.as_str(), s.mode),
            ("adaptive", Some("realtime"))
        );
    }

    #[test]
    fn the_json_has_the_documented_shape() {
        let t = 50 * S;
        let mut p = running_pipeline(t);
        *p.process_mut(Role::Logger) = None;
        p.run_info = None;
        let j = to_json(&snapshot(&[p], t));
        let pipe = &j["pipelines"][0];
        let keys = |v: &serde_json::Value| -> Vec<String> {
            let mut k: Vec<String> = v.as_object().expect("object").keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(
            keys(pipe),
            [
                "deadline_misses",
                "deadline_misses_last_window",
                "loop_latency_us",
                "mode",
                "periods",
                "periods_per_s",
                "prefix",
                "processes",
                "scenario",
                "tick_lateness_p99_us"
            ]
        );
        assert_eq!(
            keys(&pipe["processes"]),
            ["controller", "estimator", "logger", "plant"]
        );
        assert_eq!(
            keys(&pipe["processes"]["plant"]),
            [
                "cpu_percent",
                "cpu_s",
                "handled",
                "handled_per_s",
                "handling_p50_us",
                "handling_p99_us",
                "restarts",
                "state"
            ]
        );
        assert_eq!(pipe["prefix"], PREFIX);
        assert_eq!(pipe["mode"], serde_json::Value::Null);
        assert_eq!(pipe["periods"], 2000);
        assert_eq!(pipe["loop_latency_us"]["p99"], 80.0);
        assert_eq!(pipe["processes"]["estimator"]["state"], "running");
        assert_eq!(pipe["processes"]["estimator"]["handled"], 2000);
        assert_eq!(pipe["processes"]["logger"]["state"], "absent");
        assert_eq!(
            pipe["processes"]["logger"]["handled"],
            serde_json::Value::Null
        );
        assert_eq!(
            to_json(&snapshot(&[], t)),
            serde_json::json!({ "pipelines": [] })
        );
    }

    #[test]
    fn an_empty_window_has_no_handling_percentiles() {
        let t = 10 * S;
        let idle = Health {
            handled_window: 0,
            handling_p50_ns: 0,
            handling_p99_ns: 0,
            ..report(Role::Logger, 0, t)
        };
        let o = Observed {
            latest: Some(idle),
            previous: None,
        };
        let s = process_snapshot(Some(&o), t);
        assert_eq!(s.handled_per_s, Some(0.0));
        assert_eq!((s.handling_p50_us, s.handling_p99_us), (None, None));
    }
}
