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
    ProcessFailed { role: Role, how: String },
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

/// Watch until every child has exited.
pub fn watch(
    node: &iceoryx2::node::Node<Ipc>,
    prefix: &str,
    processes: &mut [Process],
    steps: u64,
    show_progress: bool,
) -> anyhow::Result<(Ending, Vec<Exit>)> {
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
            if exits[i].is_some() {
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
                },
                None => Ending::ProcessFailed { role, how },
            });
        }

        let mut last = None;
        while let Ok(Some(s)) = status.try_receive() {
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

        if exits.iter().all(Option::is_some) {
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
                        },
                        None => Ending::ProcessFailed {
                            role: processes
                                .iter()
                                .enumerate()
                                .find(|(i, _)| exits[*i].is_none())
                                .map(|(_, p)| p.role)
                                .unwrap_or(Role::Logger),
                            how: format!("did not finish within {grace:.0} s of the end of the run"),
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
    Ok((ending.unwrap_or(Ending::Completed), exits))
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
