//! Following the children: progress, orderly stop, failure handling.

use std::process::ExitStatus;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use nbeam_shared::ipc::{self, control, topic, Inlet, Ipc};
use nbeam_shared::samples::PlantStatus;

use super::launch::{Process, Role};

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
    pub role: &'static str,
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

/// A failed process waiting for its backoff: when it is due, how it ended,
/// the plant's last period then, its pid.
type PendingRestart = (Instant, String, Option<u64>, u32);

/// Restarting failed processes: the policy per role and how to start one.
pub struct Restarter<'a> {
    /// `(max_restarts, first backoff s)` for the roles restarted on failure.
    pub policy: &'a dyn Fn(Role) -> Option<(u32, f64)>,
    pub spawn: &'a mut dyn FnMut(Role) -> anyhow::Result<Process>,
}

/// Watch until every child has exited.
pub fn watch(
    node: &iceoryx2::node::Node<Ipc>,
    prefix: &str,
    processes: &mut [Process],
    steps: u64,
    show_progress: bool,
    restarter: Restarter<'_>,
) -> anyhow::Result<(Ending, Vec<Exit>, Vec<Restart>)> {
    let Restarter { policy, spawn } = restarter;
    let watch_started = Instant::now();
    let mut restarts: Vec<Restart> = Vec::new();
    let mut restart_count: Vec<u32> = processes.iter().map(|_| 0).collect();
    let mut pending: Vec<Option<PendingRestart>> = processes.iter().map(|_| None).collect();
    let mut last_tick: Option<u64> = None;
    let status = Inlet::<PlantStatus>::open(node, prefix, topic::STATUS, ipc::Delivery::Overwrite)?;
    let (_, control_service) = ipc::open_event(node, prefix, topic::CONTROL)?;
    let stopper = control_service
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{prefix}/control: create notifier: {e:?}"))?;
    let bar = show_progress.then(|| {
        let bar = ProgressBar::new(steps);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} periods  t = {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar
    });

    let mut exits: Vec<Option<Exit>> = processes.iter().map(|_| None).collect();
    let mut ending: Option<Ending> = None;
    let mut stop_sent_at: Option<Instant> = None;
    let mut term_sent_at: Option<Instant> = None;
    let mut interrupted = false;

    loop {
        let mut failed: Option<(Role, String)> = None;
        // Sleep through the node so SIGINT/SIGTERM to the supervisor are seen.
        if interrupted {
            std::thread::sleep(POLL);
        } else if node.wait(POLL).is_err() {
            interrupted = true;
            ending.get_or_insert(Ending::Interrupted);
        }

        for (i, p) in processes.iter_mut().enumerate() {
            if exits[i].is_some() || pending[i].is_some() {
                continue;
            }
            if let Ok(Some(st)) = p.child.try_wait() {
                let signalled = term_sent_at.map(|_| "SIGTERM");
                let exit = Exit {
                    role: p.role,
                    pid: p.child.id(),
                    status: Some(st),
                    signalled_by_supervisor: signalled,
                };
                let ok = st.success();
                let may_restart = !ok
                    && ending.is_none()
                    && stop_sent_at.is_none()
                    && policy(p.role).is_some_and(|(max, _)| restart_count[i] < max);
                if may_restart {
                    let (_, backoff) = policy(p.role).unwrap_or((0, 0.0));
                    let delay = backoff * f64::from(1u32 << restart_count[i].min(16));
                    pending[i] = Some((
                        Instant::now() + Duration::from_secs_f64(delay),
                        exit.describe(),
                        last_tick,
                        exit.pid,
                    ));
                    continue;
                }
                if !ok && ending.is_none() && failed.is_none() {
                    failed = Some((p.role, exit.describe()));
                }
                if p.role == Role::Plant && ok && stop_sent_at.is_none() {
                    // The plant ended the run; the others finish on its end marker.
                    stop_sent_at = Some(Instant::now());
                }
                exits[i] = Some(exit);
            }
        }
        if let Some((role, how)) = failed {
            ending = Some(match stalled(processes, &exits) {
                Some(stopped) => Ending::ProcessFailed {
                    role: stopped,
                    how: format!(
                        "was stopped (SIGSTOP or similar) and stalled the pipeline; then the {} process failed: {how}",
                        role.as_str()
                    ),
                    tick: last_tick,
                },
                None => Ending::ProcessFailed {
                    role,
                    how,
                    tick: last_tick,
                },
            });
        }

        for i in 0..processes.len() {
            let ended = ending.is_some() || stop_sent_at.is_some();
            let due = pending[i]
                .as_ref()
                .is_some_and(|(at, ..)| ended || Instant::now() >= *at);
            if !due {
                continue;
            }
            let Some((_, how, tick, old_pid)) = pending[i].take() else {
                continue;
            };
            if ending.is_some() || stop_sent_at.is_some() {
                // The run ended meanwhile: the failure stands as it was.
                exits[i] = Some(Exit {
                    role: processes[i].role,
                    pid: old_pid,
                    status: processes[i].child.try_wait().ok().flatten(),
                    signalled_by_supervisor: None,
                });
                continue;
            }
            // The dead instance's ports must go before the new one takes them.
            super::clean_dead_nodes();
            match spawn(processes[i].role) {
                Ok(new) => {
                    restart_count[i] += 1;
                    restarts.push(Restart {
                        role: new.role.as_str(),
                        how,
                        tick,
                        at_s: watch_started.elapsed().as_secs_f64(),
                        old_pid,
                        new_pid: new.child.id(),
                    });
                    processes[i] = new;
                }
                Err(e) => {
                    ending = Some(Ending::ProcessFailed {
                        role: processes[i].role,
                        how: format!("{how}; restarting it failed: {e:#}"),
                        tick: last_tick,
                    });
                    exits[i] = Some(Exit {
                        role: processes[i].role,
                        pid: old_pid,
                        status: processes[i].child.try_wait().ok().flatten(),
                        signalled_by_supervisor: None,
                    });
                }
            }
        }

        let mut last = None;
        while let Ok(Some(s)) = status.try_receive() {
            last_tick = Some(s.seq);
            last = Some(s);
        }
        if let Some(bar) = &bar {
            if let Some(s) = last {
                bar.set_position(s.seq + 1);
                bar.set_message(format!(
                    "{:.2} s, loop latency p99 {:.0} µs, deadline misses {}",
                    s.t,
                    s.loop_latency_p99_ns as f64 / 1000.0,
                    s.deadline_misses
                ));
            }
        }

        if exits.iter().all(Option::is_some) && pending.iter().all(Option::is_none) {
            break;
        }

        // A stop is due: ask the plant to end the run at its next tick.
        if ending.is_some() && stop_sent_at.is_none() {
            let _ =
                stopper.notify_with_custom_event_id(iceoryx2::prelude::EventId::new(control::STOP));
            stop_sent_at = Some(Instant::now());
            if matches!(ending, Some(Ending::ProcessFailed { .. })) {
                // A broken pipeline cannot finish on its own: terminate the rest.
                for (i, p) in processes.iter().enumerate() {
                    if exits[i].is_none() {
                        signal(p, libc::SIGTERM);
                    }
                }
                term_sent_at = Some(Instant::now());
            }
        }
        if let Some(at) = stop_sent_at {
            if term_sent_at.is_none() && at.elapsed() >= GRACE {
                if ending.is_none() {
                    let grace = GRACE.as_secs_f64();
                    ending = Some(match stalled(processes, &exits) {
                        Some(stopped) => Ending::ProcessFailed {
                            role: stopped,
                            how: format!(
                                "was stopped (SIGSTOP or similar) and did not finish within {grace:.0} s of the end of the run"
                            ),
                            tick: last_tick,
                        },
                        None => Ending::ProcessFailed {
                            role: processes
                                .iter()
                                .enumerate()
                                .find(|(i, _)| exits[*i].is_none())
                                .map(|(_, p)| p.role)
                                .unwrap_or(Role::Logger),
                            how: format!("did not finish within {grace:.0} s of the end of the run"),
                            tick: last_tick,
                        },
                    });
                }
                for (i, p) in processes.iter().enumerate() {
                    if exits[i].is_none() {
                        signal(p, libc::SIGTERM);
                    }
                }
                term_sent_at = Some(Instant::now());
            }
        }
        if let Some(at) = term_sent_at {
            if at.elapsed() >= TERM_GRACE {
                for (i, p) in processes.iter_mut().enumerate() {
                    if exits[i].is_none() {
                        signal(p, libc::SIGKILL);
                        let st = p.child.wait().ok();
                        exits[i] = Some(Exit {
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
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    let exits = exits.into_iter().flatten().collect();
    Ok((ending.unwrap_or(Ending::Completed), exits, restarts))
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
