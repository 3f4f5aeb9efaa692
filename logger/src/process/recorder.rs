//! The logger's loop: take every waiting sample of every topic, write it to
//! its CSV file and the MCAP file, join complete periods into records for
//! the trajectory and the metrics, flush on schedule, and stop when every
//! producer has sent its end marker.

use std::path::Path;

use anyhow::Context;

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{IpcError, Tap, Wake};
use nbeam_shared::node::{ns_histogram, Percentiles, ProcessReport};
use nbeam_shared::record::StepRecord;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

use super::counts::SeqCheck;
use super::join::Joiner;
use super::topics::Topic;
use super::{FinalState, LoggerReport};
use crate::csv::{CsvFile, RecordWriter};
use crate::mcap_log::{Channel, McapLog, RunInfo, TOPICS};
use crate::MetricsAccumulator;

/// The subscriptions to the four topics.
pub(super) struct Taps {
    pub measurements: Tap<Measurement>,
    pub truths: Tap<PlantTruth>,
    pub estimates: Tap<Estimate>,
    pub commands: Tap<Command>,
}

/// Where the joined records go: the metrics and `trajectory.csv`.
struct Steps {
    metrics: MetricsAccumulator,
    trajectory: RecordWriter,
}

impl Steps {
    fn record(&mut self, r: &StepRecord) -> anyhow::Result<()> {
        self.metrics.push(r);
        self.trajectory.write(r).context("writing trajectory.csv")
    }
}

/// Everything the loop writes to, and what it has learnt of the run.
pub(super) struct Recorder {
    taps: Taps,
    /// Each topic's CSV file and sequence check, in [`TOPICS`] order.
    csv: [CsvFile; 4],
    checks: [SeqCheck; 4],
    mcap: McapLog,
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
    /// Create the run's files in `dir`.
    pub fn create(
        dir: &Path,
        run: &RunInfo,
        taps: Taps,
        metrics: MetricsAccumulator,
        truth_expected: bool,
        flush_every_ns: u64,
    ) -> anyhow::Result<Recorder> {
        let csv = [
            topic_csv::<Measurement>(dir)?,
            topic_csv::<PlantTruth>(dir)?,
            topic_csv::<Estimate>(dir)?,
            topic_csv::<Command>(dir)?,
        ];
        let trajectory_path = dir.join("trajectory.csv");
        let trajectory = RecordWriter::create(&trajectory_path)
            .with_context(|| format!("creating {}", trajectory_path.display()))?;
        let mcap = McapLog::create(dir, run)?;
        Ok(Recorder {
            taps,
            csv,
            checks: [SeqCheck::default(); 4],
            mcap,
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
    /// returns how the run ended.
    pub fn run(
        &mut self,
        report: &mut ProcessReport,
        mut wait: impl FnMut() -> Result<Wake, IpcError>,
    ) -> anyhow::Result<&'static str> {
        let mut handling = ns_histogram();
        let ended_by = loop {
            let wake = wait()?;
            let batch_start = monotonic_ns();
            let handled = self.receive_all()?;
            self.record_ready()?;
            if let Some(per_sample) = monotonic_ns()
                .saturating_sub(batch_start)
                .checked_div(handled)
            {
                handling.saturating_record(per_sample);
                report.handled += handled;
            }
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
        self.csv[T::INDEX].write(&sample)?;
        self.mcap.log(&sample)?;
        if check.accept(sample.seq()) {
            if let Some(slot) = self.joiner.slot(sample.seq()) {
                sample.place(slot);
            }
        }
        Ok(true)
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
        for file in &mut self.csv {
            file.flush()?;
        }
        self.steps.trajectory.flush()?;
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
        for file in &mut self.csv {
            file.finish()?;
        }
        let Steps {
            metrics,
            trajectory,
        } = self.steps;
        trajectory.finish().context("writing trajectory.csv")?;
        self.mcap.finish()?;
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
        })
    }
}
