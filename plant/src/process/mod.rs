//! The simulated plant as a process, and the clock of the pipeline.
//!
//! At tick `k` it publishes measurement `k`, waits for command `k`, publishes
//! truth `k` with the command it applied, and integrates one period. In
//! real time, tick `k` is due at `t0 + k Ts` on CLOCK_MONOTONIC; a command that
//! misses its deadline is counted and the previous command is held, and after
//! `max_consecutive_misses` in a row the safe command is applied. In
//! lockstep the plant never sleeps and waits for every command.

mod ports;
mod watchdog;

use std::time::Duration;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::config::{ClockMode, PipelineConfig, RoleSettings};
use nbeam_shared::ipc::{self, Wake};
use nbeam_shared::node::{self, ns_histogram, NodeArgs, Percentiles, ProcessReport};
use nbeam_shared::samples::{plant_flags, Command, PlantStatus};
use nbeam_shared::{Role, Scenario};

use crate::SimulatedPlant;
use ports::Ports;
pub use watchdog::{Source, Watchdog};

pub const ROLE: Role = Role::Plant;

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

/// How a run of the loop ended.
enum Ending {
    EndOfRun,
    Stopped,
    Terminated,
}

impl Ending {
    fn as_str(&self) -> &'static str {
        match self {
            Ending::EndOfRun => "end of run",
            Ending::Stopped => "stopped",
            Ending::Terminated => "terminated",
        }
    }
}

/// The loop's clock and what it measures.
struct Clock<'a> {
    pipeline: &'a PipelineConfig,
    settings: RoleSettings,
    t0: u64,
    ts_ns: u64,
    deadline_ns: u64,
    latency: Histogram<u64>,
    lateness: Histogram<u64>,
    handling: Histogram<u64>,
    next_status: u64,
}

impl Clock<'_> {
    fn realtime(&self) -> bool {
        self.pipeline.mode == ClockMode::Realtime
    }

    /// Begin tick `k` on time (real time) and record how late it began.
    fn start_tick(&mut self, k: u64) -> u64 {
        let scheduled = self.t0 + k * self.ts_ns;
        if self.realtime() {
            self.settings.wait.start_tick(scheduled);
            self.lateness
                .saturating_record(monotonic_ns().saturating_sub(scheduled));
        }
        scheduled
    }

    /// When command `k` is due: its deadline in real time, the input
    /// timeout in lockstep.
    fn due(&self, scheduled: u64, sent: u64) -> u64 {
        if self.realtime() {
            scheduled + self.deadline_ns
        } else {
            sent + (self.settings.input_timeout_s * 1e9) as u64
        }
    }
}

fn run_loop(args: &NodeArgs, scenario: &Scenario) -> anyhow::Result<PlantReport> {
    let started = monotonic_ns();
    let p = &scenario.pipeline;
    let mut plant = SimulatedPlant::new(scenario, scenario.model.coefficients());
    let node = ipc::node(ROLE)?;
    let ports = Ports::open(&node, &args.prefix, p.mode)?;
    let settings = scenario.settings(ROLE);
    let mut report = PlantReport {
        process: ProcessReport::new(ROLE),
        mode: p.mode.as_str().to_string(),
        ..PlantReport::default()
    };
    report.process.apply_settings(&settings);
    if !ports.wait_for_start(Duration::from_secs_f64(p.startup_timeout))? {
        report.process.close(started, "stopped before start");
        return Ok(report);
    }
    let ts_ns = (scenario.timing.ts * 1e9).round() as u64;
    let t0 = monotonic_ns() + START_LEAD_NS;
    let mut clock = Clock {
        pipeline: p,
        settings,
        t0,
        ts_ns,
        deadline_ns: (p.deadline_fraction * ts_ns as f64) as u64,
        latency: ns_histogram(),
        lateness: ns_histogram(),
        handling: ns_histogram(),
        next_status: monotonic_ns(),
    };
    let loop_start = if clock.realtime() { t0 } else { monotonic_ns() };
    let mut watchdog = Watchdog::new(p.max_consecutive_misses, p.safe_command);
    let mut ending = Ending::EndOfRun;
    for k in 0..scenario.timing.steps() {
        if let Some(e) = tick(
            k,
            &mut plant,
            &ports,
            &mut clock,
            &mut watchdog,
            &mut report,
        )? {
            ending = e;
            break;
        }
    }
    report.loop_s = monotonic_ns().saturating_sub(loop_start) as f64 * 1e-9;
    let (m, truth) = plant.measure();
    ports.send_end(&m, &truth)?;
    close(report, &plant, &clock, started, ending)
}

/// One period: measurement `k` out, command `k` in (or the watchdog's),
/// truth `k` out, one period integrated. `Some` when the run ends here.
fn tick(
    k: u64,
    plant: &mut SimulatedPlant,
    ports: &Ports,
    clock: &mut Clock,
    watchdog: &mut Watchdog,
    report: &mut PlantReport,
) -> anyhow::Result<Option<Ending>> {
    let scheduled = clock.start_tick(k);
    if ports.stop_requested() {
        return Ok(Some(Ending::Stopped));
    }
    let tick_start = monotonic_ns();
    let (m, truth) = plant.measure();
    let sent = ports.send_measurement(&m, 0)?;
    let handled_ns = monotonic_ns() - tick_start;
    let Some(command) = await_command(k, ports, clock, report, sent, scheduled)? else {
        return Ok(Some(Ending::Terminated));
    };
    let after_command = monotonic_ns();
    if command.is_none() && !clock.realtime() {
        anyhow::bail!(
            "no command {k} on {} within {:.1} s (input timeout): the estimator or the controller is dead or hung",
            ports.commands.name(),
            clock.settings.input_timeout_s
        );
    }
    let (u_request, source) = watchdog.decide(command.map(|c| c.u));
    report.deadline_misses += u64::from(source != Source::Fresh);
    report.safe_command_periods += u64::from(source == Source::Safe);
    let applied = plant.advance(u_request);
    let mut flags = source.flags();
    if applied.limited {
        flags |= plant_flags::SATURATED;
    }
    if applied.replaced {
        flags |= plant_flags::NON_FINITE_REPLACED;
    }
    ports.send_truth(&truth, applied.u, flags)?;
    clock
        .handling
        .saturating_record(handled_ns + (monotonic_ns() - after_command));
    report.ticks += 1;
    if sent >= clock.next_status {
        clock.next_status = sent + STATUS_PERIOD_NS;
        ports.status.send(PlantStatus {
            seq: k,
            t: m.t,
            loop_latency_p99_ns: clock.latency.value_at_quantile(0.99),
            deadline_misses: report.deadline_misses,
        })?;
    }
    Ok(None)
}

/// Wait until command `k` arrives or it is due. `None` on SIGTERM/SIGINT,
/// `Some(None)` when it did not come in time; older commands are late and
/// counted.
fn await_command(
    k: u64,
    ports: &Ports,
    clock: &mut Clock,
    report: &mut PlantReport,
    sent: u64,
    scheduled: u64,
) -> anyhow::Result<Option<Option<Command>>> {
    let due = clock.due(scheduled, sent);
    let commands = &ports.commands;
    loop {
        while let Some(c) = commands.try_receive()? {
            if c.seq == k {
                clock
                    .latency
                    .saturating_record(monotonic_ns().saturating_sub(sent));
                return Ok(Some(Some(c)));
            } else if c.seq < k {
                report.late_commands += 1;
            }
        }
        if monotonic_ns() >= due {
            return Ok(Some(None));
        }
        let wake = clock.settings.wait.wait_on(commands, None, due)?;
        if wake == Wake::TerminationRequested {
            return Ok(None);
        }
    }
}

fn close(
    mut report: PlantReport,
    plant: &SimulatedPlant,
    clock: &Clock,
    started: u64,
    ending: Ending,
) -> anyhow::Result<PlantReport> {
    let counters = plant.counters();
    report.saturated = counters.saturated;
    report.non_finite_replaced = counters.non_finite_replaced;
    report.loop_latency_us = Percentiles::of(&clock.latency);
    report.tick_lateness_us = Percentiles::of(&clock.lateness);
    report.process.handled = report.ticks;
    report.process.handling_us = Percentiles::of(&clock.handling);
    report.process.close(started, ending.as_str());
    Ok(report)
}
