//! Spawning the roles and the start-up handshake.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;

use nbeam_shared::ipc::{self, topic, Ipc};
use nbeam_shared::samples::{Command as CommandSample, Estimate, Measurement, PlantTruth};
pub use nbeam_shared::Role;
use nbeam_shared::Scenario;

/// Start order: the plant first, so that the services it publishes and
/// subscribes to carry its own layouts and can be checked before anything
/// else opens them; it waits for the start request, so nothing is lost.
pub const ROLES: [Role; 4] = [Role::Plant, Role::Logger, Role::Controller, Role::Estimator];

/// A spawned role.
pub struct Process {
    pub role: Role,
    pub child: Child,
    pub log: PathBuf,
    pub program: String,
}

/// The command line of a role: from `[processes.<role>]`, or this very
/// executable's hidden `node <role>` subcommand.
pub fn command_line(scenario: &Scenario, role: Role) -> anyhow::Result<Vec<String>> {
    match scenario.settings(role).command {
        Some(command) => Ok(command),
        None => {
            let exe = std::env::current_exe().context("locating the supervisor executable")?;
            Ok(vec![
                exe.display().to_string(),
                "node".to_string(),
                role.as_str().to_string(),
            ])
        }
    }
}

/// Spawn one role with the node arguments appended; its stdout and stderr go
/// to `<run_dir>/<role>.log`.
pub fn spawn(
    scenario: &Scenario,
    role: Role,
    scenario_path: &Path,
    prefix: &str,
    run_dir: &Path,
) -> anyhow::Result<Process> {
    let argv = command_line(scenario, role)?;
    let log = run_dir.join(format!("{}.log", role.as_str()));
    let out = File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let err = out
        .try_clone()
        .with_context(|| format!("opening {}", log.display()))?;
    let mut cmd = Command::new(&argv[0]);
    cmd.args(&argv[1..])
        .arg("--scenario")
        .arg(scenario_path)
        .arg("--prefix")
        .arg(prefix)
        .arg("--run-dir")
        .arg(run_dir)
        .env("NBEAM_PREFIX", prefix)
        .env("NBEAM_TS", format!("{:?}", scenario.timing.ts))
        .env("NBEAM_RUN_DIR", run_dir)
        .env("NBEAM_SCENARIO", scenario_path)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .process_group(0);
    let child = cmd.spawn().with_context(|| {
        format!(
            "starting the {} process `{}` (processes.{}.command)",
            role.as_str(),
            argv[0],
            role.as_str()
        )
    })?;
    Ok(Process {
        role,
        child,
        log,
        program: argv[0].clone(),
    })
}

/// Port counts the handshake waits for on one service.
struct Expect {
    topic: &'static str,
    publishers: usize,
    subscribers: usize,
    listeners: usize,
}

/// The ports every role opens: the plant publishes measurement and truth and
/// subscribes to command; the estimator turns measurement into estimate; the
/// controller estimate into command; the logger subscribes to all four, and
/// listens to them unless it polls (the counts below include its listeners).
const EXPECT: [Expect; 4] = [
    Expect {
        topic: topic::MEASUREMENT,
        publishers: 1,
        subscribers: 2,
        listeners: 2,
    },
    Expect {
        topic: topic::TRUTH,
        publishers: 0,
        subscribers: 1,
        listeners: 1,
    },
    Expect {
        topic: topic::ESTIMATE,
        publishers: 1,
        subscribers: 2,
        listeners: 2,
    },
    Expect {
        topic: topic::COMMAND,
        publishers: 1,
        subscribers: 2,
        listeners: 2,
    },
];

/// Why the handshake did not complete.
#[derive(Debug, thiserror::Error)]
pub enum HandshakeError {
    #[error("the {role} process exited during start-up ({status}); see {log}")]
    Exited {
        role: Role,
        status: String,
        log: String,
    },
    #[error(
        "not every process connected within {timeout:.1} s (pipeline.startup_timeout): {missing}"
    )]
    Timeout { timeout: f64, missing: String },
    #[error("{0}")]
    Ipc(#[from] ipc::IpcError),
    #[error("interrupted during start-up")]
    Interrupted,
}

/// The run's services, as the handshake looks for them.
pub struct Ports<'a> {
    pub prefix: &'a str,
    pub delivery: ipc::Delivery,
    /// The logger waits on events (`event`) rather than polling.
    pub logger_listens: bool,
}

/// Wait until every role's ports are connected, then tell the plant to start.
pub fn handshake(
    node: &iceoryx2::node::Node<Ipc>,
    ports: &Ports,
    processes: &mut [Process],
    timeout: Duration,
    interrupted: &dyn Fn() -> bool,
) -> Result<(), HandshakeError> {
    let (prefix, delivery) = (ports.prefix, ports.delivery);
    let polling_logger = usize::from(!ports.logger_listens);
    let measurement = ipc::open_topic::<Measurement>(node, prefix, topic::MEASUREMENT, delivery)?.1;
    let truth = ipc::open_topic::<PlantTruth>(node, prefix, topic::TRUTH, delivery)?.1;
    let estimate = ipc::open_topic::<Estimate>(node, prefix, topic::ESTIMATE, delivery)?.1;
    let command = ipc::open_topic::<CommandSample>(node, prefix, topic::COMMAND, delivery)?.1;
    let mut events = Vec::new();
    for e in &EXPECT {
        events.push(ipc::open_event(node, prefix, e.topic)?.1);
    }
    let (_, control) = ipc::open_event(node, prefix, topic::CONTROL)?;
    let notifier = control.notifier_builder().create().map_err(|e| {
        ipc::IpcError::new(
            &ipc::service_name_of(prefix, topic::CONTROL),
            "create notifier",
            e,
        )
    })?;

    use iceoryx2::prelude::PortFactory;
    let started = Instant::now();
    loop {
        for p in processes.iter_mut() {
            if let Ok(Some(status)) = p.child.try_wait() {
                return Err(HandshakeError::Exited {
                    role: p.role,
                    status: status.to_string(),
                    log: p.log.display().to_string(),
                });
            }
        }
        let counts = [
            (
                measurement.dynamic_config().number_of_publishers(),
                measurement.dynamic_config().number_of_subscribers(),
            ),
            (
                truth.dynamic_config().number_of_publishers(),
                truth.dynamic_config().number_of_subscribers(),
            ),
            (
                estimate.dynamic_config().number_of_publishers(),
                estimate.dynamic_config().number_of_subscribers(),
            ),
            (
                command.dynamic_config().number_of_publishers(),
                command.dynamic_config().number_of_subscribers(),
            ),
        ];
        let plant_listening = control.dynamic_config().number_of_listeners() >= 1;
        let mut missing = Vec::new();
        for ((e, (pubs, subs)), ev) in EXPECT.iter().zip(counts).zip(&events) {
            let listeners = ev.dynamic_config().number_of_listeners();
            let wanted = e.listeners - polling_logger;
            if pubs < e.publishers || subs < e.subscribers || listeners < wanted {
                missing.push(format!(
                    "{}: {pubs}/{} publishers, {subs}/{} subscribers, {listeners}/{} listeners",
                    ipc::service_name_of(prefix, e.topic),
                    e.publishers,
                    e.subscribers,
                    wanted
                ));
            }
        }
        if !plant_listening {
            missing.push(format!(
                "{}: the plant is not listening",
                ipc::service_name_of(prefix, topic::CONTROL)
            ));
        }
        if missing.is_empty() {
            notifier
                .notify_with_custom_event_id(iceoryx2::prelude::EventId::new(ipc::control::START))
                .map_err(|e| {
                    ipc::IpcError::new(
                        &ipc::service_name_of(prefix, topic::CONTROL),
                        "notify start",
                        e,
                    )
                })?;
            return Ok(());
        }
        if interrupted() {
            return Err(HandshakeError::Interrupted);
        }
        if started.elapsed() >= timeout {
            return Err(HandshakeError::Timeout {
                timeout: timeout.as_secs_f64(),
                missing: missing.join("; "),
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
