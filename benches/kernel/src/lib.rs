//! The control loop reduced to what every system in the peer benchmark
//! must carry: a plant that ticks on its own clock and sends a 64-byte
//! measurement, an estimator and a controller that answer with a 56-byte
//! command, each doing the real step of its stage. A transport supplies
//! only how bytes move ([`PlantLink`], [`StageLink`]); the clock, the
//! deadlines and what is measured are here, once, so that every row of the
//! benchmark measures the same thing.
//!
//! Timing is defined as in the pipeline's actuator: tick `k` is scheduled at
//! `t0 + k Ts` and started with the plant role's wait policy; its lateness
//! is the start minus the schedule; its loop latency is command `k` received
//! minus measurement `k` sent; command `k` is due `deadline_fraction` of a
//! period after its tick (the next tick by default), and a period without it
//! is a deadline miss (the previous command is held).

pub mod stages;

use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use nbeam_shared::clock::{monotonic_ns, process_cpu_ns};
use nbeam_shared::node::{ns_histogram, Percentiles};
use nbeam_shared::rt::{self, RtReport};
use nbeam_shared::samples::{Command, Described, Estimate, Measurement, FLAG_END};
use nbeam_shared::{Role, Scenario};

pub use stages::{ControllerStage, EstimatorStage, PlantStage};

/// A measurement that only asks whether the loop is connected: the stages
/// pass it on without stepping, so the handshake leaves their state alone.
pub const FLAG_PROBE: u32 = 1 << 28;

/// How long the plant offers probes before it gives up on the other stages.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(60);

/// Between probes while the loop connects.
const PROBE_INTERVAL: Duration = Duration::from_millis(20);

/// Ticks start this long after the handshake, so every stage is waiting.
const START_DELAY_NS: u64 = 20_000_000;

/// The plant's side of a transport.
pub trait PlantLink {
    /// Send one measurement.
    fn send(&mut self, m: &Measurement) -> anyhow::Result<()>;
    /// The next command to arrive by `deadline_ns` (CLOCK_MONOTONIC), or
    /// `None` once it has passed.
    fn recv_until(&mut self, deadline_ns: u64) -> anyhow::Result<Option<Command>>;
    /// Arrivals that were not one command, and sends the transport dropped.
    fn rejected(&self) -> u64;
}

/// A stage's side of a transport: inputs of `I`, outputs of `O`.
pub trait StageLink<I, O> {
    /// The next input to arrive by `deadline_ns`, `None` once it has
    /// passed; an error when the transport has closed.
    fn recv_until(&mut self, deadline_ns: u64) -> anyhow::Result<Option<I>>;
    fn send(&mut self, out: &O) -> anyhow::Result<()>;
    /// Arrivals that were not one input, and sends the transport dropped.
    fn rejected(&self) -> u64;
}

/// A transport that moves any sample as its bytes; the plant's and the
/// stages' links follow from it, so such a transport says only how bytes
/// move.
pub trait ByteLink {
    /// Send one sample (`Flagged`, so that a transport can treat the end
    /// marker with more care than a sample the next period replaces).
    fn send_sample<T: Described + Flagged>(&mut self, value: &T) -> anyhow::Result<()>;
    /// The next sample of `T` to arrive by `deadline_ns`, `None` once it
    /// has passed.
    fn recv_sample_until<T: Described>(&mut self, deadline_ns: u64) -> anyhow::Result<Option<T>>;
    /// Arrivals that were not one sample, and sends the transport dropped.
    fn lost(&self) -> u64;
}

impl<L: ByteLink> PlantLink for L {
    fn send(&mut self, m: &Measurement) -> anyhow::Result<()> {
        self.send_sample(m)
    }

    fn recv_until(&mut self, deadline_ns: u64) -> anyhow::Result<Option<Command>> {
        self.recv_sample_until(deadline_ns)
    }

    fn rejected(&self) -> u64 {
        self.lost()
    }
}

impl<L: ByteLink, I: Described, O: Described + Flagged> StageLink<I, O> for L {
    fn recv_until(&mut self, deadline_ns: u64) -> anyhow::Result<Option<I>> {
        self.recv_sample_until(deadline_ns)
    }

    fn send(&mut self, out: &O) -> anyhow::Result<()> {
        self.send_sample(out)
    }

    fn rejected(&self) -> u64 {
        self.lost()
    }
}

/// What one process of a row measured, written as JSON where the
/// benchmark asked (`--result`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ProcessResult {
    pub role: String,
    /// The process's CPU time over the loop (all its threads), s.
    pub cpu_s: f64,
    /// Wall time over the loop, s.
    pub wall_s: f64,
    /// Inputs handled (the plant: periods run).
    pub handled: u64,
    /// Inputs that were not one sample of the expected type, and outputs
    /// the transport dropped.
    pub rejected: u64,
    /// Real-time options refused (`what: why`).
    pub rt_refused: Vec<String>,
    /// The plant only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<PlantTiming>,
}

/// The plant's timing of one row.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct PlantTiming {
    pub periods: u64,
    /// Commands on time (by the next tick), as the pipeline's plant counts.
    pub loop_latency_us: Percentiles,
    /// Every command that arrived, late ones included: a loop that cannot
    /// hold the rate still has a latency.
    pub command_latency_us: Percentiles,
    pub tick_lateness_us: Percentiles,
    pub deadline_misses: u64,
    /// Commands that arrived after their deadline (discarded).
    pub late_commands: u64,
    /// Wall time from the first probe to a connected loop, s.
    pub connect_s: f64,
}

impl ProcessResult {
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
    }

    pub fn read(path: &Path) -> anyhow::Result<ProcessResult> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a process result", path.display()))
    }
}

/// Load a row's scenario and give the calling process its role's real-time
/// options (the same the pipeline's processes get). Call it before a
/// framework starts its threads, so that they inherit the options.
pub fn prepare(scenario_path: &Path, role: Role) -> anyhow::Result<(Scenario, RtReport)> {
    let scenario = Scenario::load(scenario_path)?;
    let report = rt::apply(scenario.settings(role).realtime.as_ref());
    Ok((scenario, report))
}

/// How long a stage of `role` waits for its next input: the pipeline's
/// `input_timeout` for the role.
pub fn input_timeout(scenario: &Scenario, role: Role) -> Duration {
    Duration::from_secs_f64(scenario.settings(role).input_timeout_s)
}

fn is_probe(flags: u32) -> bool {
    flags & FLAG_PROBE != 0
}

fn is_end(flags: u32) -> bool {
    flags & FLAG_END != 0
}

/// The plant's loop over `link`: connect, run the scenario's periods in
/// real time, send the end marker.
pub fn run_plant(
    link: &mut impl PlantLink,
    scenario: &Scenario,
    rt_report: &RtReport,
) -> anyhow::Result<ProcessResult> {
    let connect_s = connect(link)?;
    let settings = scenario.settings(Role::Plant);
    let mut plant = PlantStage::new(scenario)?;
    let ts_ns = (scenario.timing.ts * 1e9).round() as u64;
    let deadline_ns = (ts_ns as f64 * scenario.pipeline.deadline_fraction).round() as u64;
    let periods = scenario.timing.steps();
    let mut meter = Meter::new(periods);
    let (cpu0, wall0) = (process_cpu_ns(), monotonic_ns());
    let t0 = wall0 + START_DELAY_NS;
    for k in 0..periods {
        let scheduled = t0 + k * ts_ns;
        settings.wait.start_tick(scheduled);
        meter
            .lateness
            .saturating_record(monotonic_ns().saturating_sub(scheduled));
        // Stamped as it leaves, as the pipeline's plant stamps it.
        let mut sent = plant.measurement(0);
        sent.stamp_ns = monotonic_ns();
        link.send(&sent)?;
        meter.sent(k, sent.stamp_ns);
        let due = scheduled + deadline_ns;
        let command = await_command(link, k, due, &mut meter)?;
        if command.is_none() {
            meter.misses += 1;
        }
        plant.apply(command.map(|c| c.0.u));
    }
    link.send(&plant.end(monotonic_ns()))?;
    Ok(ProcessResult {
        role: Role::Plant.to_string(),
        cpu_s: (process_cpu_ns() - cpu0) as f64 / 1e9,
        wall_s: (monotonic_ns() - wall0) as f64 / 1e9,
        handled: periods,
        rejected: link.rejected(),
        rt_refused: rt_report.refused(),
        plant: Some(meter.timing(periods, connect_s)),
    })
}

/// Command `k` and when it arrived, if it was in the plant's hands by
/// `due`; commands of earlier periods, and command `k` past its deadline,
/// are counted as late and dropped.
fn await_command(
    link: &mut impl PlantLink,
    k: u64,
    due: u64,
    meter: &mut Meter,
) -> anyhow::Result<Option<(Command, u64)>> {
    while let Some(c) = link.recv_until(due)? {
        let at = monotonic_ns();
        if is_probe(c.flags) {
            continue;
        }
        // One rule for every transport: on time is in the plant's hands by
        // the deadline, whether a transport hands over what was queued
        // before it passed or not.
        let on_time = c.seq == k && at <= due;
        meter.arrived(c.seq, at, on_time);
        if on_time {
            return Ok(Some((c, at)));
        }
        meter.late_commands += 1;
        if c.seq == k {
            return Ok(None);
        }
    }
    Ok(None)
}

/// Offer probes until one comes back through both stages; returns how long
/// it took. Every transport needs this: a framework's routes, a socket's
/// peer or a service's subscriber may appear after the plant does.
fn connect(link: &mut impl PlantLink) -> anyhow::Result<f64> {
    let start = monotonic_ns();
    let give_up = start + CONNECT_TIMEOUT.as_nanos() as u64;
    let probe = Measurement {
        seq: u64::MAX,
        flags: FLAG_PROBE,
        ..Measurement::default()
    };
    while monotonic_ns() < give_up {
        link.send(&Measurement {
            stamp_ns: monotonic_ns(),
            ..probe
        })?;
        let next = monotonic_ns() + PROBE_INTERVAL.as_nanos() as u64;
        while let Some(c) = link.recv_until(next)? {
            if is_probe(c.flags) {
                drain(link)?;
                return Ok((monotonic_ns() - start) as f64 / 1e9);
            }
        }
    }
    anyhow::bail!(
        "no probe came back through the estimator and the controller within {} s: are both running and connected?",
        CONNECT_TIMEOUT.as_secs()
    )
}

/// Let the answers to earlier probes arrive and drop them.
fn drain(link: &mut impl PlantLink) -> anyhow::Result<()> {
    let until = monotonic_ns() + 2 * PROBE_INTERVAL.as_nanos() as u64;
    while link.recv_until(until)?.is_some() {}
    Ok(())
}

/// A stage's loop over `link`: `step` for each input, probes and the end
/// marker passed on; returns after the end marker, and fails when no input
/// has come for `input_timeout` (the plant has stopped, or the end marker
/// was lost), so that no row waits for ever.
pub fn run_stage<I: Flagged, O>(
    link: &mut impl StageLink<I, O>,
    role: Role,
    input_timeout: Duration,
    rt_report: &RtReport,
    mut step: impl FnMut(&I) -> O,
) -> anyhow::Result<ProcessResult> {
    let mut handled = 0;
    let mut started = None;
    let mut seen_any = false;
    loop {
        // Before the first probe the plant may still be starting.
        let allowed = if seen_any {
            input_timeout
        } else {
            CONNECT_TIMEOUT
        };
        let deadline = monotonic_ns() + allowed.as_nanos() as u64;
        let Some(input) = link.recv_until(deadline)? else {
            anyhow::bail!(
                "{role}: no input for {:.1} s after {handled} periods: the plant has stopped or the end marker was lost",
                allowed.as_secs_f64()
            );
        };
        seen_any = true;
        if !is_probe(input.flags()) && started.is_none() {
            started = Some((process_cpu_ns(), monotonic_ns()));
        }
        link.send(&step(&input))?;
        if is_end(input.flags()) {
            break;
        }
        handled += u64::from(!is_probe(input.flags()));
    }
    let (cpu0, wall0) = started.unwrap_or_else(|| (process_cpu_ns(), monotonic_ns()));
    Ok(ProcessResult {
        role: role.to_string(),
        cpu_s: (process_cpu_ns() - cpu0) as f64 / 1e9,
        wall_s: (monotonic_ns() - wall0) as f64 / 1e9,
        handled,
        rejected: link.rejected(),
        rt_refused: rt_report.refused(),
        plant: None,
    })
}

/// Run `role`'s side of the loop on the link its function makes (only that
/// one is made): the plant's loop, or a stage's with its step function.
pub fn run_role<P, E, C>(
    scenario: &Scenario,
    rt_report: &RtReport,
    role: Role,
    plant: impl FnOnce() -> anyhow::Result<P>,
    estimator: impl FnOnce() -> anyhow::Result<E>,
    controller: impl FnOnce() -> anyhow::Result<C>,
) -> anyhow::Result<ProcessResult>
where
    P: PlantLink,
    E: StageLink<Measurement, Estimate>,
    C: StageLink<Estimate, Command>,
{
    let timeout = input_timeout(scenario, role);
    match role {
        Role::Plant => run_plant(&mut plant()?, scenario, rt_report),
        Role::Estimator => {
            let mut stage = EstimatorStage::new(scenario)?;
            run_stage(&mut estimator()?, role, timeout, rt_report, |m| {
                stage.handle(m, monotonic_ns())
            })
        }
        Role::Controller => {
            let mut stage = ControllerStage::new(scenario)?;
            run_stage(&mut controller()?, role, timeout, rt_report, |e| {
                stage.handle(e, monotonic_ns())
            })
        }
        Role::Logger => anyhow::bail!("the peer loop has no logger"),
    }
}

/// A sample's flags, which carry the probe and the end marker, and when
/// it was sent.
pub trait Flagged {
    fn flags(&self) -> u32;
    fn stamp_ns(&self) -> u64;
}

macro_rules! flagged {
    ($($t:ty),*) => {$(
        impl Flagged for $t {
            fn flags(&self) -> u32 {
                self.flags
            }
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
        }
    )*};
}

flagged!(Measurement, Estimate, Command);

/// The plant's histograms and counters.
struct Meter {
    latency: Histogram<u64>,
    all_latency: Histogram<u64>,
    lateness: Histogram<u64>,
    misses: u64,
    late_commands: u64,
    /// When measurement `k` was sent, for every period of the run (made
    /// before the first tick, so the loop does not allocate).
    sent_ns: Vec<u64>,
}

impl Meter {
    fn new(periods: u64) -> Meter {
        Meter {
            latency: ns_histogram(),
            all_latency: ns_histogram(),
            lateness: ns_histogram(),
            misses: 0,
            late_commands: 0,
            sent_ns: vec![0; periods as usize],
        }
    }

    fn sent(&mut self, k: u64, stamp_ns: u64) {
        self.sent_ns[k as usize] = stamp_ns;
    }

    /// Command `seq` arrived at `at`; `on_time` when it is this period's.
    fn arrived(&mut self, seq: u64, at: u64, on_time: bool) {
        // Only a period already sent has a stamp (a foreign seq has none).
        let Some(&sent) = self.sent_ns.get(seq as usize).filter(|&&s| s != 0) else {
            return;
        };
        let latency = at.saturating_sub(sent);
        self.all_latency.saturating_record(latency);
        if on_time {
            self.latency.saturating_record(latency);
        }
    }

    fn timing(&self, periods: u64, connect_s: f64) -> PlantTiming {
        PlantTiming {
            periods,
            loop_latency_us: Percentiles::of(&self.latency),
            command_latency_us: Percentiles::of(&self.all_latency),
            tick_lateness_us: Percentiles::of(&self.lateness),
            deadline_misses: self.misses,
            late_commands: self.late_commands,
            connect_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::{BTreeSet, VecDeque};

    use nbeam_shared::config::ClockMode;

    /// The estimator and the controller in line, behind a link that loses
    /// the commands of `lost` and holds back those of `delayed` by one period.
    struct InLine {
        estimator: EstimatorStage,
        controller: ControllerStage,
        lost: BTreeSet<u64>,
        delayed: BTreeSet<u64>,
        queue: VecDeque<Command>,
        held: Option<Command>,
    }

    impl PlantLink for InLine {
        fn send(&mut self, m: &Measurement) -> anyhow::Result<()> {
            let e = self.estimator.handle(m, monotonic_ns());
            let c = self.controller.handle(&e, monotonic_ns());
            if let Some(h) = self.held.take() {
                self.queue.push_back(h);
            }
            if self.delayed.contains(&c.seq) {
                self.held = Some(c);
            } else if !self.lost.contains(&c.seq) {
                self.queue.push_back(c);
            }
            Ok(())
        }

        /// What is queued, whatever the time.
        fn recv_until(&mut self, _deadline_ns: u64) -> anyhow::Result<Option<Command>> {
            Ok(self.queue.pop_front())
        }

        fn rejected(&self) -> u64 {
            0
        }
    }

    fn scenario(periods: u64) -> Scenario {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper-7.3-adaptive.toml");
        let mut s = Scenario::load(&path).expect("the paper's 7.3 scenario loads");
        s.pipeline.mode = ClockMode::Realtime;
        s.timing.ts = 1e-3;
        s.timing.duration = periods as f64 * 1e-3;
        s
    }

    #[test]
    fn every_period_is_on_time_or_a_miss_and_only_lost_or_late_commands_miss() {
        let s = scenario(200);
        let mut link = InLine {
            estimator: EstimatorStage::new(&s).unwrap(),
            controller: ControllerStage::new(&s).unwrap(),
            lost: [10, 50].into(),
            delayed: [30].into(),
            queue: VecDeque::new(),
            held: None,
        };
        let r = run_plant(&mut link, &s, &RtReport::default()).unwrap();
        let t = r.plant.unwrap();
        assert_eq!(t.periods, 200);
        // 10 and 50 are lost and 30 comes a period late; should the host
        // start a tick past its deadline, its command (answered at once)
        // is late too, and counted as both.
        assert!(t.late_commands >= 1, "command 30 arrives in period 31");
        assert_eq!(
            t.deadline_misses,
            2 + t.late_commands,
            "every miss lost or late"
        );
        assert_eq!(t.loop_latency_us.count + t.deadline_misses, t.periods);
        assert_eq!(
            t.command_latency_us.count,
            t.periods - 2,
            "every command that came is timed, late ones too"
        );
        assert_eq!(t.tick_lateness_us.count, t.periods);
    }

    #[test]
    fn probes_and_the_end_marker_pass_the_stages_without_stepping_them() {
        let s = scenario(10);
        let mut est = EstimatorStage::new(&s).unwrap();
        let probe = Measurement {
            seq: u64::MAX,
            y: f64::NAN,
            flags: FLAG_PROBE,
            ..Measurement::default()
        };
        let e = est.handle(&probe, 7);
        assert_eq!((e.seq, e.flags, e.stamp_ns), (u64::MAX, FLAG_PROBE, 7));
        let mut ctl = ControllerStage::new(&s).unwrap();
        let c = ctl.handle(&e, 8);
        assert_eq!((c.seq, c.flags), (u64::MAX, FLAG_PROBE));
        // A probe with a NaN reading left the EKF as it was: a real
        // measurement now gives the same estimate as from a fresh EKF.
        let mut plant = PlantStage::new(&s).unwrap();
        let m = plant.measurement(9);
        let fresh = EstimatorStage::new(&s).unwrap().handle(&m, 10);
        assert_eq!(est.handle(&m, 10).as_bytes(), fresh.as_bytes());
        let end = Measurement {
            flags: FLAG_END,
            ..m
        };
        assert_eq!(est.handle(&end, 11).flags, FLAG_END);
    }
}
