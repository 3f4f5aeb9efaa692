//! The simulated plant as a process, and the clock of the pipeline.
//!
//! At tick `k` it publishes measurement `k`, waits for command `k`, publishes
//! truth `k` with the command it applied, and integrates one period. In
//! real time, tick `k` is due at `t0 + k Ts` on CLOCK_MONOTONIC; a command that
//! misses its deadline is counted and the previous command is held, and after
//! `max_consecutive_misses` in a row the safe command is applied. In
//! lockstep the plant never sleeps and waits for every command.

use std::time::Duration;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use nbeam_shared::clock::{monotonic_ns, until};
use nbeam_shared::config::ClockMode;
use nbeam_shared::ipc::{self, control, topic, Inlet, Outlet, Wake};
use nbeam_shared::node::{self, ns_histogram, NodeArgs, Percentiles, ProcessReport};
use nbeam_shared::samples::{plant_flags, Command, Measurement, PlantStatus, PlantTruth, FLAG_END};
use nbeam_shared::wait::WaitPolicy;
use nbeam_shared::{Coefficients, Scenario};

use crate::SimulatedPlant;

pub const ROLE: &str = "plant";

/// Lead time between the start request and tick 0.
const START_LEAD_NS: u64 = 2_000_000;
/// How often the plant publishes its status.
const STATUS_PERIOD_NS: u64 = 100_000_000;

/// The plant's report: the loop's timing and what it corrected.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PlantReport {
    #[serde(flatten)]
    pub process: ProcessReport,
    pub mode: String,
    pub ticks: u64,
    /// Seconds from tick 0 to the end of the last period.
    #[serde(default)]
    pub loop_s: f64,
    /// Command `k` received minus measurement `k` sent.
    pub loop_latency_us: Percentiles,
    /// Actual minus scheduled tick time (real time only).
    pub tick_lateness_us: Percentiles,
    pub deadline_misses: u64,
    /// Commands that arrived after their deadline (discarded).
    pub late_commands: u64,
    /// Periods in which the safe command was applied.
    pub safe_command_periods: u64,
    pub saturated: u64,
    pub non_finite_replaced: u64,
}

pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let report = run_loop(args, &scenario)?;
    node::write_report(&args.run_dir, ROLE, &report)
}

fn wait_for_start(
    control: &iceoryx2::port::listener::Listener<ipc::Ipc>,
    timeout: Duration,
) -> anyhow::Result<bool> {
    let deadline = monotonic_ns() + timeout.as_nanos() as u64;
    loop {
        let mut start = false;
        let mut stop = false;
        let wake = ipc::wait_events(control, until(deadline), |e| match e.id.as_value() {
            control::START => start = true,
            control::STOP => stop = true,
            _ => {}
        })
        .context("waiting for the start request")?;
        if wake == Wake::TerminationRequested || stop {
            return Ok(false);
        }
        if start {
            return Ok(true);
        }
        if monotonic_ns() >= deadline {
            anyhow::bail!(
                "no start request within {:.1} s (pipeline.startup_timeout): the supervisor did not see every process connect",
                timeout.as_secs_f64()
            );
        }
    }
}

fn run_loop(args: &NodeArgs, scenario: &Scenario) -> anyhow::Result<PlantReport> {
    let started = monotonic_ns();
    let p = &scenario.pipeline;
    let coefficients = scenario
        .model
        .stated_coefficients()
        .unwrap_or(Coefficients::PAPER);
    let mut plant = SimulatedPlant::new(scenario, coefficients);

    let node = ipc::node(ROLE)?;
    let prefix = &args.prefix;
    let delivery = ipc::Delivery::for_mode(p.mode);
    let measurements = Outlet::<Measurement>::open(&node, prefix, topic::MEASUREMENT, delivery)?;
    let truths = Outlet::<PlantTruth>::open(&node, prefix, topic::TRUTH, delivery)?;
    // Progress is informational: it never holds the plant back.
    let status =
        Outlet::<PlantStatus>::open(&node, prefix, topic::STATUS, ipc::Delivery::Overwrite)?;
    let commands = Inlet::<Command>::open(&node, prefix, topic::COMMAND, delivery)?;
    let (_, control_service) = ipc::open_event(&node, prefix, topic::CONTROL)?;
    let control = control_service
        .listener_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{prefix}/control: create listener: {e:?}"))?;

    let mut report = PlantReport {
        process: ProcessReport::new(ROLE),
        mode: p.mode.as_str().to_string(),
        ..PlantReport::default()
    };
    report.process.apply_realtime(scenario);
    let policy = WaitPolicy::for_role(scenario, ROLE);
    if !wait_for_start(&control, Duration::from_secs_f64(p.startup_timeout))? {
        report.process.close(started, "stopped before start");
        return Ok(report);
    }

    let ts_ns = (scenario.timing.ts * 1e9).round() as u64;
    let deadline_ns = (p.deadline_fraction * ts_ns as f64) as u64;
    let input_timeout = scenario.input_timeout(ROLE);
    let input_timeout_ns = (input_timeout * 1e9) as u64;
    let mut latency = ns_histogram();
    let mut lateness = ns_histogram();
    let mut handling = ns_histogram();
    let mut last_good_u = p.safe_command;
    let mut consecutive_misses: u32 = 0;
    let mut next_status = monotonic_ns();
    let steps = scenario.timing.steps();
    let t0 = monotonic_ns() + START_LEAD_NS;
    let loop_start = match p.mode {
        ClockMode::Realtime => t0,
        ClockMode::Lockstep => monotonic_ns(),
    };
    let mut ended_by = "end of run";

    for k in 0..steps {
        let scheduled = t0 + k * ts_ns;
        if p.mode == ClockMode::Realtime {
            policy.start_tick(scheduled);
            lateness.saturating_record(monotonic_ns().saturating_sub(scheduled));
        }
        let mut stop = false;
        let _ = control.try_wait(|e| stop |= e.id.as_value() == control::STOP);
        if stop {
            ended_by = "stopped";
            break;
        }

        let tick_start = monotonic_ns();
        let (m, truth) = plant.measure();
        let sent = monotonic_ns();
        measurements.send(Measurement {
            seq: m.seq,
            t: m.t,
            stamp_ns: sent,
            y: m.y,
            x_measured: m.x_measured,
            u_applied: m.u_applied_prev,
            flags: 0,
            _pad: 0,
        })?;
        let handled_ns = monotonic_ns() - tick_start;

        let due = match p.mode {
            ClockMode::Realtime => scheduled + deadline_ns,
            ClockMode::Lockstep => sent + input_timeout_ns,
        };
        let mut command = None;
        let mut terminated = false;
        'wait: loop {
            while let Some(c) = commands.try_receive()? {
                if c.seq == k {
                    latency.saturating_record(monotonic_ns().saturating_sub(sent));
                    command = Some(c);
                    break 'wait;
                } else if c.seq < k {
                    report.late_commands += 1;
                }
            }
            if monotonic_ns() >= due {
                break;
            }
            if policy.wait(
                commands.listener(),
                || commands.has_samples(),
                || commands.drain(),
                None,
                due,
            )? == Wake::TerminationRequested
            {
                terminated = true;
                break;
            }
        }
        if terminated {
            ended_by = "terminated";
            break;
        }

        let after_command = monotonic_ns();
        let mut flags = 0;
        let u_request = match command {
            Some(c) => {
                consecutive_misses = 0;
                last_good_u = c.u;
                c.u
            }
            None if p.mode == ClockMode::Lockstep => {
                anyhow::bail!(
                    "no command {k} on {} within {:.1} s (input timeout): the estimator or the controller is dead or hung",
                    commands.name(),
                    input_timeout
                );
            }
            None => {
                report.deadline_misses += 1;
                consecutive_misses += 1;
                flags |= plant_flags::DEADLINE_MISSED;
                if consecutive_misses >= p.max_consecutive_misses {
                    report.safe_command_periods += 1;
                    flags |= plant_flags::SAFE_COMMAND;
                    p.safe_command
                } else {
                    last_good_u
                }
            }
        };
        let applied = plant.advance(u_request);
        if applied.limited {
            flags |= plant_flags::SATURATED;
        }
        if applied.replaced {
            flags |= plant_flags::NON_FINITE_REPLACED;
        }
        truths.send(PlantTruth {
            seq: truth.seq,
            t: truth.t,
            stamp_ns: monotonic_ns(),
            x: truth.x,
            d: truth.d,
            u_applied: applied.u,
            flags,
            _pad: 0,
        })?;
        handling.saturating_record(handled_ns + (monotonic_ns() - after_command));
        report.ticks += 1;

        if sent >= next_status {
            next_status = sent + STATUS_PERIOD_NS;
            status.send(PlantStatus {
                seq: k,
                t: m.t,
                loop_latency_p99_ns: latency.value_at_quantile(0.99),
                deadline_misses: report.deadline_misses,
            })?;
        }
    }

    report.loop_s = monotonic_ns().saturating_sub(loop_start) as f64 * 1e-9;
    // The end marker on every topic the plant owns lets each stage stop.
    let (m, truth) = plant.measure();
    measurements.send(Measurement {
        seq: m.seq,
        t: m.t,
        stamp_ns: monotonic_ns(),
        y: m.y,
        x_measured: m.x_measured,
        u_applied: m.u_applied_prev,
        flags: FLAG_END,
        _pad: 0,
    })?;
    truths.send(PlantTruth {
        seq: truth.seq,
        t: truth.t,
        stamp_ns: monotonic_ns(),
        x: truth.x,
        d: truth.d,
        u_applied: f64::NAN,
        flags: FLAG_END,
        _pad: 0,
    })?;

    let counters = plant.counters();
    report.saturated = counters.saturated;
    report.non_finite_replaced = counters.non_finite_replaced;
    report.loop_latency_us = Percentiles::of(&latency);
    report.tick_lateness_us = Percentiles::of(&lateness);
    report.process.handled = report.ticks;
    report.process.handling_us = Percentiles::of(&handling);
    report.process.close(started, ended_by);
    Ok(report)
}

/// Read a plant report back (the supervisor's side).
pub fn read_report(path: &std::path::Path) -> anyhow::Result<PlantReport> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}
