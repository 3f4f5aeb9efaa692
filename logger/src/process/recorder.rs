//! The logger's loop: take every waiting sample of every topic, encode it
//! once as CDR for the MCAP file and the live stream (and write its CSV
//! row where `pipeline.csv` asks for one), join complete periods into
//! records for the metrics (and `trajectory.csv`), flush on schedule, and
//! stop when every producer has sent its end marker.

use std::path::Path;

use anyhow::Context;

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::health::{HealthInlet, HealthMeter, HealthOutlet};
use nbeam_shared::ipc::{IpcError, Tap, Wake};
use nbeam_shared::node::{ns_histogram, Percentiles, ProcessReport};
use nbeam_shared::record::StepRecord;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

use super::counts::SeqCheck;
use super::join::Joiner;
use super::topics::Topic;
use super::{FinalState, LoggerReport};
use crate::csv::{CsvFile, RecordWriter};
use crate::live::LiveServer;
use crate::mcap_log::{cdr, Channel, McapLog, RunInfo, TOPICS};
use crate::MetricsAccumulator;

/// The subscriptions to the four topics.
pub(super) struct Taps {
    pub measurements: Tap<Measurement>,
    pub truths: Tap<PlantTruth>,
    pub estimates: Tap<Estimate>,
    pub commands: Tap<Command>,
}

/// Where the joined records go: the metrics and, when asked for,
/// `trajectory.csv`.
struct Steps {
    metrics: MetricsAccumulator,
    trajectory: Option<RecordWriter>,
}

impl Steps {
    fn record(&mut self, r: &StepRecord) -> anyhow::Result<()> {
        self.metrics.push(r);
        match &mut self.trajectory {
            Some(t) => t.write(r).context("writing trajectory.csv"),
            None => Ok(()),
        }
    }
}

/// The CSV files `pipeline.csv = true` asks for.
struct CsvFiles {
    /// Each topic's file, in [`TOPICS`] order.
    topics: [CsvFile; 4],
}

impl CsvFiles {
    fn create(dir: &Path) -> anyhow::Result<(CsvFiles, RecordWriter)> {
        let topics = [
            topic_csv::<Measurement>(dir)?,
            topic_csv::<PlantTruth>(dir)?,
            topic_csv::<Estimate>(dir)?,
            topic_csv::<Command>(dir)?,
        ];
        let trajectory_path = dir.join("trajectory.csv");
        let trajectory = RecordWriter::create(&trajectory_path)
            .with_context(|| format!("creating {}", trajectory_path.display()))?;
        Ok((CsvFiles { topics }, trajectory))
    }
}

/// The logger's own health reports.
pub(super) struct OwnHealth {
    pub meter: HealthMeter,
    pub outlet: Option<HealthOutlet>,
}

impl OwnHealth {
    fn publish_due(&mut self, now: u64) {
        if let Some(out) = &mut self.outlet {
            out.publish_due(&mut self.meter, now);
        }
    }

    /// The last report, which says the logger ends on purpose.
    pub fn publish_final(&mut self) {
        if let Some(out) = &mut self.outlet {
            out.publish(&self.meter.final_report(monotonic_ns()));
        }
    }
}

/// Where the files go and which the run asks for.
pub(super) struct Outputs<'a> {
    pub dir: &'a Path,
    pub run: &'a RunInfo,
    pub csv: bool,
    pub live: Option<LiveServer>,
    /// The processes' health reports, which the live stream forwards.
    pub health_inlets: Vec<HealthInlet>,
}

/// Everything the loop writes to, and what it has learnt of the run.
pub(super) struct Recorder {
    taps: Taps,
    csv: Option<CsvFiles>,
    /// Each topic's sequence check, in [`TOPICS`] order.
    checks: [SeqCheck; 4],
    mcap: McapLog,
    live: Option<LiveServer>,
    health_inlets: Vec<HealthInlet>,
    /// The CDR message of the sample at hand.
    message: Vec<u8>,
    joiner: Joiner,
    steps: Steps,
    final_state: FinalState,
    flush_every_ns: u64,
    next_flush_ns: u64,
}

fn topic_csv<T: Topic>(dir: &Path) -> anyhow::Result<CsvFile> {
    let path = dir.join(format!("{}.csv", TOPICS[T::INDEX]));
    CsvFile::for_rows::<T>(&path).with_context(|| format!("creating {}", path.display()))
}

impl Recorder {
    /// Create the run's files.
    pub fn create(
        out: Outputs,
        taps: Taps,
        metrics: MetricsAccumulator,
        truth_expected: bool,
        flush_every_ns: u64,
    ) -> anyhow::Result<Recorder> {
        let (csv, trajectory) = match out.csv {
            true => {
                let (files, trajectory) = CsvFiles::create(out.dir)?;
                (Some(files), Some(trajectory))
            }
            false => (None, None),
        };
        let mcap = McapLog::create(out.dir, out.run)?;
        Ok(Recorder {
            taps,
            csv,
            checks: [SeqCheck::default(); 4],
            mcap,
            live: out.live,
            health_inlets: out.health_inlets,
            message: Vec::with_capacity(128),
            joiner: Joiner::new(truth_expected),
            steps: Steps {
                metrics,
                trajectory,
            },
            final_state: FinalState::default(),
            flush_every_ns,
            next_flush_ns: monotonic_ns() + flush_every_ns,
        })
    }

    /// Record until every producer has ended or termination is requested;
    /// returns how the run ended. `health` reports on the way.
    pub fn run(
        &mut self,
        report: &mut ProcessReport,
        health: &mut OwnHealth,
        mut wait: impl FnMut() -> Result<Wake, IpcError>,
    ) -> anyhow::Result<&'static str> {
        let mut handling = ns_histogram();
        let ended_by = loop {
            let wake = wait()?;
            let batch_start = monotonic_ns();
            let handled = self.receive_all()?;
            self.record_ready()?;
            let now = monotonic_ns();
            if let Some(per_sample) = now.saturating_sub(batch_start).checked_div(handled) {
                handling.saturating_record(per_sample);
                report.handled += handled;
                health.meter.record_handling(per_sample, handled);
            }
            health.publish_due(now);
            self.forward_health();
            self.flush_if_due()?;
            if self.all_ended() {
                break "end of run";
            }
            if wake == Wake::TerminationRequested {
                break "terminated";
            }
        };
        report.handling_us = Percentiles::of(&handling);
        Ok(ended_by)
    }

    /// Take every waiting sample; returns how many were samples of the run
    /// (end markers not counted).
    fn receive_all(&mut self) -> anyhow::Result<u64> {
        let mut handled = 0;
        while let Some(m) = self.taps.measurements.try_receive()? {
            handled += u64::from(self.take(m)?);
        }
        while let Some(t) = self.taps.truths.try_receive()? {
            handled += u64::from(self.take(t)?);
        }
        while let Some(e) = self.taps.estimates.try_receive()? {
            handled += u64::from(self.take(e)?);
        }
        while let Some(c) = self.taps.commands.try_receive()? {
            handled += u64::from(self.take(c)?);
        }
        Ok(handled)
    }

    /// Log one sample and hand it to the join; false for an end marker.
    fn take<T: Topic>(&mut self, sample: T) -> anyhow::Result<bool> {
        sample.note(&mut self.joiner, &mut self.final_state);
        let check = &mut self.checks[T::INDEX];
        if sample.is_end() {
            check.end(sample.seq());
            return Ok(false);
        }
        self.message.clear();
        cdr::encode(&sample, &mut self.message);
        self.mcap.log_encoded(&sample, &self.message)?;
        if let Some(live) = &self.live {
            live.publish(T::INDEX, sample.stamp_ns(), &self.message);
        }
        if let Some(csv) = &mut self.csv {
            csv.topics[T::INDEX].write(&sample)?;
        }
        if check.accept(sample.seq()) {
            if let Some(slot) = self.joiner.slot(sample.seq()) {
                sample.place(slot);
            }
        }
        Ok(true)
    }

    /// Put every health report that came on the live stream.
    fn forward_health(&mut self) {
        let Some(live) = &self.live else { return };
        for inlet in &self.health_inlets {
            while let Some(h) = inlet.try_receive() {
                self.message.clear();
                cdr::encode(&h, &mut self.message);
                live.publish(super::HEALTH_CHANNEL, h.stamp_ns, &self.message);
            }
        }
    }

    fn record_ready(&mut self) -> anyhow::Result<()> {
        self.joiner.drain_ready(|r| self.steps.record(r))
    }

    /// Write out what is buffered once every `pipeline.flush_interval`.
    fn flush_if_due(&mut self) -> anyhow::Result<()> {
        let now = monotonic_ns();
        if now < self.next_flush_ns {
            return Ok(());
        }
        self.next_flush_ns = now + self.flush_every_ns;
        if let Some(csv) = &mut self.csv {
            for file in &mut csv.topics {
                file.flush()?;
            }
        }
        if let Some(t) = &mut self.steps.trajectory {
            t.flush()?;
        }
        self.mcap.flush()?;
        Ok(())
    }

    fn ended(&self, index: usize) -> bool {
        self.checks[index].counts.ended
    }

    fn all_ended(&self) -> bool {
        self.ended(Measurement::INDEX)
            && self.ended(Estimate::INDEX)
            && self.ended(Command::INDEX)
            && (!self.joiner.truth_expected() || self.ended(PlantTruth::INDEX))
    }

    /// Record what the join still holds, close every file and sum up.
    pub fn finish(
        mut self,
        mut process: ProcessReport,
        started_ns: u64,
        ended_by: &str,
    ) -> anyhow::Result<LoggerReport> {
        if self.checks.iter().any(|c| c.counts.received > 0) {
            self.joiner.drain_rest(|r| self.steps.record(r))?;
        }
        if let Some(csv) = &mut self.csv {
            for file in &mut csv.topics {
                file.finish()?;
            }
        }
        let Steps {
            metrics,
            trajectory,
        } = self.steps;
        if let Some(t) = trajectory {
            t.finish().context("writing trajectory.csv")?;
        }
        self.mcap.finish()?;
        let live = self.live.as_ref().map(LiveServer::report);
        process.close(started_ns, ended_by);
        Ok(LoggerReport {
            process,
            steps: metrics.samples(),
            incomplete: self.joiner.incomplete(),
            complete_through: self.joiner.complete_through(),
            topics: TOPICS
                .iter()
                .zip(&self.checks)
                .map(|(topic, check)| (topic.to_string(), check.counts))
                .collect(),
            truth_expected: self.joiner.truth_expected(),
            metrics: metrics.finish(),
            trajectory_digest: metrics.digest().hex(),
            final_state: self.final_state,
            live,
        })
    }
}
