//! The logger as a process: subscribes to every topic, writes each sample to
//! its topic's CSV file as it arrives (flushed at least every
//! `pipeline.flush_interval`), joins the four samples of each period into a
//! record, and feeds the same metrics code the in-process simulator uses.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use serde::Serialize;

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::config::WaitStrategy;
use nbeam_shared::ipc::{self, topic, Tap, Wake};
use nbeam_shared::node::{self, ns_histogram, NodeArgs, Percentiles, ProcessReport, Sequenced};
use nbeam_shared::record::StepRecord;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};
use nbeam_shared::wait::Pacer;
use nbeam_shared::{Coefficients, Scenario};

use crate::csv::RecordWriter;
use crate::mcap_log::{McapLog, RunInfo};
use crate::{Metrics, MetricsAccumulator, MetricsSpec};

pub const ROLE: &str = "logger";

/// Periods the join buffer holds; a period still incomplete when a sample
/// this far ahead arrives is given up (a sample of it was lost).
const RING: usize = 8192;

/// Counts of one topic's sequence check.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TopicCounts {
    pub received: u64,
    /// Gaps in `seq`.
    pub lost: u64,
    /// Samples with a `seq` at or below one already seen.
    pub duplicates: u64,
    pub ended: bool,
}

impl TopicCounts {
    /// Check `seq` against the next one expected; false for a sample from the past.
    fn check(&mut self, next: &mut u64, seq: u64) -> bool {
        if seq < *next {
            self.duplicates += 1;
            return false;
        }
        self.lost += seq - *next;
        *next = seq + 1;
        true
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct LoggerReport {
    #[serde(flatten)]
    pub process: ProcessReport,
    /// Periods joined into records.
    pub steps: u64,
    /// Periods given up because one of their samples never came.
    pub incomplete: u64,
    /// The log holds every period up to and including this one.
    pub complete_through: Option<u64>,
    pub topics: BTreeMap<&'static str, TopicCounts>,
    pub truth_expected: bool,
    pub metrics: Metrics,
    pub trajectory_digest: String,
    /// State after the last period (from the plant's end marker) and the last `K̂1`.
    pub final_state: FinalState,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct FinalState {
    pub x1: f64,
    pub x2: f64,
    pub k1_hat: f64,
}

#[derive(Clone, Copy, Default)]
struct Slot {
    seq: u64,
    m: Option<Measurement>,
    truth: Option<PlantTruth>,
    e: Option<Estimate>,
    c: Option<Command>,
    /// Without a truth topic, the command applied over this period is known
    /// only from the next measurement's `u_applied` (after the actuator's own
    /// limits).
    u_next: Option<f64>,
}

impl Slot {
    fn complete(&self, truth_expected: bool) -> bool {
        self.m.is_some()
            && self.e.is_some()
            && self.c.is_some()
            && if truth_expected {
                self.truth.is_some()
            } else {
                self.u_next.is_some()
            }
    }

    fn record(&self) -> Option<StepRecord> {
        let (m, e, c) = (self.m?, self.e?, self.c?);
        let (x, d, u) = match self.truth {
            Some(t) => (t.x, t.d, t.u_applied),
            None => ([f64::NAN; 2], f64::NAN, self.u_next.unwrap_or(f64::NAN)),
        };
        Some(StepRecord {
            seq: m.seq,
            t: m.t,
            x,
            d,
            y: m.y,
            x_hat: e.x_hat,
            k1_hat: e.k1_hat,
            u_c: c.u,
            u,
            d_hat: c.d_hat,
            s: c.s,
            s2: c.s2,
        })
    }
}

/// Joins the topics' samples by `seq` and emits records in order.
struct Joiner {
    ring: Vec<Slot>,
    next: u64,
    truth_expected: bool,
    incomplete: u64,
    first_gap: Option<u64>,
    last_emitted: Option<u64>,
}

impl Joiner {
    fn new(truth_expected: bool) -> Joiner {
        Joiner {
            ring: vec![Slot::default(); RING],
            next: 0,
            truth_expected,
            incomplete: 0,
            first_gap: None,
            last_emitted: None,
        }
    }

    fn slot(&mut self, seq: u64) -> Option<&mut Slot> {
        if seq < self.next {
            return None;
        }
        let s = &mut self.ring[(seq % RING as u64) as usize];
        if s.seq != seq {
            *s = Slot {
                seq,
                ..Slot::default()
            };
        }
        Some(s)
    }

    /// The log holds every period up to this one, with no gap before it.
    fn complete_through(&self) -> Option<u64> {
        match self.first_gap {
            Some(gap) => gap.checked_sub(1),
            None => self.last_emitted,
        }
    }

    /// Emit every complete period in order; give up periods that fell too far behind.
    fn drain(
        &mut self,
        newest: u64,
        mut emit: impl FnMut(&StepRecord) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        loop {
            let idx = (self.next % RING as u64) as usize;
            let slot = self.ring[idx];
            let ready = slot.seq == self.next && slot.complete(self.truth_expected);
            if ready {
                if let Some(r) = slot.record() {
                    emit(&r)?;
                }
                self.last_emitted = Some(self.next);
            } else if newest >= self.next + RING as u64 {
                self.incomplete += 1;
                self.first_gap.get_or_insert(self.next);
            } else {
                return Ok(());
            }
            self.next += 1;
        }
    }
}

struct TopicLog {
    out: BufWriter<File>,
}

impl TopicLog {
    fn create(dir: &Path, topic: &str, header: &str) -> anyhow::Result<TopicLog> {
        let path = dir.join(format!("{topic}.csv"));
        let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        let mut out = BufWriter::new(file);
        writeln!(out, "{header}")?;
        Ok(TopicLog { out })
    }
}

fn truth_expected(scenario: &Scenario) -> bool {
    scenario.simulated_plant()
}

pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let report = run_loop(args, &scenario)?;
    node::write_report(&args.run_dir, ROLE, &report)
}

fn run_loop(args: &NodeArgs, scenario: &Scenario) -> anyhow::Result<LoggerReport> {
    let started = monotonic_ns();
    let coefficients = scenario
        .model
        .stated_coefficients()
        .unwrap_or(Coefficients::PAPER);
    let with_truth = truth_expected(scenario);
    let node = ipc::node(ROLE)?;
    let prefix = &args.prefix;
    let d = ipc::Delivery::for_mode(scenario.pipeline.mode);
    let measurements = Tap::<Measurement>::open(&node, prefix, topic::MEASUREMENT, d)?;
    let truths = Tap::<PlantTruth>::open(&node, prefix, topic::TRUTH, d)?;
    let estimates = Tap::<Estimate>::open(&node, prefix, topic::ESTIMATE, d)?;
    let commands = Tap::<Command>::open(&node, prefix, topic::COMMAND, d)?;
    // `poll` (the real-time default) opens no listeners, so the notifications
    // wake only the next stage; `event` wakes on every sample of every topic,
    // and each producer then pays for waking the logger on every publish.
    let strategy = scenario.wait_strategy(ROLE);
    let listeners = match strategy {
        WaitStrategy::Poll => Vec::new(),
        _ => [
            topic::MEASUREMENT,
            topic::TRUTH,
            topic::ESTIMATE,
            topic::COMMAND,
        ]
        .iter()
        .map(|t| ipc::listener(&node, prefix, t))
        .collect::<Result<Vec<_>, _>>()?,
    };
    let waitset = ipc::waitset()?;
    let _guards = listeners
        .iter()
        .map(|l| ipc::attach(&waitset, l))
        .collect::<Result<Vec<_>, _>>()?;
    let mut pacer = Pacer::new((scenario.poll_us(ROLE) * 1e3) as u64);

    let dir = &args.run_dir;
    let mut m_log = TopicLog::create(
        dir,
        topic::MEASUREMENT,
        "seq,t,stamp_ns,y,x1_measured,x2_measured,u_applied,flags",
    )?;
    let mut t_log = TopicLog::create(dir, topic::TRUTH, "seq,t,stamp_ns,x1,x2,d,u_applied,flags")?;
    let mut e_log = TopicLog::create(
        dir,
        topic::ESTIMATE,
        "seq,stamp_ns,x1_hat,x2_hat,k1_hat,p11,p22,p33,flags",
    )?;
    let mut c_log = TopicLog::create(dir, topic::COMMAND, "seq,stamp_ns,u,d_hat,s,s2,flags")?;
    let trajectory_path = dir.join("trajectory.csv");
    let mut trajectory = RecordWriter::create(&trajectory_path)
        .with_context(|| format!("creating {}", trajectory_path.display()))?;
    let mut mcap = McapLog::create(
        dir,
        &RunInfo {
            scenario: scenario.name.clone(),
            mode: scenario.pipeline.mode.as_str().to_string(),
            ts: scenario.timing.ts,
            prefix: prefix.clone(),
            scenario_toml: std::fs::read_to_string(&args.scenario).ok(),
        },
    )?;

    let mut metrics = MetricsAccumulator::new(MetricsSpec::for_scenario(
        scenario,
        with_truth.then_some(coefficients.k1),
    ));
    let mut joiner = Joiner::new(with_truth);
    let mut counts: BTreeMap<&'static str, TopicCounts> = BTreeMap::new();
    let mut next = [0u64; 4];
    let mut handling = ns_histogram();
    let flush_every = (scenario.pipeline.flush_interval * 1e9) as u64;
    let mut next_flush = monotonic_ns() + flush_every;
    let mut newest = 0u64;
    let mut final_state = FinalState::default();
    let mut report = ProcessReport::new(ROLE);
    report.apply_realtime(scenario);
    report.wait = strategy.as_str().to_string();
    let mut ended_by = "end of run";

    loop {
        let wake = if strategy == WaitStrategy::Poll {
            pacer.wait()
        } else {
            ipc::wait(&waitset, Duration::from_nanos(flush_every), || {
                listeners.iter().for_each(ipc::drain)
            })?
        };
        let batch_start = monotonic_ns();
        let mut handled = 0u64;

        while let Some(m) = measurements.try_receive()? {
            if !with_truth && m.seq > 0 {
                if let Some(s) = joiner.slot(m.seq - 1) {
                    s.u_next = Some(m.u_applied);
                }
            }
            let c = counts.entry(topic::MEASUREMENT).or_default();
            if m.is_end() {
                c.ended = true;
                c.check(&mut next[0], m.seq);
                if !with_truth {
                    final_state.x1 = m.y;
                    final_state.x2 = m.x_measured[1];
                }
                continue;
            }
            writeln!(
                m_log.out,
                "{},{:?},{},{:?},{:?},{:?},{:?},{}",
                m.seq, m.t, m.stamp_ns, m.y, m.x_measured[0], m.x_measured[1], m.u_applied, m.flags
            )?;
            mcap.measurement(&m)?;
            c.received += 1;
            if c.check(&mut next[0], m.seq) {
                if let Some(s) = joiner.slot(m.seq) {
                    s.m = Some(m);
                }
            }
            newest = newest.max(m.seq);
            handled += 1;
        }
        while let Some(t) = truths.try_receive()? {
            let c = counts.entry(topic::TRUTH).or_default();
            if t.is_end() {
                c.ended = true;
                c.check(&mut next[1], t.seq);
                final_state.x1 = t.x[0];
                final_state.x2 = t.x[1];
                continue;
            }
            writeln!(
                t_log.out,
                "{},{:?},{},{:?},{:?},{:?},{:?},{}",
                t.seq, t.t, t.stamp_ns, t.x[0], t.x[1], t.d, t.u_applied, t.flags
            )?;
            mcap.truth(&t)?;
            c.received += 1;
            if c.check(&mut next[1], t.seq) {
                if let Some(s) = joiner.slot(t.seq) {
                    s.truth = Some(t);
                }
            }
            handled += 1;
        }
        while let Some(e) = estimates.try_receive()? {
            let c = counts.entry(topic::ESTIMATE).or_default();
            if e.is_end() {
                c.ended = true;
                c.check(&mut next[2], e.seq);
                continue;
            }
            final_state.k1_hat = e.k1_hat;
            writeln!(
                e_log.out,
                "{},{},{:?},{:?},{:?},{:?},{:?},{:?},{}",
                e.seq,
                e.stamp_ns,
                e.x_hat[0],
                e.x_hat[1],
                e.k1_hat,
                e.p_diag[0],
                e.p_diag[1],
                e.p_diag[2],
                e.flags
            )?;
            mcap.estimate(&e)?;
            c.received += 1;
            if c.check(&mut next[2], e.seq) {
                if let Some(s) = joiner.slot(e.seq) {
                    s.e = Some(e);
                }
            }
            handled += 1;
        }
        while let Some(cmd) = commands.try_receive()? {
            let c = counts.entry(topic::COMMAND).or_default();
            if cmd.is_end() {
                c.ended = true;
                c.check(&mut next[3], cmd.seq);
                continue;
            }
            writeln!(
                c_log.out,
                "{},{},{:?},{:?},{:?},{:?},{}",
                cmd.seq, cmd.stamp_ns, cmd.u, cmd.d_hat, cmd.s, cmd.s2, cmd.flags
            )?;
            mcap.command(&cmd)?;
            c.received += 1;
            if c.check(&mut next[3], cmd.seq) {
                if let Some(s) = joiner.slot(cmd.seq) {
                    s.c = Some(cmd);
                }
            }
            handled += 1;
        }
        joiner.drain(newest, |r| {
            metrics.push(r);
            trajectory.write(r).context("writing trajectory.csv")
        })?;
        if let Some(per_sample) = monotonic_ns()
            .saturating_sub(batch_start)
            .checked_div(handled)
        {
            handling.saturating_record(per_sample);
            report.handled += handled;
        }

        let now = monotonic_ns();
        if now >= next_flush {
            next_flush = now + flush_every;
            for log in [&mut m_log, &mut t_log, &mut e_log, &mut c_log] {
                log.out.flush()?;
            }
            trajectory.flush()?;
            mcap.flush()?;
        }

        let ended = |topic: &str| counts.get(topic).is_some_and(|c| c.ended);
        let all_ended = ended(topic::MEASUREMENT)
            && ended(topic::ESTIMATE)
            && ended(topic::COMMAND)
            && (!with_truth || ended(topic::TRUTH));
        if all_ended {
            break;
        }
        if wake == Wake::TerminationRequested {
            ended_by = "terminated";
            break;
        }
    }

    // Whatever is still incomplete at the end will never complete.
    if counts.values().any(|c| c.received > 0) {
        joiner.drain(newest + RING as u64, |r| {
            metrics.push(r);
            trajectory.write(r).context("writing trajectory.csv")
        })?;
    }
    for log in [&mut m_log, &mut t_log, &mut e_log, &mut c_log] {
        log.out.flush()?;
        log.out.get_ref().sync_data()?;
    }
    trajectory.finish().context("writing trajectory.csv")?;
    mcap.finish()?;
    for t in [
        topic::MEASUREMENT,
        topic::TRUTH,
        topic::ESTIMATE,
        topic::COMMAND,
    ] {
        counts.entry(t).or_default();
    }
    report.handling_us = Percentiles::of(&handling);
    report.close(started, ended_by);
    Ok(LoggerReport {
        process: report,
        steps: metrics.samples(),
        incomplete: joiner.incomplete,
        complete_through: joiner.complete_through(),
        topics: counts,
        truth_expected: with_truth,
        metrics: metrics.finish(),
        trajectory_digest: metrics.digest().hex(),
        final_state,
    })
}
