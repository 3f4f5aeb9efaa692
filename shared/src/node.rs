//! What every pipeline process shares: its command line, start-up, the
//! report it leaves in the run directory, and the loop of a stage that turns
//! one topic into another.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::clock::{cpu_time_s, monotonic_ns};
use crate::ipc::{self, Inlet, Ipc, Outlet, Wake};
use crate::rt::RtReport;
use crate::wait::WaitPolicy;
use crate::{ConfigError, Scenario};

/// The arguments the supervisor passes to every process.
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    /// The run's resolved scenario (the copy in the run directory).
    #[arg(long)]
    pub scenario: PathBuf,
    /// The run's service prefix: services are `<prefix>/<topic>`.
    #[arg(long)]
    pub prefix: String,
    /// Where the process writes its report.
    #[arg(long)]
    pub run_dir: PathBuf,
}

/// A standalone process's command line.
#[derive(Debug, clap::Parser)]
pub struct NodeCli {
    #[command(flatten)]
    pub args: NodeArgs,
}

/// Exit status of a process whose scenario is invalid.
pub const EXIT_CONFIG: u8 = 2;

/// Turn a process's result into its exit status, printing the error.
pub fn exit_with(role: &str, result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{role}: {e:#}");
            if e.downcast_ref::<ConfigError>().is_some() {
                ExitCode::from(EXIT_CONFIG)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Load the run's scenario; the pipeline needs stated coefficients (the
/// supervisor resolves `[model.beam]` before it writes the run's copy).
pub fn load_scenario(args: &NodeArgs) -> anyhow::Result<Scenario> {
    let scenario = Scenario::load(&args.scenario)?;
    if scenario.model.beam.is_some() {
        anyhow::bail!(
            "{}: [model.beam] must be resolved to k1, k2, g before a pipeline process reads it (the supervisor does this)",
            args.scenario.display()
        );
    }
    Ok(scenario)
}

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
    pub fn new(role: &str) -> ProcessReport {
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
    pub fn apply_realtime(&mut self, scenario: &Scenario) {
        let wait = scenario.wait_strategy(&self.role);
        let mut cfg = scenario.processes.get(&self.role).cloned();
        if scenario.pipeline.mode == crate::config::ClockMode::Realtime
            && matches!(
                wait,
                crate::config::WaitStrategy::Hybrid | crate::config::WaitStrategy::Spin
            )
        {
            let cfg = cfg.get_or_insert_with(Default::default);
            cfg.timer_slack_ns = cfg
                .timer_slack_ns
                .or(Some(crate::config::DEFAULT_TIMER_SLACK_NS));
        }
        self.realtime = crate::rt::apply(cfg.as_ref());
        for refused in self.realtime.refused() {
            eprintln!(
                "{}: real-time option processes.{}.{refused}; continuing without it",
                self.role, self.role
            );
        }
        self.wait = wait.as_str().to_string();
    }
}

/// `<run_dir>/<role>.report.json`.
pub fn report_path(run_dir: &Path, role: &str) -> PathBuf {
    run_dir.join(format!("{role}.report.json"))
}

/// Write a report atomically (temporary file, then rename) so a reader never
/// sees half of it.
pub fn write_report<R: Serialize>(run_dir: &Path, role: &str, report: &R) -> anyhow::Result<()> {
    let path = report_path(run_dir, role);
    let tmp = path.with_extension("json.tmp");
    let text = serde_json::to_string_pretty(report).context("serialising the report")?;
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// A sample that can end a run.
pub trait Sequenced {
    fn seq(&self) -> u64;
    fn is_end(&self) -> bool;
    /// CLOCK_MONOTONIC when the producer published it.
    fn stamp_ns(&self) -> u64;
    /// Every value the receiver computes with is finite.
    fn finite(&self) -> bool;
}

/// What a receiving stage does with an input sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Step it.
    Accept,
    /// An old or repeated period, already answered: drop it.
    Stale,
    /// A value is NaN or infinite: answer it without stepping on it.
    NonFinite,
    /// Stamped before the previous sample: answer it without stepping on it.
    TimeBackwards,
}

/// Judge `sample` given the next expected `seq` and the previous sample's
/// stamp. A stage never steps on what it rejects, so one bad sample from a
/// foreign producer cannot poison its state (an EKF fed one NaN stays NaN).
pub fn judge<I: Sequenced>(sample: &I, expected_seq: u64, last_stamp_ns: u64) -> Verdict {
    if sample.seq() < expected_seq {
        Verdict::Stale
    } else if !sample.finite() {
        Verdict::NonFinite
    } else if sample.stamp_ns() < last_stamp_ns {
        Verdict::TimeBackwards
    } else {
        Verdict::Accept
    }
}

/// The loop of a stage that maps each sample of `input` to one of `output`
/// (the estimator and the controller): block on the input's event, drain it,
/// step every waiting sample in order, publish, repeat until the end marker
/// or SIGTERM. `end` builds the output's end marker from the input's;
/// `reject` the answer to a rejected input (see [`judge`]), so the period
/// still gets its output and the controller answers with the safe command.
pub fn run_transform<I, O>(
    role: &str,
    args: &NodeArgs,
    scenario: &Scenario,
    topics: (&str, &str),
    mut step: impl FnMut(&I) -> O,
    end: impl Fn(&I) -> O,
    reject: impl Fn(&I) -> O,
) -> anyhow::Result<ProcessReport>
where
    I: std::fmt::Debug + ZeroCopySend + Copy + Sequenced + 'static,
    O: std::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    let started = monotonic_ns();
    let mut report = ProcessReport::new(role);
    report.apply_realtime(scenario);
    let policy = WaitPolicy::for_role(scenario, role);
    let realtime = scenario.pipeline.mode == crate::config::ClockMode::Realtime;
    let ts_ns = (scenario.timing.ts * 1e9).round() as u64;
    let node = ipc::node(role)?;
    let delivery = ipc::Delivery::for_mode(scenario.pipeline.mode);
    let inlet = Inlet::<I>::open(&node, &args.prefix, topics.0, delivery)?;
    let outlet = Outlet::<O>::open(&node, &args.prefix, topics.1, delivery)?;

    let mut handling = ns_histogram();
    let startup = Duration::from_secs_f64(scenario.pipeline.startup_timeout);
    let input_timeout = Duration::from_secs_f64(scenario.input_timeout(role));
    let mut last_input = monotonic_ns();
    let mut seen_any = false;
    let mut expected: u64 = 0;
    let mut last_stamp: u64 = 0;
    let (mut rejected_stale, mut rejected_non_finite, mut rejected_time) = (0u64, 0u64, 0u64);
    let mut next_due: Option<u64> = None;
    loop {
        let patience = if seen_any {
            input_timeout
        } else {
            startup + input_timeout
        };
        let idle = Duration::from_nanos(monotonic_ns().saturating_sub(last_input));
        if idle >= patience {
            anyhow::bail!(
                "no sample on {} for {:.1} s: the producer is dead or hung",
                inlet.name(),
                idle.as_secs_f64()
            );
        }
        let deadline = monotonic_ns() + (patience - idle).as_nanos() as u64;
        let wake = policy.wait(
            inlet.listener(),
            || inlet.has_samples(),
            || inlet.drain(),
            next_due,
            deadline,
        )?;
        if wake == Wake::TerminationRequested {
            let counts = [rejected_stale, rejected_non_finite, rejected_time];
            return Ok(finish(report, &handling, counts, started, "terminated"));
        }
        while let Some(sample) = inlet.try_receive()? {
            let taken = monotonic_ns();
            last_input = taken;
            seen_any = true;
            if sample.is_end() {
                outlet.send(end(&sample))?;
                let counts = [rejected_stale, rejected_non_finite, rejected_time];
                return Ok(finish(report, &handling, counts, started, "end of run"));
            }
            match judge(&sample, expected, last_stamp) {
                Verdict::Accept => {}
                Verdict::Stale => {
                    // A sample from the past would rewind the stage's state.
                    report.rejected += 1;
                    rejected_stale += 1;
                    continue;
                }
                verdict => {
                    report.rejected += 1;
                    if verdict == Verdict::NonFinite {
                        rejected_non_finite += 1;
                    } else {
                        rejected_time += 1;
                    }
                    expected = sample.seq() + 1;
                    outlet.send(reject(&sample))?;
                    continue;
                }
            }
            expected = sample.seq() + 1;
            last_stamp = sample.stamp_ns();
            if realtime {
                // The producer runs on the plant's schedule: the next sample
                // follows this one by one period.
                next_due = Some(sample.stamp_ns() + ts_ns);
            }
            let out = step(&sample);
            outlet.send(out)?;
            handling.saturating_record(monotonic_ns().saturating_sub(taken));
            report.handled += 1;
        }
    }
}

/// Close a stage's report: handling times and what it rejected, by reason.
fn finish(
    mut report: ProcessReport,
    handling: &Histogram<u64>,
    [stale, non_finite, time_backwards]: [u64; 3],
    started: u64,
    ended_by: &str,
) -> ProcessReport {
    report.handling_us = Percentiles::of(handling);
    for (name, n) in [
        ("rejected_stale", stale),
        ("rejected_non_finite", non_finite),
        ("rejected_time_backwards", time_backwards),
    ] {
        report.counters.insert(name.to_string(), n);
    }
    report.close(started, ended_by);
    report
}

impl Sequenced for crate::samples::Measurement {
    fn finite(&self) -> bool {
        [
            self.t,
            self.y,
            self.x_measured[0],
            self.x_measured[1],
            self.u_applied,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
    fn is_end(&self) -> bool {
        self.flags & crate::samples::FLAG_END != 0
    }
}

impl Sequenced for crate::samples::Estimate {
    fn finite(&self) -> bool {
        // The covariance is the estimator's business; the controller uses these.
        [self.x_hat[0], self.x_hat[1], self.k1_hat]
            .iter()
            .all(|v| v.is_finite())
    }
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
    fn is_end(&self) -> bool {
        self.flags & crate::samples::FLAG_END != 0
    }
}

impl Sequenced for crate::samples::Command {
    fn finite(&self) -> bool {
        self.u.is_finite()
    }
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
    fn is_end(&self) -> bool {
        self.flags & crate::samples::FLAG_END != 0
    }
}

impl Sequenced for crate::samples::PlantTruth {
    fn finite(&self) -> bool {
        [self.t, self.x[0], self.x[1], self.d]
            .iter()
            .all(|v| v.is_finite())
    }
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
    fn is_end(&self) -> bool {
        self.flags & crate::samples::FLAG_END != 0
    }
}

/// Helper for process mains: the node's type for callers that hold one.
pub type IpcNode = iceoryx2::node::Node<Ipc>;
