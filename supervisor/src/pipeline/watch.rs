//! Following the children: progress, orderly stop, failure handling.

use std::process::ExitStatus;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use nbeam_shared::config::RestartRule;
use nbeam_shared::ipc::{self, control, topic, Inlet, Ipc};
use nbeam_shared::samples::PlantStatus;

use nbeam_shared::Role;

use super::decide::{self, Escalation, ExitFacts, OnExit};
use super::launch::Process;

/// How long the other roles get to finish after the plant ends or a stop is
/// requested, before SIGTERM; and after SIGTERM, before SIGKILL.
const GRACE: Duration = Duration::from_secs(5);
const TERM_GRACE: Duration = Duration::from_secs(2);
const POLL: Duration = Duration::from_millis(5);

/// How one role ended.
#[derive(Debug, Clone)]
pub struct Exit {
    pub role: Role,
    pub pid: u32,
    pub status: Option<ExitStatus>,
    /// The supervisor had to signal it (it did not end by itself).
    pub signalled_by_supervisor: Option<&'static str>,
}

impl Exit {
    pub fn clean(&self) -> bool {
        self.status.is_some_and(|s| s.success()) && self.signalled_by_supervisor.is_none()
    }

    pub fn describe(&self) -> String {
        use std::os::unix::process::ExitStatusExt;
        let base = match self.status {
            Some(s) => match (s.code(), s.signal()) {
                (Some(c), _) => format!("exit status {c}"),
                (None, Some(sig)) => format!("killed by signal {sig} ({})", signal_name(sig)),
                _ => s.to_string(),
            },
            None => "still running".to_string(),
        };
        match self.signalled_by_supervisor {
            Some(sig) => format!("{base} after the supervisor sent {sig}"),
            None => base,
        }
    }
}

pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGKILL => "SIGKILL",
        libc::SIGTERM => "SIGTERM",
        libc::SIGINT => "SIGINT",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGSTOP => "SIGSTOP",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        _ => "signal",
    }
}

/// Why the run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    Completed,
    Interrupted,
    ProcessFailed {
        role: Role,
        how: String,
        /// The plant's last reported period when the failure was seen (it
        /// reports ten times a second, so up to 0.1 s early).
        tick: Option<u64>,
    },
}

/// The kernel holds this child stopped (SIGSTOP, SIGTSTP, a debugger): a
/// stage the others can only see as silence, so it, not the process that
/// timed out waiting for it, is the one that failed.
fn is_stopped(p: &Process) -> bool {
    std::fs::read_to_string(format!("/proc/{}/stat", p.child.id()))
        .map(|s| {
            s.rsplit(')')
                .next()
                .is_some_and(|rest| rest.trim_start().starts_with(['T', 't']))
        })
        .unwrap_or(false)
}

/// The first child still running but stopped.
fn stalled(processes: &[Process], exits: &[Option<Exit>]) -> Option<Role> {
    processes
        .iter()
        .zip(exits)
        .find(|(p, e)| e.is_none() && is_stopped(p))
        .map(|(p, _)| p.role)
}

fn signal(p: &Process, sig: i32) {
    // SAFETY: plain kill(2) of the child's own process group.
    unsafe {
        libc::killpg(p.child.id() as libc::pid_t, sig);
    }
}

/// A process the supervisor started again after it failed.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Restart {
    pub role: Role,
    /// How the failed instance ended.
    pub how: String,
    /// The plant's last reported period when the failure was seen (it
    /// reports ten times a second, so this is up to 0.1 s early).
    pub tick: Option<u64>,
    /// Seconds into the watch when it was started again.
    pub at_s: f64,
    pub old_pid: u32,
    pub new_pid: u32,
}

/// A failed process waiting for its backoff.
struct Pending {
    due: Instant,
    how: String,
    /// The plant's last reported period when it failed.
    tick: Option<u64>,
    old_pid: u32,
}

/// Restarting failed processes: the rule per role and how to start one
/// (`spawn(role, n)` starts it for the `n`-th time again).
pub struct Restarter<'a> {
    pub rule: &'a dyn Fn(Role) -> Option<RestartRule>,
    pub spawn: &'a mut dyn FnMut(Role, u32) -> anyhow::Result<Process>,
}

/// What the watch has seen so far.
struct Watcher<'p, 'r> {
    processes: &'p mut [Process],
    restarter: Restarter<'r>,
    started: Instant,
    restarts: Vec<Restart>,
    restart_count: Vec<u32>,
    pending: Vec<Option<Pending>>,
    exits: Vec<Option<Exit>>,
    ending: Option<Ending>,
    last_tick: Option<u64>,
    stop_sent_at: Option<Instant>,
    term_sent_at: Option<Instant>,
}

fn progress_bar(steps: u64) -> ProgressBar {
    let bar = ProgressBar::new(steps);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} periods  t = {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

fn show(bar: &ProgressBar, s: &PlantStatus) {
    bar.set_position(s.seq + 1);
    bar.set_message(format!(
        "{:.2} s, loop latency p99 {:.0} µs, deadline misses {}",
        s.t,
        s.loop_latency_p99_ns as f64 / 1000.0,
        s.deadline_misses
    ));
}

/// Watch until every child has exited.
pub fn watch(
    node: &iceoryx2::node::Node<Ipc>,
    prefix: &str,
    run_info: &super::run_info::RunInfoBoard,
    processes: &mut [Process],
    steps: u64,
    show_progress: bool,
    restarter: Restarter<'_>,
) -> anyhow::Result<(Ending, Vec<Exit>, Vec<Restart>)> {
    let status = Inlet::<PlantStatus>::open(node, prefix, topic::STATUS, ipc::Delivery::Overwrite)?;
    let (_, control_service) = ipc::open_event(node, prefix, topic::CONTROL)?;
    let stopper = control_service
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{prefix}/control: create notifier: {e:?}"))?;
    let bar = show_progress.then(|| progress_bar(steps));
    let n = processes.len();
    let mut w = Watcher {
        processes,
        restarter,
        started: Instant::now(),
        restarts: Vec::new(),
        restart_count: vec![0; n],
        pending: (0..n).map(|_| None).collect(),
        exits: vec![None; n],
        ending: None,
        last_tick: None,
        stop_sent_at: None,
        term_sent_at: None,
    };
    let mut interrupted = false;
    loop {
        // Sleep through the node so SIGINT/SIGTERM to the supervisor are seen.
        if interrupted {
            std::thread::sleep(POLL);
        } else if node.wait(POLL).is_err() {
            interrupted = true;
            w.ending.get_or_insert(Ending::Interrupted);
        }
        run_info.refresh();
        w.reap();
        w.restart_due();
        while let Ok(Some(s)) = status.try_receive() {
            w.last_tick = Some(s.seq);
            if let Some(bar) = &bar {
                show(bar, &s);
            }
        }
        if w.exits.iter().all(Option::is_some) && w.pending.iter().all(Option::is_none) {
            break;
        }
        w.stop_if_due(|| {
            let _ =
                stopper.notify_with_custom_event_id(iceoryx2::prelude::EventId::new(control::STOP));
        });
        w.escalate();
    }
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let exits = w.exits.into_iter().flatten().collect();
    Ok((w.ending.unwrap_or(Ending::Completed), exits, w.restarts))
}

impl Watcher<'_, '_> {
    fn facts(&self, i: usize, success: bool, failure_known: bool) -> ExitFacts {
        let role = self.processes[i].role;
        ExitFacts {
            role,
            success,
            ended: self.ending.is_some(),
            stopping: self.stop_sent_at.is_some(),
            failure_known,
            restarts_used: self.restart_count[i],
            rule: (self.restarter.rule)(role),
        }
    }

    /// Collect the children that exited and decide what each exit means.
    fn reap(&mut self) {
        let mut failed: Option<(Role, String)> = None;
        for i in 0..self.processes.len() {
            if self.exits[i].is_some() || self.pending[i].is_some() {
                continue;
            }
            let p = &mut self.processes[i];
            let Ok(Some(st)) = p.child.try_wait() else {
                continue;
            };
            let exit = Exit {
                role: p.role,
                pid: p.child.id(),
                status: Some(st),
                signalled_by_supervisor: self.term_sent_at.map(|_| "SIGTERM"),
            };
            match decide::on_exit(self.facts(i, st.success(), failed.is_some())) {
                OnExit::Restart { after } => {
                    self.pending[i] = Some(Pending {
                        due: Instant::now() + after,
                        how: exit.describe(),
                        tick: self.last_tick,
                        old_pid: exit.pid,
                    });
                    continue;
                }
                OnExit::Fail => failed = Some((exit.role, exit.describe())),
                OnExit::RunEnded => self.stop_sent_at = Some(Instant::now()),
                OnExit::Record => {}
            }
            self.exits[i] = Some(exit);
        }
        if let Some((role, how)) = failed {
            let (role, how) = decide::blame(role, &how, stalled(self.processes, &self.exits));
            self.ending = Some(Ending::ProcessFailed {
                role,
                how,
                tick: self.last_tick,
            });
        }
    }

    /// Start again the failed children whose backoff is over; if the run
    /// ended meanwhile, their failure stands as it was.
    fn restart_due(&mut self) {
        for i in 0..self.processes.len() {
            let over = self.ending.is_some() || self.stop_sent_at.is_some();
            let due = self.pending[i]
                .as_ref()
                .is_some_and(|p| over || Instant::now() >= p.due);
            if !due {
                continue;
            }
            let Some(pending) = self.pending[i].take() else {
                continue;
            };
            if over {
                self.record_failed(i, pending.old_pid);
                continue;
            }
            // The dead instance's ports must go before the new one takes them.
            super::clean_dead_nodes();
            let restarts = self.restart_count[i] + 1;
            match (self.restarter.spawn)(self.processes[i].role, restarts) {
                Ok(new) => {
                    self.restart_count[i] = restarts;
                    self.restarts.push(Restart {
                        role: new.role,
                        how: pending.how,
                        tick: pending.tick,
                        at_s: self.started.elapsed().as_secs_f64(),
                        old_pid: pending.old_pid,
                        new_pid: new.child.id(),
                    });
                    self.processes[i] = new;
                }
                Err(e) => {
                    self.ending = Some(Ending::ProcessFailed {
                        role: self.processes[i].role,
                        how: format!("{}; restarting it failed: {e:#}", pending.how),
                        tick: self.last_tick,
                    });
                    self.record_failed(i, pending.old_pid);
                }
            }
        }
    }

    fn record_failed(&mut self, i: usize, old_pid: u32) {
        let p = &mut self.processes[i];
        self.exits[i] = Some(Exit {
            role: p.role,
            pid: old_pid,
            status: p.child.try_wait().ok().flatten(),
            signalled_by_supervisor: None,
        });
    }

    /// Once the ending is decided, ask the plant to end the run at its next
    /// tick; a failed pipeline cannot finish on its own, so the rest is
    /// terminated at once.
    fn stop_if_due(&mut self, request_stop: impl FnOnce()) {
        if self.ending.is_none() || self.stop_sent_at.is_some() {
            return;
        }
        request_stop();
        self.stop_sent_at = Some(Instant::now());
        if matches!(self.ending, Some(Ending::ProcessFailed { .. })) {
            self.signal_running(libc::SIGTERM);
            self.term_sent_at = Some(Instant::now());
        }
    }

    fn running(&self) -> Vec<usize> {
        (0..self.processes.len())
            .filter(|&i| self.exits[i].is_none())
            .collect()
    }

    fn signal_running(&self, sig: i32) {
        for i in self.running() {
            signal(&self.processes[i], sig);
        }
    }

    /// Children that do not finish after the stop get SIGTERM, then SIGKILL.
    fn escalate(&mut self) {
        let since = |t: Option<Instant>| t.map(|t| t.elapsed());
        match decide::escalation(
            since(self.stop_sent_at),
            since(self.term_sent_at),
            GRACE,
            TERM_GRACE,
        ) {
            Escalation::Wait => {}
            Escalation::Terminate => {
                if self.ending.is_none() {
                    let running: Vec<Role> = self
                        .running()
                        .into_iter()
                        .map(|i| self.processes[i].role)
                        .collect();
                    let stopped = stalled(self.processes, &self.exits);
                    let (role, how) = decide::blame_overdue(&running, stopped, GRACE);
                    self.ending = Some(Ending::ProcessFailed {
                        role,
                        how,
                        tick: self.last_tick,
                    });
                }
                self.signal_running(libc::SIGTERM);
                self.term_sent_at = Some(Instant::now());
            }
            Escalation::Kill => {
                for i in self.running() {
                    let p = &mut self.processes[i];
                    signal(p, libc::SIGKILL);
                    let st = p.child.wait().ok();
                    self.exits[i] = Some(Exit {
                        role: p.role,
                        pid: p.child.id(),
                        status: st,
                        signalled_by_supervisor: Some("SIGKILL"),
                    });
                }
            }
        }
    }
}

/// Stop and reap every child (used when start-up fails).
pub fn kill_all(processes: &mut [Process]) {
    for p in processes.iter_mut() {
        if let Ok(None) = p.child.try_wait() {
            signal(p, libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + TERM_GRACE;
    for p in processes.iter_mut() {
        while let Ok(None) = p.child.try_wait() {
            if Instant::now() >= deadline {
                signal(p, libc::SIGKILL);
                let _ = p.child.wait();
                break;
            }
            std::thread::sleep(POLL);
        }
    }
}
