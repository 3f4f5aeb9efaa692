//! The pipeline run's summary: the logger's metrics, the plant's timing,
//! every process's CPU and handling time, and how each ended, gathered from
//! the reports the processes leave in the run directory into one
//! [`RunSummary`].

use std::collections::BTreeMap;
use std::path::Path;

use serde::de::DeserializeOwned;

use nbeam_actuator::ActuatorReport as PlantReport;
use nbeam_logger::process::LoggerReport;
use nbeam_report::summary::{
    Counters, CpuSummary, EndingSummary, PipelineStats, ProcessSummary, RestartSummary,
};
use nbeam_report::RunSummary;
use nbeam_shared::node::{report_path, ProcessReport};
use nbeam_shared::{Role, Scenario};

use super::watch::{Ending, Exit, Restart};

/// Everything a pipeline run reports.
#[derive(Debug, Clone)]
pub struct PipelineOutcome {
    pub summary: RunSummary,
    pub ending: Ending,
    pub samples_lost: u64,
    pub all_clean: bool,
}

/// A report a process left in the run directory; `None` when it left none
/// (it was killed) or the file is not one. A non-finite metric (written as
/// `null`) reads back as NaN.
fn read_report<R: DeserializeOwned>(run_dir: &Path, role: Role) -> Option<R> {
    let text = std::fs::read_to_string(report_path(run_dir, role)).ok()?;
    nbeam_shared::json::from_str_lenient(&text).ok()
}

/// What the watcher saw.
pub struct Watched<'a> {
    pub ending: &'a Ending,
    pub exits: &'a [Exit],
    pub restarts: &'a [Restart],
}

/// Where and how the run happened.
pub struct RunFacts<'a> {
    pub run_dir: &'a Path,
    pub prefix: &'a str,
    pub wall_s: f64,
    pub cleaned_nodes: usize,
}

pub fn build(scenario: &Scenario, facts: RunFacts<'_>, watched: Watched<'_>) -> PipelineOutcome {
    let run_dir = facts.run_dir;
    let logger: Option<LoggerReport> = read_report(run_dir, Role::Logger);
    let plant: Option<PlantReport> = read_report(run_dir, Role::Plant);
    let pipeline = pipeline_stats(run_dir, logger.as_ref(), plant.as_ref());
    let (processes, cpu_total) = processes(run_dir, watched.exits);
    let ending = with_cause(exact_ending(watched.ending, &pipeline), run_dir);
    let summary = RunSummary {
        scenario: scenario.name.clone(),
        mode: scenario.pipeline.mode.as_str().to_string(),
        ts: scenario.timing.ts,
        duration: scenario.timing.duration,
        steps: logger.as_ref().map(|l| l.steps),
        metrics: logger.as_ref().map(|l| l.metrics.clone()),
        final_state: logger.as_ref().map(|l| l.final_state),
        trajectory_digest: logger.as_ref().map(|l| l.trajectory_digest.clone()),
        counters: Counters {
            plant_saturated: plant.as_ref().map(|p| p.saturated),
            plant_non_finite_replaced: plant.as_ref().map(|p| p.non_finite_replaced),
            controller_singularity_floored: None,
            controller_non_finite_replaced: None,
        },
        pipeline: Some(pipeline.clone()),
        processes: Some(processes),
        cpu: Some(cpu(cpu_total, facts.wall_s)),
        ending: Some(ending_summary(&ending)),
        run_dir: Some(run_dir.display().to_string()),
        prefix: Some(facts.prefix.to_string()),
        stale_nodes_cleaned: Some(facts.cleaned_nodes as u64),
        restarts: Some(watched.restarts.iter().map(restart_summary).collect()),
        link: link_summary(run_dir),
    };
    PipelineOutcome {
        summary,
        ending,
        samples_lost: pipeline.samples_lost,
        all_clean: watched.exits.len() == Role::ALL.len() && watched.exits.iter().all(Exit::clean),
    }
}

/// The link reports both sides left (`link.<host>.json`), if the run
/// spanned hosts.
fn link_summary(run_dir: &Path) -> Option<nbeam_shared::link_report::LinkSummary> {
    use nbeam_shared::link_report::{LinkReport, LinkSummary};
    let mut sides: Vec<LinkReport> = std::fs::read_dir(run_dir)
        .ok()?
        .flatten()
        .filter(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            name.starts_with("link.") && name.ends_with(".json")
        })
        .filter_map(|e| std::fs::read_to_string(e.path()).ok())
        .filter_map(|t| nbeam_shared::json::from_str_lenient(&t).ok())
        .collect();
    sides.sort_by(|a, b| a.side.cmp(&b.side));
    (!sides.is_empty()).then(|| LinkSummary::of(sides))
}

/// The period a failure happened in, where the log says it exactly: the
/// first period the log lacks (a stage that died never gave its output for
/// it). Without the logger's report the plant's last status stands (it
/// reports ten times a second).
/// A process that failed by itself said why as its last word: the ending
/// carries it, so the summary names the real cause (a killed process has
/// no last word of its own).
fn with_cause(ending: Ending, run_dir: &std::path::Path) -> Ending {
    match ending {
        Ending::ProcessFailed { role, how, tick } if how.starts_with("exit status") => {
            let log = run_dir.join(format!("{role}.log"));
            let how = match super::compat::last_line(&log) {
                Some(line) => format!("{how}: {line}"),
                None => how,
            };
            Ending::ProcessFailed { role, how, tick }
        }
        other => other,
    }
}

fn exact_ending(ending: &Ending, p: &PipelineStats) -> Ending {
    match ending {
        Ending::ProcessFailed { role, how, tick } if p.incomplete_periods.is_some() => {
            let first_missing = p.log_complete_through.map_or(0, |c| c + 1);
            Ending::ProcessFailed {
                role: *role,
                how: how.clone(),
                tick: Some(first_missing).or(*tick),
            }
        }
        other => other.clone(),
    }
}

fn pipeline_stats(
    run_dir: &Path,
    logger: Option<&LoggerReport>,
    plant: Option<&PlantReport>,
) -> PipelineStats {
    let topics = logger.map(|l| l.topics.clone());
    let sum = |field: fn(&nbeam_logger::process::TopicCounts) -> u64| {
        topics.iter().flat_map(|t| t.values()).map(field).sum()
    };
    PipelineStats {
        samples_lost: sum(|c| c.lost),
        duplicates: sum(|c| c.duplicates),
        incomplete_periods: logger.map(|l| l.incomplete),
        log_complete_through: match logger {
            Some(l) => l.complete_through,
            None => complete_through_on_disk(run_dir),
        },
        ticks: plant.map(|p| p.ticks),
        loop_s: plant.map(|p| p.loop_s),
        periods_per_second: plant.and_then(|p| (p.loop_s > 0.0).then(|| p.ticks as f64 / p.loop_s)),
        deadline_misses: plant.map(|p| p.deadline_misses),
        late_commands: plant.map(|p| p.late_commands),
        safe_command_periods: plant.map(|p| p.safe_command_periods),
        loop_latency_us: plant.map(|p| p.loop_latency_us),
        tick_lateness_us: plant.map(|p| p.tick_lateness_us),
        topics,
    }
}

/// Each role's exit and report; the CPU time of all.
fn processes(run_dir: &Path, exits: &[Exit]) -> (BTreeMap<String, ProcessSummary>, f64) {
    let mut cpu_total = 0.0;
    let mut map = BTreeMap::new();
    for role in Role::ALL {
        let exit = exits.iter().find(|e| e.role == role);
        let report: Option<ProcessReport> = read_report(run_dir, role);
        if let Some(r) = &report {
            cpu_total += r.cpu_user_s + r.cpu_system_s;
        }
        let r = report.as_ref();
        map.insert(
            role.as_str().to_string(),
            ProcessSummary {
                pid: exit.map(|e| e.pid),
                exit: exit.map(Exit::describe),
                clean: exit.is_some_and(Exit::clean),
                report: report.is_some(),
                ended_by: r.map(|r| r.ended_by.clone()),
                handled: r.map(|r| r.handled),
                handling_us: r.map(|r| r.handling_us),
                cpu_user_s: r.map(|r| r.cpu_user_s),
                cpu_system_s: r.map(|r| r.cpu_system_s),
                rejected: r.map(|r| r.rejected),
                counters: r.map(|r| r.counters.clone()),
                wait: r.map(|r| r.wait.clone()),
                realtime: r.map(|r| r.realtime.clone()),
                peak_rss_kib: r.and_then(|r| r.peak_rss_kib),
            },
        );
    }
    (map, cpu_total)
}

fn cpu(total_s: f64, wall_s: f64) -> CpuSummary {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as f64;
    let share = total_s / wall_s.max(1e-9);
    CpuSummary {
        total_s,
        wall_s,
        share_of_one_core: share,
        share_of_machine: share / cores,
        cores,
    }
}

fn ending_summary(ending: &Ending) -> EndingSummary {
    match ending {
        Ending::Completed => EndingSummary::Completed,
        Ending::Interrupted => EndingSummary::Interrupted,
        Ending::ProcessFailed { role, how, tick } => EndingSummary::ProcessFailed {
            process: role.as_str().to_string(),
            how: how.clone(),
            tick: *tick,
        },
    }
}

fn restart_summary(r: &Restart) -> RestartSummary {
    RestartSummary {
        role: r.role.as_str().to_string(),
        how: r.how.clone(),
        tick: r.tick,
        at_s: r.at_s,
        old_pid: r.old_pid,
        new_pid: r.new_pid,
    }
}

/// Without the logger's report (it died), the last period up to which the
/// log on disk holds every period from 0: from the complete chunks of
/// `run.mcap`, or, where the run wrote CSV files too, the shortest of them.
fn complete_through_on_disk(run_dir: &Path) -> Option<u64> {
    complete_through_in_csv(run_dir).or_else(|| complete_through_in_mcap(run_dir))
}

/// The last period every topic of `run.mcap` holds from 0 without a gap.
fn complete_through_in_mcap(run_dir: &Path) -> Option<u64> {
    let path = run_dir.join(nbeam_logger::mcap_log::FILE_NAME);
    let log = nbeam_report::export::read_mcap(&path).ok()?;
    let seqs = |s: &mut dyn Iterator<Item = u64>| leading_run(s);
    let mut counts = vec![
        seqs(&mut log.measurements.iter().map(|m| m.seq)),
        seqs(&mut log.estimates.iter().map(|e| e.seq)),
        seqs(&mut log.commands.iter().map(|c| c.seq)),
    ];
    if !log.truths.is_empty() {
        counts.push(seqs(&mut log.truths.iter().map(|t| t.seq)));
    }
    counts.into_iter().min().and_then(|n| n.checked_sub(1))
}

/// How many of `0, 1, 2, ...` the sequence numbers begin with.
fn leading_run(seqs: &mut dyn Iterator<Item = u64>) -> u64 {
    let mut n = 0;
    for seq in seqs {
        if seq != n {
            break;
        }
        n += 1;
    }
    n
}

/// The CSV files are written in order and flushed on their own, so the
/// shortest one decides; a last line cut short by the crash (no newline)
/// does not count. `None` when the run wrote none.
fn complete_through_in_csv(run_dir: &Path) -> Option<u64> {
    ["trajectory", "measurement", "truth", "estimate", "command"]
        .iter()
        .filter_map(|name| std::fs::read_to_string(run_dir.join(format!("{name}.csv"))).ok())
        .map(|text| complete_rows(&text))
        .min()
        .and_then(|rows| rows.checked_sub(1))
}

/// Rows `0, 1, 2, ...` in order after the header, each ended by a newline.
fn complete_rows(text: &str) -> u64 {
    let mut rows = 0u64;
    for line in text.split_inclusive('\n').skip(1) {
        let seq = line
            .strip_suffix('\n')
            .and_then(|l| l.split(',').next())
            .and_then(|q| q.parse::<u64>().ok());
        if seq != Some(rows) {
            break;
        }
        rows += 1;
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_cut_short_or_out_of_order_ends_the_complete_part() {
        assert_eq!(complete_rows("seq,t\n0,0\n1,1\n2,2\n"), 3);
        assert_eq!(complete_rows("seq,t\n0,0\n1,1\n2,2"), 2);
        assert_eq!(complete_rows("seq,t\n0,0\n2,2\n"), 1);
        assert_eq!(complete_rows("seq,t\n"), 0);
    }

    #[test]
    fn the_complete_part_of_a_topic_ends_at_its_first_gap() {
        assert_eq!(leading_run(&mut [0, 1, 2].into_iter()), 3);
        assert_eq!(leading_run(&mut [0, 1, 3, 4].into_iter()), 2);
        assert_eq!(leading_run(&mut [1, 2].into_iter()), 0);
        assert_eq!(leading_run(&mut std::iter::empty()), 0);
    }

    fn stats(complete_through: Option<u64>, logged: bool) -> PipelineStats {
        PipelineStats {
            samples_lost: 0,
            duplicates: 0,
            incomplete_periods: logged.then_some(0),
            log_complete_through: complete_through,
            ticks: None,
            loop_s: None,
            periods_per_second: None,
            deadline_misses: None,
            late_commands: None,
            safe_command_periods: None,
            loop_latency_us: None,
            tick_lateness_us: None,
            topics: None,
        }
    }

    #[test]
    fn a_failure_is_placed_at_the_first_period_the_log_lacks() {
        let failed = |tick| Ending::ProcessFailed {
            role: Role::Controller,
            how: "killed".into(),
            tick,
        };
        let tick_of = |e: Ending| match e {
            Ending::ProcessFailed { tick, .. } => tick,
            _ => panic!("not a failure"),
        };
        // The logger's report: exact, whatever the status said.
        assert_eq!(
            tick_of(exact_ending(
                &failed(Some(33_787)),
                &stats(Some(37_292), true)
            )),
            Some(37_293)
        );
        assert_eq!(
            tick_of(exact_ending(&failed(None), &stats(None, true))),
            Some(0)
        );
        // No logger report: the status's period stands.
        assert_eq!(
            tick_of(exact_ending(&failed(Some(5)), &stats(Some(3), false))),
            Some(5)
        );
        assert_eq!(
            exact_ending(&Ending::Completed, &stats(Some(9), true)),
            Ending::Completed
        );
    }
}
