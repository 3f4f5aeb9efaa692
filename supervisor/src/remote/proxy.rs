//! The plant's place on the leader's host when the plant runs on a rig:
//! asks the rig's agent to run it, bridges its topics, and ends with its
//! status, or fails naming the host when the agent is lost.

use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use nbeam_link::bridge::{Bridge, BridgeSpec, Side};
use nbeam_link::proto::{self, AgentEvent, Answer, RunFile, RunRequest};
use nbeam_link::session::{SessionSpec, DEFAULT_LEASE};
use nbeam_link::{keys, LinkReport};
use nbeam_shared::config::{ClockMode, HostConfig};
use nbeam_shared::exit::Exit;
use nbeam_shared::ipc;
use nbeam_shared::node::{load_scenario, NodeArgs};
use nbeam_shared::{Role, Scenario};

/// After SIGTERM, how long the proxy waits for the rig's last report.
const LAST_WORD: Duration = Duration::from_millis(1500);

/// What ended the wait for the agent.
enum Heard {
    Event(AgentEvent),
    AgentLost,
    Terminated,
    TimedOut,
}

struct Link {
    session: Session,
    rig: String,
    leader: String,
    run: String,
    events: Subscriber<FifoChannelHandler<Sample>>,
    agent: Subscriber<FifoChannelHandler<Sample>>,
    agent_seen: bool,
    opened: Instant,
    /// SIGTERM or SIGINT reached this process (the node reports it once).
    terminated: bool,
}

impl Link {
    /// Wait for the agent's next event until `deadline`, watching its
    /// liveliness and this process's termination.
    fn hear(&mut self, node: &iceoryx2::node::Node<ipc::Ipc>, deadline: Instant) -> Heard {
        loop {
            while let Ok(Some(s)) = self.agent.try_recv() {
                match s.kind() {
                    SampleKind::Put => self.agent_seen = true,
                    SampleKind::Delete => return Heard::AgentLost,
                }
            }
            if !self.agent_seen && self.opened.elapsed() > super::ANSWER_TIMEOUT {
                return Heard::AgentLost;
            }
            if let Ok(Some(s)) = self.events.try_recv() {
                match proto::parse::<AgentEvent>(&s.payload().to_bytes()) {
                    Ok(e) => return Heard::Event(e),
                    Err(why) => eprintln!("plant: ignored a message on the link: {why}"),
                }
            }
            if Instant::now() >= deadline {
                return Heard::TimedOut;
            }
            if self.terminated {
                std::thread::sleep(Duration::from_millis(2));
            } else if node.wait(Duration::from_millis(2)).is_err() {
                self.terminated = true;
                return Heard::Terminated;
            }
        }
    }
}

fn spec_of(host: &HostConfig) -> SessionSpec {
    SessionSpec {
        listen: host.listen.clone(),
        connect: host.connect.clone(),
        credentials: host.user.clone().zip(host.password_file.clone()),
        dictionary_file: None,
        lease: DEFAULT_LEASE,
    }
}

fn open(scenario: &Scenario, args: &NodeArgs) -> anyhow::Result<(Link, HostConfig)> {
    let placement = scenario
        .placement()
        .ok_or_else(|| anyhow!("the scenario places no process on another host"))?;
    let rig = placement
        .remote_plant
        .ok_or_else(|| anyhow!("the scenario keeps the plant on the leader's host"))?
        .to_string();
    let leader = placement.leader.to_string();
    let host = scenario.hosts[&leader].clone();
    let session = nbeam_link::session::open(&spec_of(&host))
        .with_context(|| format!("the leader's link (hosts.{leader})"))?;
    let run = super::run_name(&args.prefix);
    let z = |what: &str, key: &str, e: zenoh::Error| anyhow!("{what} {key}: {e}");
    let key = keys::leader_alive(&run);
    let token = session
        .liveliness()
        .declare_token(key.clone())
        .wait()
        .map_err(|e| z("declaring", &key, e))?;
    // The token lives as long as the session: this process.
    std::mem::forget(token);
    let key = keys::agent_events(&run);
    let events = session
        .declare_subscriber(key.clone())
        .wait()
        .map_err(|e| z("subscribing to", &key, e))?;
    let key = keys::agent_alive(&rig);
    let agent = session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .wait()
        .map_err(|e| z("watching", &key, e))?;
    let link = Link {
        session,
        rig,
        leader,
        run,
        events,
        agent,
        agent_seen: false,
        opened: Instant::now(),
        terminated: false,
    };
    Ok((link, host))
}

/// Ask the agent; its refusal or silence is the error.
fn request(link: &Link, host: &HostConfig, scenario: &Scenario) -> anyhow::Result<()> {
    let req = RunRequest {
        run: link.run.clone(),
        host: link.rig.clone(),
        leader: link.leader.clone(),
        scenario: scenario.to_toml_string(),
    };
    let key = keys::agent_runs(&link.rig);
    let replies = link
        .session
        .get(key.clone())
        .payload(proto::to_bytes(&req))
        .timeout(super::ANSWER_TIMEOUT)
        .wait()
        .map_err(|e| anyhow!("asking {key}: {e}"))?;
    let Ok(reply) = replies.recv() else {
        bail!(
            "host `{}`: no agent answered at {} within {:.0} s: start `supervisor agent --config FILE` \
             there, listening on that endpoint (and give hosts.{}.user and password_file if it \
             asks for credentials)",
            link.rig,
            host.connect.join(", "),
            super::ANSWER_TIMEOUT.as_secs_f64(),
            link.leader
        );
    };
    let sample = reply.result().map_err(|e| {
        anyhow!(
            "host `{}`: the agent answered with an error: {e:?}",
            link.rig
        )
    })?;
    match proto::parse::<Answer>(&sample.payload().to_bytes()) {
        Ok(Answer::Accepted) => Ok(()),
        Ok(Answer::Refused { reason }) => bail!("host `{}` refused the run: {reason}", link.rig),
        Err(why) => bail!("host `{}` answered something else: {why}", link.rig),
    }
}

/// Bring the rig's files home: into `<run_dir>/<rig>/`, and the plant's and
/// the rig link's reports also beside the others, where the summary reads
/// them.
fn bring_home(run_dir: &Path, rig: &str, files: &[RunFile]) {
    let dir = run_dir.join(rig);
    let _ = std::fs::create_dir_all(&dir);
    let plant_report = nbeam_shared::node::report_path(run_dir, Role::Plant);
    for f in files {
        // Only a bare file name: nothing from the link picks a path.
        if f.name.contains('/') || f.name.starts_with('.') {
            continue;
        }
        let _ = std::fs::write(dir.join(&f.name), &f.text);
        let top = run_dir.join(&f.name);
        if top == plant_report || f.name == LinkReport::file_name(rig) {
            let _ = std::fs::write(top, &f.text);
        }
    }
}

/// The exit status the rig's plant ended with.
fn exit_code(code: Option<i32>) -> ExitCode {
    match code {
        Some(c) => ExitCode::from(c.clamp(0, 255) as u8),
        None => Exit::ProcessFailed.into(),
    }
}

/// Run the proxy for `role` (the plant).
pub fn run(role: Role, args: &NodeArgs) -> anyhow::Result<ExitCode> {
    if role != Role::Plant {
        bail!("only the plant runs on another host");
    }
    ipc::quiet_logging();
    let scenario = load_scenario(args)?;
    if scenario.pipeline.mode == ClockMode::Realtime {
        super::apply_link_realtime(scenario.pipeline.rt_profile, "plant (the link to the rig)");
    }
    let node = ipc::node("link-leader")?;
    let (mut link, host) = open(&scenario, args)?;
    request(&link, &host, &scenario)?;
    let startup = Duration::from_secs_f64(scenario.pipeline.startup_timeout);
    let ready_by = Instant::now() + startup;
    match link.hear(&node, ready_by) {
        Heard::Event(AgentEvent::Ready) => {}
        Heard::Event(AgentEvent::Failed { reason, files }) => {
            bring_home(&args.run_dir, &link.rig, &files);
            bail!("{reason}");
        }
        Heard::Event(AgentEvent::Finished { how, .. }) => bail!("before it was ready, {how}"),
        Heard::AgentLost => bail!("host `{}`: the agent was lost during start-up", link.rig),
        Heard::Terminated => bail!("stopped during start-up"),
        Heard::TimedOut => bail!(
            "host `{}`: the rig was not ready within {:.1} s (pipeline.startup_timeout)",
            link.rig,
            startup.as_secs_f64()
        ),
    }
    let spec = BridgeSpec {
        side: Side::Leader,
        host: link.leader.clone(),
        run: link.run.clone(),
        prefix: args.prefix.clone(),
        delivery: ipc::Delivery::for_mode(ClockMode::Realtime),
        emulation: host.emulate,
    };
    let bridge = Bridge::start(&link.session, spec)?;
    let forever = Instant::now() + Duration::from_secs(365 * 86_400);
    let mut heard = link.hear(&node, forever);
    if matches!(heard, Heard::Terminated) {
        // The supervisor ends the run: the rig's plant stops once the
        // leader's token goes with this process; wait for its last word.
        heard = link.hear(&node, Instant::now() + LAST_WORD);
    }
    let mut report = bridge.stop();
    let outcome = match heard {
        Heard::Event(AgentEvent::Finished { code, how, files }) => {
            bring_home(&args.run_dir, &link.rig, &files);
            eprintln!("plant: {how}");
            Ok(exit_code(code))
        }
        Heard::Event(AgentEvent::Failed { reason, files }) => {
            bring_home(&args.run_dir, &link.rig, &files);
            Err(anyhow!("{reason}"))
        }
        Heard::Event(AgentEvent::Ready) => Err(anyhow!("host `{}`: ready twice", link.rig)),
        Heard::AgentLost => Err(anyhow!(
            "host `{}`: the agent was lost mid-run (its liveliness token went; its plant dies with it)",
            link.rig
        )),
        Heard::Terminated | Heard::TimedOut => Err(anyhow!(
            "host `{}`: stopped before the rig's last report came",
            link.rig
        )),
    };
    if let Err(e) = &outcome {
        report.failure = Some(e.to_string());
    }
    nbeam_link::report::write(&args.run_dir, &report);
    outcome
}
