//! `supervisor agent`: the rig's long-running side. It listens where its
//! own file says, answers one run at a time, runs the plant with the
//! command line its own file gives, bridges the plant's topics to the
//! leader, and stops the plant if the leader goes.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use zenoh::query::Query;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use nbeam_link::bridge::{Bridge, BridgeSpec, Side};
use nbeam_link::proto::{self, AgentEvent, Answer, RunFile, RunRequest};
use nbeam_link::session::SessionSpec;
use nbeam_link::{keys, LinkReport};
use nbeam_shared::config::ClockMode;
use nbeam_shared::ipc::{self, control, topic};
use nbeam_shared::{Role, Scenario};

use super::admit::admit;
use super::agent_config::AgentConfig;
use crate::pipeline::{self, handshake, launch, run_dir};

/// After the leader is lost, the plant is asked to stop at its next tick;
/// it gets SIGTERM after this, and SIGKILL after as long again.
pub const STOP_GRACE: Duration = Duration::from_secs(1);

/// The longest start-up the agent waits for, whatever a scenario asks.
const MAX_STARTUP: Duration = Duration::from_secs(600);

/// The largest file brought back to the leader.
const MAX_FILE: usize = 4 << 20;

/// Files of the rig's run directory that go back to the leader.
fn run_files(run_dir: &Path, host: &str) -> Vec<RunFile> {
    let names = [
        "plant.log".to_string(),
        nbeam_shared::node::report_path(run_dir, Role::Plant)
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default(),
        LinkReport::file_name(host),
    ];
    names
        .iter()
        .filter_map(|name| {
            let mut text = std::fs::read_to_string(run_dir.join(name)).ok()?;
            if text.len() > MAX_FILE {
                let mut cut = MAX_FILE;
                while !text.is_char_boundary(cut) {
                    cut -= 1;
                }
                text.truncate(cut);
                text.push_str("\n(cut at 4 MiB by the agent)\n");
            }
            Some(RunFile {
                name: name.clone(),
                text,
            })
        })
        .collect()
}

/// Serve until SIGINT or SIGTERM.
pub fn serve(config: &AgentConfig) -> anyhow::Result<()> {
    ipc::quiet_logging();
    super::apply_link_realtime(
        config.rt_profile,
        &format!("agent of host `{}`", config.host),
    );
    let spec = SessionSpec {
        listen: config.listen.clone(),
        connect: Vec::new(),
        credentials: None,
        dictionary_file: config.dictionary_file.clone(),
        lease: Duration::from_millis(config.lease_ms),
    };
    let session = nbeam_link::session::open(&spec)
        .with_context(|| format!("agent of host `{}`", config.host))?;
    let alive = keys::agent_alive(&config.host);
    let _token = session
        .liveliness()
        .declare_token(alive.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring {alive}: {e}"))?;
    let runs_key = keys::agent_runs(&config.host);
    let queryable = session
        .declare_queryable(runs_key.clone())
        .wait()
        .map_err(|e| anyhow::anyhow!("answering on {runs_key}: {e}"))?;
    let node = ipc::node(format!("agent-{}", config.host))?;
    eprintln!(
        "agent of host `{}`: listening on {}, runs in {}, roles {}",
        config.host,
        config.listen.join(", "),
        config.runs.display(),
        config.roles.keys().cloned().collect::<Vec<_>>().join(", ")
    );
    let busy: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let quit = Arc::new(AtomicBool::new(false));
    let mut worker: Option<std::thread::JoinHandle<()>> = None;
    while node.wait(Duration::from_millis(20)).is_ok() {
        while let Ok(Some(query)) = queryable.try_recv() {
            if let Some(job) = answer(config, &session, &busy, &quit, query) {
                worker = Some(job);
            }
        }
    }
    eprintln!("agent of host `{}`: stopping", config.host);
    quit.store(true, Ordering::Relaxed);
    if let Some(w) = worker {
        let _ = w.join();
    }
    Ok(())
}

/// Answer one request; start its run if it is admitted.
fn answer(
    config: &AgentConfig,
    session: &Session,
    busy: &Arc<Mutex<Option<String>>>,
    quit: &Arc<AtomicBool>,
    query: Query,
) -> Option<std::thread::JoinHandle<()>> {
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let decided = proto::parse::<RunRequest>(&bytes).and_then(|req| {
        let mut slot = busy.lock().unwrap_or_else(|p| p.into_inner());
        let scenario = admit(config, slot.as_deref(), &req)?;
        *slot = Some(req.run.clone());
        Ok((req, scenario))
    });
    let reply = match &decided {
        Ok(_) => Answer::Accepted,
        Err(reason) => Answer::Refused {
            reason: reason.clone(),
        },
    };
    if let Answer::Refused { reason } = &reply {
        eprintln!(
            "agent of host `{}`: refused a request: {reason}",
            config.host
        );
    }
    let _ = query
        .reply(query.key_expr().clone(), proto::to_bytes(&reply))
        .wait();
    let (req, scenario) = decided.ok()?;
    eprintln!(
        "agent of host `{}`: run {} from `{}`",
        config.host, req.run, req.leader
    );
    let job = Job {
        config: config.clone(),
        session: session.clone(),
        req,
        scenario,
        quit: quit.clone(),
    };
    let busy = busy.clone();
    std::thread::Builder::new()
        .name("agent-run".into())
        .spawn(move || {
            // Free the agent for the next run however this one ends, a
            // panic included.
            let _free = Free(busy);
            let event = job.run();
            job.publish(&event);
            pipeline::clean_dead_nodes();
        })
        .ok()
}

/// Clears the agent's busy slot when dropped.
struct Free(Arc<Mutex<Option<String>>>);

impl Drop for Free {
    fn drop(&mut self) {
        *self.0.lock().unwrap_or_else(|p| p.into_inner()) = None;
    }
}

/// One accepted run.
struct Job {
    config: AgentConfig,
    session: Session,
    req: RunRequest,
    scenario: Scenario,
    quit: Arc<AtomicBool>,
}

/// Why the rig's plant was stopped early, if it was.
#[derive(Debug, Clone, PartialEq)]
enum Cut {
    LeaderLost,
    AgentStopping,
}

impl Job {
    fn publish(&self, event: &AgentEvent) {
        let key = keys::agent_events(&self.req.run);
        let _ = self.session.put(key, proto::to_bytes(event)).wait();
    }

    fn run_dir(&self) -> PathBuf {
        self.config.runs.join(&self.req.run)
    }

    fn run(&self) -> AgentEvent {
        let dir = self.run_dir();
        match self.run_in(&dir) {
            Ok(event) => event,
            Err(e) => AgentEvent::Failed {
                reason: format!("host `{}`: {e:#}", self.config.host),
                files: run_files(&dir, &self.config.host),
            },
        }
    }

    fn run_in(&self, dir: &Path) -> anyhow::Result<AgentEvent> {
        let host = &self.config.host;
        std::fs::create_dir_all(&self.config.runs)
            .with_context(|| format!("creating {} (runs)", self.config.runs.display()))?;
        // A run's directory is new: a name already used is refused.
        std::fs::create_dir(dir).with_context(|| format!("creating {}", dir.display()))?;
        let leader = self.leader_watch()?;
        let node = ipc::node(format!("agent-run-{host}"))?;
        let mut scenario = self.scenario.clone();
        let own = self.config.role(Role::Plant).cloned().unwrap_or_default();
        let plant = scenario
            .processes
            .plant
            .get_or_insert_with(Default::default);
        plant.command = own.command.clone();
        let scenario_path = dir.join("scenario.toml");
        std::fs::write(&scenario_path, scenario.to_toml_string())
            .with_context(|| format!("writing {}", scenario_path.display()))?;
        let prefix = run_dir::unique_prefix(&scenario.name);
        let argv = launch::command_line(&rig_view(&scenario), Role::Plant)?;
        let startup = Duration::try_from_secs_f64(scenario.pipeline.startup_timeout)
            .unwrap_or(super::ANSWER_TIMEOUT)
            .min(MAX_STARTUP);
        let mut processes = vec![launch::spawn_argv(
            argv,
            &scenario,
            Role::Plant,
            &scenario_path,
            &prefix,
            dir,
            0,
            true,
        )?];
        if let Err(e) = pipeline::compat::check_plant(&prefix, &mut processes[0], startup) {
            pipeline::watch::kill_all(&mut processes);
            return Err(e.into());
        }
        let spec = BridgeSpec {
            side: Side::Rig,
            host: host.clone(),
            run: self.req.run.clone(),
            prefix: prefix.clone(),
            delivery: ipc::Delivery::for_mode(ClockMode::Realtime),
            emulation: scenario.hosts.get(host).and_then(|h| h.emulate),
        };
        let bridge = match Bridge::start(&self.session, spec) {
            Ok(b) => b,
            Err(e) => {
                pipeline::watch::kill_all(&mut processes);
                return Err(e.into());
            }
        };
        let ports = handshake::Ports {
            prefix: &prefix,
            delivery: ipc::Delivery::for_mode(ClockMode::Realtime),
            logger_listens: true,
            expect: &handshake::RIG,
        };
        let gone = || self.quit.load(Ordering::Relaxed) || leader.gone();
        if let Err(e) = handshake::wait_connected(&node, &ports, &mut processes, startup, &gone) {
            pipeline::watch::kill_all(&mut processes);
            let _ = bridge.stop();
            return Err(e.into());
        }
        self.publish(&AgentEvent::Ready);
        let cut = self.watch(&node, &prefix, &mut processes[0], &leader);
        let status = processes[0].child.wait().ok();
        let mut report = bridge.stop();
        report.failure = match cut {
            Some(Cut::LeaderLost) => Some(format!(
                "the leader `{}` was lost; the plant was stopped",
                self.req.leader
            )),
            Some(Cut::AgentStopping) => Some("the agent was stopped".into()),
            None => report.failure,
        };
        nbeam_link::report::write(dir, &report);
        let how = status.map_or_else(|| "unknown".to_string(), |s| s.to_string());
        Ok(AgentEvent::Finished {
            code: status.and_then(|s| s.code()),
            how: format!("the plant on host `{host}` ended: {how}"),
            files: run_files(dir, host),
        })
    }

    fn leader_watch(&self) -> anyhow::Result<LeaderWatch> {
        let key = keys::leader_alive(&self.req.run);
        let subscriber = self
            .session
            .liveliness()
            .declare_subscriber(key.clone())
            .history(true)
            .wait()
            .map_err(|e| anyhow::anyhow!("watching {key}: {e}"))?;
        Ok(LeaderWatch {
            subscriber,
            seen: std::cell::Cell::new(false),
            gone: std::cell::Cell::new(false),
            since: Instant::now(),
        })
    }

    /// Follow the plant until it exits; stop it if the leader goes or the
    /// agent is stopped.
    fn watch(
        &self,
        node: &iceoryx2::node::Node<ipc::Ipc>,
        prefix: &str,
        plant: &mut launch::Process,
        leader: &LeaderWatch,
    ) -> Option<Cut> {
        let mut cut = None;
        let mut stop_sent: Option<Instant> = None;
        loop {
            if let Ok(Some(_)) = plant.child.try_wait() {
                return cut;
            }
            if cut.is_none() {
                if leader.gone() {
                    cut = Some(Cut::LeaderLost);
                } else if self.quit.load(Ordering::Relaxed) {
                    cut = Some(Cut::AgentStopping);
                }
                if let Some(c) = &cut {
                    eprintln!(
                        "agent of host `{}`: {c:?} in run {}: stopping the plant",
                        self.config.host, self.req.run
                    );
                    stop_plant(node, prefix);
                    stop_sent = Some(Instant::now());
                }
            }
            if let Some(t) = stop_sent {
                let pgid = plant.child.id() as libc::pid_t;
                let sig = if t.elapsed() >= 2 * STOP_GRACE {
                    Some(libc::SIGKILL)
                } else if t.elapsed() >= STOP_GRACE {
                    Some(libc::SIGTERM)
                } else {
                    None
                };
                if let Some(sig) = sig {
                    // SAFETY: kill(2) of the plant's own process group.
                    unsafe {
                        libc::killpg(pgid, sig);
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// The scenario as the rig's launcher sees it: one host, so the plant's
/// own command line (the agent's) is what runs.
fn rig_view(scenario: &Scenario) -> Scenario {
    let mut s = scenario.clone();
    s.hosts.clear();
    s.pipeline.host = None;
    if let Some(p) = s.processes.plant.as_mut() {
        p.host = None;
    }
    s
}

fn stop_plant(node: &iceoryx2::node::Node<ipc::Ipc>, prefix: &str) {
    if let Ok((_, service)) = ipc::open_event(node, prefix, topic::CONTROL) {
        if let Ok(n) = service.notifier_builder().create() {
            let _ = n.notify_with_custom_event_id(iceoryx2::prelude::EventId::new(control::STOP));
        }
    }
}

/// The leader's liveliness token, as the agent sees it.
struct LeaderWatch {
    subscriber:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    seen: std::cell::Cell<bool>,
    gone: std::cell::Cell<bool>,
    since: Instant,
}

impl LeaderWatch {
    /// The leader's token went away (or never came within the answer
    /// timeout).
    fn gone(&self) -> bool {
        while let Ok(Some(s)) = self.subscriber.try_recv() {
            match s.kind() {
                SampleKind::Put => self.seen.set(true),
                SampleKind::Delete => self.gone.set(true),
            }
        }
        let never = !self.seen.get() && self.since.elapsed() > super::ANSWER_TIMEOUT;
        self.gone.get() || never
    }
}
