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
