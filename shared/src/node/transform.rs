//! The loop of a stage that maps each sample of one topic to one of another
//! (the estimator and the controller).

use std::time::Duration;

use hdrhistogram::Histogram;
use iceoryx2::prelude::ZeroCopySend;

use super::report::{ns_histogram, Percentiles, ProcessReport};
use super::sequenced::{judge, Sequenced, Verdict};
use super::NodeArgs;
use crate::clock::monotonic_ns;
use crate::config::{ClockMode, RoleSettings};
use crate::health::{HealthMeter, HealthOutlet};
use crate::ipc::{self, Delivery, Inlet, IpcError, Outlet, Wake};
use crate::Scenario;

/// What a stage does with each input: its step, the end marker it forwards,
/// and its answer to a rejected input (see [`judge`]), so the period still
/// gets its output and the controller answers with the safe command.
pub struct Transform<S, E, R> {
    pub step: S,
    pub end: E,
    pub reject: R,
}

/// Inputs rejected, by reason.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct Rejections {
    stale: u64,
    non_finite: u64,
    time_backwards: u64,
}

impl Rejections {
    fn count(&mut self, verdict: Verdict) {
        match verdict {
            Verdict::Accept => {}
            Verdict::Stale => self.stale += 1,
            Verdict::NonFinite => self.non_finite += 1,
            Verdict::TimeBackwards => self.time_backwards += 1,
        }
    }

    fn total(&self) -> u64 {
        self.stale + self.non_finite + self.time_backwards
    }
}

/// How long a stage waits for its next input before it calls the producer
/// dead or hung: the start-up allowance on top until the first sample.
pub fn patience(seen_any: bool, startup: Duration, input_timeout: Duration) -> Duration {
    if seen_any {
        input_timeout
    } else {
        startup + input_timeout
    }
}

/// Why a stage ended without failing.
enum Ended {
    EndOfRun,
    Terminated,
}

/// Where a stage stands between samples.
struct Progress {
    handling: Histogram<u64>,
    rejected: Rejections,
    handled: u64,
    last_input_ns: u64,
    seen_any: bool,
    expected: u64,
    last_stamp_ns: u64,
    next_due_ns: Option<u64>,
    health: HealthMeter,
}

/// Run a stage until the end marker or SIGTERM: block on the input's event
/// by the role's wait policy, drain it, step every waiting sample in order,
/// publish. A stage never steps on what it rejects, so one bad sample from a
/// foreign producer cannot poison its state.
pub fn run_transform<I, O>(
    settings: &RoleSettings,
    args: &NodeArgs,
    scenario: &Scenario,
    topics: (&str, &str),
    mut t: Transform<impl FnMut(&I) -> O, impl Fn(&I) -> O, impl Fn(&I) -> O>,
) -> anyhow::Result<ProcessReport>
where
    I: std::fmt::Debug + ZeroCopySend + Copy + Sequenced + 'static,
    O: std::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    let started = monotonic_ns();
    let mut report = ProcessReport::new(settings.role);
    report.apply_settings(settings);
    let node = ipc::node(settings.role.as_str())?;
    let input_timeout = Duration::from_secs_f64(settings.input_timeout_s);
    let mode = scenario.pipeline.mode;
    let inlet = Inlet::<I>::open(&node, &args.prefix, topics.0, Delivery::for_mode(mode))?;
    // Half the role's input timeout: a reader of this stage's output that
    // stops taking samples is named before the next stage (by default with
    // the same timeout) gives up on this one and blames it.
    let output = Delivery::for_mode_within(mode, input_timeout / 2);
    let outlet = Outlet::<O>::open(&node, &args.prefix, topics.1, output)?;
    let mut health_out = HealthOutlet::open_or_warn(&node, &args.prefix, settings.role);
    let startup = Duration::from_secs_f64(scenario.pipeline.startup_timeout);
    // In real time the producer runs on the plant's schedule: the next
    // sample follows this one by one period.
    let period_ns = (scenario.pipeline.mode == ClockMode::Realtime)
        .then(|| (scenario.timing.ts * 1e9).round() as u64);
    let mut p = Progress {
        handling: ns_histogram(),
        rejected: Rejections::default(),
        handled: 0,
        last_input_ns: monotonic_ns(),
        seen_any: false,
        expected: 0,
        last_stamp_ns: 0,
        next_due_ns: None,
        health: HealthMeter::new(settings.role, args.restarts),
    };
    let ended = loop {
        let allowed = patience(p.seen_any, startup, input_timeout);
        let idle = Duration::from_nanos(monotonic_ns().saturating_sub(p.last_input_ns));
        if idle >= allowed {
            anyhow::bail!(
                "no sample on {} for {:.1} s: the producer is dead or hung",
                inlet.name(),
                idle.as_secs_f64()
            );
        }
        let deadline = monotonic_ns() + (allowed - idle).as_nanos() as u64;
        let wake = settings.wait.wait_on(&inlet, p.next_due_ns, deadline)?;
        if wake == Wake::TerminationRequested {
            break Ended::Terminated;
        }
        if let Some(e) = take_waiting(&inlet, &outlet, &mut t, &mut p, period_ns)? {
            break e;
        }
        if let Some(out) = health_out.as_mut() {
            out.publish_due(&mut p.health, monotonic_ns());
        }
    };
    if let Some(out) = health_out.as_mut() {
        out.publish(&p.health.final_report(monotonic_ns()));
    }
    let ended_by = match ended {
        Ended::EndOfRun => "end of run",
        Ended::Terminated => "terminated",
    };
    let mut report = finish(report, &p, started, ended_by);
    if let Some(out) = &health_out {
        report
            .counters
            .insert("health_send_failures".to_string(), out.failed_sends());
    }
    Ok(report)
}

/// Step every sample waiting on `inlet`, in order; `Some` once the end
/// marker has been forwarded.
fn take_waiting<I, O>(
    inlet: &Inlet<I>,
    outlet: &Outlet<O>,
    t: &mut Transform<impl FnMut(&I) -> O, impl Fn(&I) -> O, impl Fn(&I) -> O>,
    p: &mut Progress,
    period_ns: Option<u64>,
) -> Result<Option<Ended>, IpcError>
where
    I: std::fmt::Debug + ZeroCopySend + Copy + Sequenced + 'static,
    O: std::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    while let Some(sample) = inlet.try_receive()? {
        let taken = monotonic_ns();
        p.last_input_ns = taken;
        p.seen_any = true;
        if sample.is_end() {
            outlet.send((t.end)(&sample))?;
            return Ok(Some(Ended::EndOfRun));
        }
        let verdict = judge(&sample, p.expected, p.last_stamp_ns);
        p.rejected.count(verdict);
        match verdict {
            Verdict::Accept => {}
            // A sample from the past would rewind the stage's state.
            Verdict::Stale => continue,
            Verdict::NonFinite | Verdict::TimeBackwards => {
                p.expected = sample.seq() + 1;
                outlet.send((t.reject)(&sample))?;
                continue;
            }
        }
        p.expected = sample.seq() + 1;
        p.last_stamp_ns = sample.stamp_ns();
        p.next_due_ns = period_ns.map(|ts| sample.stamp_ns() + ts);
        outlet.send((t.step)(&sample))?;
        let handling_ns = monotonic_ns().saturating_sub(taken);
        p.handling.saturating_record(handling_ns);
        p.health.record_handling(handling_ns, 1);
        p.handled += 1;
    }
    Ok(None)
}

/// Close a stage's report: handling times and what it rejected, by reason.
fn finish(mut report: ProcessReport, p: &Progress, started: u64, ended_by: &str) -> ProcessReport {
    report.handling_us = Percentiles::of(&p.handling);
    report.handled = p.handled;
    report.rejected = p.rejected.total();
    let r = p.rejected;
    for (name, n) in [
        ("rejected_stale", r.stale),
        ("rejected_non_finite", r.non_finite),
        ("rejected_time_backwards", r.time_backwards),
    ] {
        report.counters.insert(name.to_string(), n);
    }
    report.close(started, ended_by);
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_sample_gets_the_start_up_allowance_on_top() {
        let s = Duration::from_secs(2);
        let t = Duration::from_secs(5);
        assert_eq!(patience(false, s, t), Duration::from_secs(7));
        assert_eq!(patience(true, s, t), t);
    }

    #[test]
    fn every_rejection_is_counted_under_its_reason() {
        let mut r = Rejections::default();
        for v in [
            Verdict::Accept,
            Verdict::Stale,
            Verdict::NonFinite,
            Verdict::NonFinite,
            Verdict::TimeBackwards,
        ] {
            r.count(v);
        }
        assert_eq!((r.stale, r.non_finite, r.time_backwards), (1, 2, 1));
        assert_eq!(r.total(), 4);
    }
}
