//! The logger as a process: subscribes to every topic, writes each sample to
//! its topic's CSV file as it arrives (flushed at least every
//! `pipeline.flush_interval`), joins the four samples of each period into a
//! record, and feeds the same metrics code the in-process simulator uses.

mod counts;
mod join;
mod recorder;
mod topics;

use std::collections::BTreeMap;
use std::time::Duration;

use serde::{Deserialize, Serialize};

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::config::WaitStrategy;
use nbeam_shared::ipc::{self, topic, Tap};
use nbeam_shared::node::{self, NodeArgs, ProcessReport};
use nbeam_shared::wait::Pacer;
use nbeam_shared::{Coefficients, Role, Scenario};

pub use counts::TopicCounts;

use crate::live::{self, LiveReport, LiveServer, ServedChannel};
use crate::mcap_log::{RunInfo, CHANNELS, TOPICS};
use crate::{Metrics, MetricsAccumulator, MetricsSpec};
use nbeam_shared::health::HealthInlet;
use nbeam_shared::health::{HealthMeter, HealthOutlet};
use nbeam_shared::samples::{Described, Health as HealthSample};
use recorder::{Outputs, OwnHealth, Recorder, Taps};

pub const ROLE: Role = Role::Logger;

/// The live stream's channel of health reports, after the sample channels.
pub const HEALTH_CHANNEL: usize = CHANNELS.len();

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoggerReport {
    #[serde(flatten)]
    pub process: ProcessReport,
    /// Periods joined into records.
    pub steps: u64,
    /// Periods given up because one of their samples never came.
    pub incomplete: u64,
    /// The log holds every period up to and including this one.
    pub complete_through: Option<u64>,
    pub topics: BTreeMap<String, TopicCounts>,
    pub truth_expected: bool,
    pub metrics: Metrics,
    pub trajectory_digest: String,
    /// State after the last period (from the plant's end marker) and the last `K̂1`.
    pub final_state: FinalState,
    /// What the live stream served, when the run had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveReport>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct FinalState {
    pub x1: f64,
    pub x2: f64,
    pub k1_hat: f64,
}

fn truth_expected(scenario: &Scenario) -> bool {
    scenario.simulated_plant()
}

pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let report = record(args, &scenario)?;
    node::write_report(&args.run_dir, ROLE, &report)
}

fn run_info(args: &NodeArgs, scenario: &Scenario) -> RunInfo {
    RunInfo {
        scenario: scenario.name.clone(),
        mode: scenario.pipeline.mode.as_str().to_string(),
        ts: scenario.timing.ts,
        prefix: args.prefix.clone(),
        scenario_toml: std::fs::read_to_string(&args.scenario).ok(),
    }
}

fn metrics_for(scenario: &Scenario, with_truth: bool) -> MetricsAccumulator {
    let coefficients = scenario
        .model
        .stated_coefficients()
        .unwrap_or(Coefficients::PAPER);
    MetricsAccumulator::new(MetricsSpec::for_scenario(
        scenario,
        with_truth.then_some(coefficients.k1),
    ))
}

/// The live stream's server, when the scenario asks for one: every sample
/// channel, decimated as each client asks, and the processes' health
/// reports (channel [`HEALTH_CHANNEL`], never decimated).
fn start_live(scenario: &Scenario, run: &RunInfo) -> anyhow::Result<Option<LiveServer>> {
    let Some(config) = &scenario.pipeline.live else {
        return Ok(None);
    };
    let mut channels: Vec<ServedChannel> = CHANNELS
        .iter()
        .zip(0u32..)
        .map(|(desc, id)| ServedChannel {
            advertised: live::channel_of(desc, id),
            decimated: true,
        })
        .collect();
    channels.push(ServedChannel {
        advertised: live::channel_of(&HealthSample::DESC, HEALTH_CHANNEL as u32),
        decimated: false,
    });
    let metadata = [
        ("scenario", run.scenario.as_str()),
        ("mode", run.mode.as_str()),
        ("prefix", run.prefix.as_str()),
    ];
    let server = LiveServer::start(
        &config.listen,
        config.backlog,
        &format!("nbeam {}", run.prefix),
        &metadata,
        channels,
    )?;
    eprintln!("logger: live stream on ws://{}/", server.local_addr());
    Ok(Some(server))
}

/// Subscribe, record the run, and report on it.
fn record(args: &NodeArgs, scenario: &Scenario) -> anyhow::Result<LoggerReport> {
    let started = monotonic_ns();
    let with_truth = truth_expected(scenario);
    let node = ipc::node(ROLE)?;
    let prefix = &args.prefix;
    let d = ipc::Delivery::for_mode(scenario.pipeline.mode);
    let taps = Taps {
        measurements: Tap::open(&node, prefix, topic::MEASUREMENT, d)?,
        truths: Tap::open(&node, prefix, topic::TRUTH, d)?,
        estimates: Tap::open(&node, prefix, topic::ESTIMATE, d)?,
        commands: Tap::open(&node, prefix, topic::COMMAND, d)?,
    };
    // `poll` (the real-time default) opens no listeners, so the notifications
    // wake only the next stage; `event` wakes on every sample of every topic,
    // and each producer then pays for waking the logger on every publish.
    let settings = scenario.settings(ROLE);
    let strategy = settings.wait.strategy;
    let listeners = match strategy {
        WaitStrategy::Poll => Vec::new(),
        _ => TOPICS
            .iter()
            .map(|t| ipc::listener(&node, prefix, t))
            .collect::<Result<Vec<_>, _>>()?,
    };
    let waitset = ipc::waitset()?;
    let _guards = listeners
        .iter()
        .map(|l| ipc::attach(&waitset, l))
        .collect::<Result<Vec<_>, _>>()?;
    let mut pacer = Pacer::new(settings.poll_ns);
    let flush_every = (scenario.pipeline.flush_interval * 1e9) as u64;
    let wait = || match strategy {
        WaitStrategy::Poll => Ok(pacer.wait()),
        _ => ipc::wait(&waitset, Duration::from_nanos(flush_every), || {
            listeners.iter().for_each(ipc::drain)
        }),
    };

    let run = run_info(args, scenario);
    let live = start_live(scenario, &run)?;
    // Only a live stream forwards the health reports; one that cannot be
    // read is left out, as health never fails a run.
    let health_inlets = match live {
        Some(_) => Role::ALL
            .iter()
            .filter_map(|&r| match HealthInlet::open(&node, prefix, r) {
                Ok(inlet) => Some(inlet),
                Err(e) => {
                    eprintln!("logger: live stream without {r}'s health: {e}");
                    None
                }
            })
            .collect(),
        None => Vec::new(),
    };
    let outputs = Outputs {
        dir: &args.run_dir,
        run: &run,
        csv: scenario.pipeline.csv,
        live,
        health_inlets,
    };
    let mut recorder = Recorder::create(
        outputs,
        taps,
        metrics_for(scenario, with_truth),
        with_truth,
        flush_every,
    )?;
    let mut process = ProcessReport::new(ROLE);
    process.apply_settings(&settings);
    let mut health = OwnHealth {
        meter: HealthMeter::new(ROLE, args.restarts),
        outlet: HealthOutlet::open_or_warn(&node, prefix, ROLE),
    };
    let ended_by = recorder.run(&mut process, &mut health, wait)?;
    let report = recorder.finish(process, started, ended_by);
    health.publish_final();
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{K1Window, Lemma1Check, Lemma1Report};

    fn report() -> LoggerReport {
        let check = Lemma1Check {
            initial: -5.0,
            bound: 0.75,
            reached_at: Some(0.5),
            respected: true,
            trivial: false,
        };
        let metrics = Metrics {
            ts: 1e-3,
            samples: 10_000,
            u_l2: 1.0 / 3.0,
            u_inf: 2.5,
            u_rms: 0.1,
            uc_l2: 0.2,
            uc_inf: 3.0,
            uc_rms: 0.3,
            ey_l2: 1e-300,
            ey_inf: 5e-3,
            ey_rms: 7e-5,
            ex_l2: Some(0.1 + 0.2),
            ex_inf: None,
            ex_rms: Some(1e-9),
            settling_time: Some(1.234),
            settling_band: 1e-3,
            settling_definition: crate::metrics::settling_definition(1e-3),
            prescribed_time_bound: Some(0.75),
            lemma1: Lemma1Report {
                s2: Some(check),
                observer_s: None,
            },
            k1_within_5pct_at: Some(0.05),
            k1_error_windows: vec![K1Window {
                from: 0.0,
                to: 0.1,
                mean_abs_error: 3.25,
                max_abs_error: 77.4,
            }],
        };
        let mut process = ProcessReport::new(ROLE);
        process.handled = 40_000;
        process.ended_by = "end of run".to_string();
        process.counters.insert("repaired".to_string(), 2);
        LoggerReport {
            process,
            steps: 10_000,
            incomplete: 1,
            complete_through: Some(4_999),
            topics: TOPICS
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    let counts = TopicCounts {
                        received: 10_000 - i as u64,
                        lost: i as u64,
                        duplicates: 0,
                        ended: i != 1,
                    };
                    (t.to_string(), counts)
                })
                .collect(),
            truth_expected: true,
            metrics,
            trajectory_digest: "0123456789abcdef".to_string(),
            final_state: FinalState {
                x1: -1e-7,
                x2: 3e-6,
                k1_hat: 97.4,
            },
            live: None,
        }
    }

    #[test]
    fn a_report_reads_back_as_written() {
        // What the supervisor relies on when it reads the report typed.
        let written = report();
        let text = serde_json::to_string_pretty(&written).expect("serialise");
        let read: LoggerReport = serde_json::from_str(&text).expect("parse");
        assert_eq!(read, written);
    }
}
