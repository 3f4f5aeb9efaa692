//! The loop on the actuator side. At tick `k` it reads the hardware,
//! publishes measurement `k`, waits for command `k`, decides what to apply
//! (the command, the one held, or the safe command), writes it to the
//! hardware, publishes truth `k` where the hardware has one, and publishes
//! its status about ten times a second and its health once a second. At the
//! end it sends the end marker and its last health report, stops the
//! hardware and writes the report.

use std::time::Duration;

use anyhow::Context;

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::health::{HealthMeter, HealthOutlet};
use nbeam_shared::ipc::{self, Delivery, Wake};
use nbeam_shared::node::{self, NodeArgs, Percentiles, ProcessReport};
use nbeam_shared::samples::{measurement_flags, plant_flags, Command, PlantStatus, RunInfo};
use nbeam_shared::{Role, Scenario};

use crate::clock::Clock;
use crate::decide::{FaultGuard, FaultVerdict, Source, Watchdog};
use crate::hardware::{Hardware, Reading, Truth};
use crate::ports::{Outgoing, Ports};
use crate::report::{ActuatorReport, Ending};

/// The role the actuator plays in the pipeline: it is the plant.
pub const ROLE: Role = Role::Plant;

/// How often the actuator publishes its status.
const STATUS_PERIOD_NS: u64 = 100_000_000;

/// Run the actuator side of one pipeline run around `hw` and write its
/// report to the run directory. An error is the run's failure, with what
/// to do; the report is written first whenever the loop ran.
pub fn run_with<H: Hardware + ?Sized>(
    args: &NodeArgs,
    scenario: &Scenario,
    hw: &mut H,
) -> anyhow::Result<()> {
    let started = monotonic_ns();
    let node = ipc::node(ROLE)?;
    let settings = scenario.settings(ROLE);
    // A reader that stops taking samples is named before the stages
    // downstream time out waiting for what it holds back.
    let stall_limit = Duration::from_secs_f64(settings.input_timeout_s / 2.0);
    let delivery = Delivery::for_mode_within(scenario.pipeline.mode, stall_limit);
    let ports = Ports::open(&node, &args.prefix, delivery, hw.has_truth())?;
    let mut report = ActuatorReport {
        process: ProcessReport::new(ROLE),
        hardware: hw.name().to_string(),
        mode: scenario.pipeline.mode.as_str().to_string(),
        ..ActuatorReport::default()
    };
    report.process.apply_settings(&settings);
    let timeout = Duration::from_secs_f64(scenario.pipeline.startup_timeout);
    if !ports.wait_for_start(timeout)? {
        report.process.close(started, "stopped before start");
        return node::write_report(&args.run_dir, ROLE, &report);
    }
    let health = Health {
        meter: HealthMeter::new(ROLE, args.restarts),
        outlet: HealthOutlet::open_or_warn(&node, &args.prefix, ROLE),
    };
    let mut session = Session::new(scenario, settings, &ports, hw, report, health);
    let ending = session.run_loop();
    let Session {
        hw,
        mut report,
        clock,
        health,
        ..
    } = session;
    if let Some(out) = &health.outlet {
        report
            .process
            .counters
            .insert("health_send_failures".to_string(), out.failed_sends());
    }
    hw.stop();
    let ending = ending?;
    close(&mut report, &clock, started, &ending);
    node::write_report(&args.run_dir, ROLE, &report)?;
    match ending {
        Ending::HardwareFailed(why) => Err(anyhow::anyhow!(why)),
        _ => Ok(()),
    }
}

/// One run of the loop and everything it carries from period to period.
struct Session<'a, H: Hardware + ?Sized> {
    scenario: &'a Scenario,
    ports: &'a Ports,
    hw: &'a mut H,
    clock: Clock,
    watchdog: Watchdog,
    faults: FaultGuard,
    report: ActuatorReport,
    /// What the hardware applied over the last period.
    u_prev: f64,
    next_status: u64,
    health: Health,
}

/// The loop's health reports: never a reason for the loop to fail.
struct Health {
    meter: HealthMeter,
    /// `None` when the service could not be opened: the loop runs without.
    outlet: Option<HealthOutlet>,
}

impl Health {
    fn publish_due(&mut self, now_ns: u64) {
        if let Some(out) = self.outlet.as_mut() {
            out.publish_due(&mut self.meter, now_ns);
        }
    }

    fn publish_last(&mut self) {
        if let Some(out) = self.outlet.as_mut() {
            out.publish(&self.meter.final_report(monotonic_ns()));
        }
    }
}

/// What the hardware gave at one tick.
struct Sensed {
    reading: Reading,
    truth: Option<Truth>,
    fault: Option<String>,
}

impl<'a, H: Hardware + ?Sized> Session<'a, H> {
    fn new(
        scenario: &'a Scenario,
        settings: nbeam_shared::config::RoleSettings,
        ports: &'a Ports,
        hw: &'a mut H,
        report: ActuatorReport,
        health: Health,
    ) -> Session<'a, H> {
        let p = &scenario.pipeline;
        Session {
            scenario,
            ports,
            hw,
            clock: Clock::start(p, settings, scenario.timing.ts),
            watchdog: Watchdog::new(p.max_consecutive_misses, p.safe_command),
            faults: FaultGuard::new(p.max_consecutive_misses),
            report,
            u_prev: 0.0,
            next_status: monotonic_ns(),
            health,
        }
    }

    fn run_loop(&mut self) -> anyhow::Result<Ending> {
        let info = RunInfo::of(self.scenario, self.hw.has_truth());
        let mut ending = match self.hw.start(&info) {
            Ok(()) => Ending::EndOfRun,
            Err(e) => Ending::HardwareFailed(format!(
                "hardware {}: start failed: {e}; the run did not begin",
                self.hw.name()
            )),
        };
        let steps = self.scenario.timing.steps();
        let mut k = 0;
        while ending == Ending::EndOfRun && k < steps {
            if let Some(e) = self.tick(k)? {
                ending = e;
            } else {
                k += 1;
            }
        }
        self.report.loop_s = monotonic_ns().saturating_sub(self.clock.loop_start) as f64 * 1e-9;
        let end = self.send_end(k);
        self.health.publish_last();
        end?;
        Ok(ending)
    }

    fn time(&self, k: u64) -> f64 {
        k as f64 * self.scenario.timing.ts
    }

    /// Read the hardware at tick `k`; a failed or non-finite reading is a
    /// fault, published as NaN with `READ_FAULT` so the estimator rejects it.
    fn sense(&mut self, k: u64) -> Sensed {
        let fault = match self.hw.read(k, self.time(k)) {
            Ok(r) if r.is_valid() => {
                return Sensed {
                    reading: r,
                    truth: self.hw.truth(),
                    fault: None,
                }
            }
            Ok(r) => format!(
                "read gave a non-finite value (y = {}, x = {:?})",
                r.y, r.x_measured
            ),
            Err(e) => format!("read failed: {e}"),
        };
        self.report.read_faults += 1;
        Sensed {
            reading: Reading {
                y: f64::NAN,
                x_measured: [f64::NAN; 2],
            },
            truth: self.hw.truth(),
            fault: Some(fault),
        }
    }

    fn outgoing(&self, k: u64, s: &Sensed, flags: u32) -> Outgoing {
        Outgoing {
            seq: k,
            t: self.time(k),
            y: s.reading.y,
            x_measured: s.reading.x_measured,
            u_applied_prev: self.u_prev,
            flags: flags
                | if s.fault.is_some() {
                    measurement_flags::READ_FAULT
                } else {
                    0
                },
        }
    }

    /// One period. `Some` when the run ends here.
    fn tick(&mut self, k: u64) -> anyhow::Result<Option<Ending>> {
        let (scheduled, late) = self.clock.start_tick(k);
        if let Some(late) = late {
            self.health.meter.record_tick_lateness(late);
        }
        if self.ports.stop_requested() {
            return Ok(Some(Ending::Stopped));
        }
        let tick_start = monotonic_ns();
        let sensed = self.sense(k);
        let sent = self
            .ports
            .send_measurement(&self.outgoing(k, &sensed, 0))
            .with_context(|| format!("period {k}: publishing measurement {k}"))?;
        let handled_ns = monotonic_ns() - tick_start;
        let Some(command) = self.await_command(k, sent, scheduled)? else {
            return Ok(Some(Ending::Terminated));
        };
        let after_command = monotonic_ns();
        if command.is_none() && !self.clock.realtime() {
            anyhow::bail!(
                "no command {k} on {} within {:.1} s (input timeout): the estimator or the controller is dead or hung",
                self.ports.commands.name(),
                self.clock.settings.input_timeout_s
            );
        }
        let (u, mut source) = self.watchdog.decide(command.map(|c| c.u));
        if sensed.fault.is_some() {
            source = Source::Fault;
        }
        let (applied, write_fault) = self.apply(u, source);
        if write_fault.is_some() {
            source = Source::Fault;
        }
        let flags = self.count(u, applied, source);
        self.ports
            .send_truth((k, self.time(k)), sensed.truth, applied, flags)
            .with_context(|| format!("period {k}: publishing truth {k}"))?;
        self.u_prev = applied;
        let now = monotonic_ns();
        let handled_ns = handled_ns + (now - after_command);
        self.clock.handling.saturating_record(handled_ns);
        self.health.meter.record_handling(handled_ns, 1);
        self.report.ticks += 1;
        self.publish_status(k, sent)?;
        self.health.publish_due(now);
        Ok(self.judge_faults(k, sensed.fault.or(write_fault)))
    }

    /// Give the hardware what was decided; a refused write is answered with
    /// the safe command. Returns what was applied (NaN if nothing was).
    fn apply(&mut self, u: f64, source: Source) -> (f64, Option<String>) {
        let safe = self.watchdog.safe_command();
        let first = if source.is_safe_command() {
            self.hw.safe(safe)
        } else {
            self.hw.write(u)
        };
        match first {
            Ok(applied) => (applied, None),
            Err(e) => {
                self.report.write_faults += 1;
                let why = format!("write of {u} failed: {e}");
                let applied = if source.is_safe_command() {
                    f64::NAN
                } else {
                    self.hw.safe(safe).unwrap_or(f64::NAN)
                };
                (applied, Some(why))
            }
        }
    }

    /// Count what this period's command was and return truth's flags.
    fn count(&mut self, requested: f64, applied: f64, source: Source) -> u32 {
        let r = &mut self.report;
        r.deadline_misses += u64::from(source.is_miss());
        self.health.meter.record_period(source.is_miss());
        r.safe_command_periods += u64::from(matches!(source, Source::Safe | Source::Fault));
        r.non_finite_replaced += u64::from(source == Source::Rejected);
        let target = if source.is_safe_command() {
            self.watchdog.safe_command()
        } else {
            requested
        };
        let limited = applied.is_finite() && applied != target;
        r.saturated += u64::from(limited);
        source.flags() | if limited { plant_flags::SATURATED } else { 0 }
    }

    fn judge_faults(&mut self, k: u64, fault: Option<String>) -> Option<Ending> {
        let faulted = fault.is_some();
        if let Some(f) = fault {
            self.report.last_fault = format!("period {k}: {f}");
        }
        match self.faults.record(faulted) {
            FaultVerdict::Persistent => Some(Ending::HardwareFailed(format!(
                "hardware {}: {} faulty periods in a row (pipeline.max_consecutive_misses = {}), the last at {}; the safe command was applied and the run stopped: check the hardware and its driver",
                self.hw.name(),
                self.scenario.pipeline.max_consecutive_misses.max(1),
                self.scenario.pipeline.max_consecutive_misses,
                self.report.last_fault
            ))),
            _ => None,
        }
    }

    fn publish_status(&mut self, k: u64, sent: u64) -> anyhow::Result<()> {
        if sent < self.next_status {
            return Ok(());
        }
        self.next_status = sent + STATUS_PERIOD_NS;
        self.ports.status.send(PlantStatus {
            seq: k,
            t: self.time(k),
            loop_latency_p99_ns: self.clock.latency.value_at_quantile(0.99),
            deadline_misses: self.report.deadline_misses,
        })?;
        Ok(())
    }

    /// Wait until command `k` arrives or it is due. `None` on SIGTERM/SIGINT,
    /// `Some(None)` when it did not come in time; older commands are late
    /// and counted.
    fn await_command(
        &mut self,
        k: u64,
        sent: u64,
        scheduled: u64,
    ) -> anyhow::Result<Option<Option<Command>>> {
        let due = self.clock.due(scheduled, sent);
        let commands = &self.ports.commands;
        loop {
            while let Some(c) = commands.try_receive()? {
                if c.seq == k {
                    let latency = monotonic_ns().saturating_sub(sent);
                    self.clock.latency.saturating_record(latency);
                    self.health.meter.record_loop_latency(latency);
                    return Ok(Some(Some(c)));
                } else if c.seq < k {
                    self.report.late_commands += 1;
                }
            }
            if monotonic_ns() >= due {
                return Ok(Some(None));
            }
            let wake = self.clock.settings.wait.wait_on(commands, None, due)?;
            if wake == Wake::TerminationRequested {
                return Ok(None);
            }
        }
    }

    /// The end marker carries the reading at tick `k`, the first not run.
    fn send_end(&mut self, k: u64) -> anyhow::Result<()> {
        let sensed = self.sense(k);
        let end = self.outgoing(k, &sensed, 0);
        self.ports
            .send_end(&end, sensed.truth)
            .with_context(|| format!("period {k}: publishing the end marker"))
    }
}

fn close(report: &mut ActuatorReport, clock: &Clock, started: u64, ending: &Ending) {
    report.loop_latency_us = Percentiles::of(&clock.latency);
    report.tick_lateness_us = Percentiles::of(&clock.lateness);
    report.process.handled = report.ticks;
    report.process.handling_us = Percentiles::of(&clock.handling);
    report.process.close(started, ending.as_str());
}
