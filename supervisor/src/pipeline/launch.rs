//! Spawning the roles and the start-up handshake.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::Context;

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
/// executable's hidden `node <role>` subcommand; a plant on a rig is
/// replaced here by `remote plant`, the bridge that asks the rig's agent
/// to run it.
pub fn command_line(scenario: &Scenario, role: Role) -> anyhow::Result<Vec<String>> {
    if role == Role::Plant && scenario.spans_hosts() {
        return own_subcommand(crate::remote::PROXY_SUBCOMMAND, role);
    }
    match scenario.settings(role).command {
        Some(command) => Ok(command),
        None => own_subcommand("node", role),
    }
}

/// `<this executable> <subcommand> <role>`.
fn own_subcommand(subcommand: &str, role: Role) -> anyhow::Result<Vec<String>> {
    let exe = std::env::current_exe().context("locating the supervisor executable")?;
    Ok(vec![
        exe.display().to_string(),
        subcommand.to_string(),
        role.as_str().to_string(),
    ])
}

/// Spawn one role with the node arguments appended (`restarts`: how many
/// times this role was started again in this run, 0 the first time); its
/// stdout and stderr go to `<run_dir>/<role>.log`.
pub fn spawn(
    scenario: &Scenario,
    role: Role,
    scenario_path: &Path,
    prefix: &str,
    run_dir: &Path,
    restarts: u32,
) -> anyhow::Result<Process> {
    let argv = command_line(scenario, role)?;
    // The plant's bridge to a rig dies with this supervisor, and with it
    // the leader's token the rig's agent watches.
    let tied = role == Role::Plant && scenario.spans_hosts();
    spawn_argv(
        argv,
        scenario,
        role,
        scenario_path,
        prefix,
        run_dir,
        restarts,
        tied,
    )
}

/// [`spawn`] with the command line given, for a rig's agent: the process
/// gets SIGTERM if the thread that started it dies (the agent killed), so
/// no role outlives the agent that answers for it.
#[allow(clippy::too_many_arguments)]
pub fn spawn_argv(
    argv: Vec<String>,
    scenario: &Scenario,
    role: Role,
    scenario_path: &Path,
    prefix: &str,
    run_dir: &Path,
    restarts: u32,
    tied_to_parent: bool,
) -> anyhow::Result<Process> {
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
        .arg("--restarts")
        .arg(restarts.to_string())
        .env("NBEAM_PREFIX", prefix)
        .env("NBEAM_TS", format!("{:?}", scenario.timing.ts))
        .env("NBEAM_RUN_DIR", run_dir)
        .env("NBEAM_SCENARIO", scenario_path)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .process_group(0);
    if tied_to_parent {
        // SAFETY: getpid has no preconditions.
        let parent = unsafe { libc::getpid() };
        // SAFETY: prctl, getppid and _exit are async-signal-safe and touch
        // only the child being set up.
        unsafe {
            cmd.pre_exec(move || {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                // The parent died before the request: nobody answers for us.
                if libc::getppid() != parent {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
    }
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
