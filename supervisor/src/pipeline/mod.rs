//! The pipeline: four processes launched, connected, watched and stopped.
//!
//! `launch` spawns the roles (each in its own process group, so a terminal's
//! Ctrl-C reaches only the supervisor), `handshake` waits until every port of
//! every role is connected, then the plant is told to start; `watch` follows
//! the children until the run ends or one fails, and `finish` gathers the
//! reports the processes leave in the run directory.

pub mod compat;
mod decide;
pub mod handshake;
pub mod launch;
pub mod run_dir;
pub mod run_info;
pub mod summary;
pub mod watch;

pub use launch::{Role, ROLES};
pub use summary::PipelineOutcome;

use std::path::PathBuf;

use nbeam_shared::config::{ClockMode, WaitStrategy};
use nbeam_shared::exit::Exit;

/// What the user asked `supervisor run` for.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub mode: Option<ClockMode>,
    pub duration: Option<f64>,
    /// Parent of the run directories.
    pub out: PathBuf,
    /// Show a progress bar (on a terminal).
    pub progress: bool,
    /// Stream the run live on this `host:port` (`--live`), overriding
    /// `pipeline.live.listen`.
    pub live: Option<String>,
}

use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::prelude::*;

use nbeam_shared::ipc;
use nbeam_shared::samples::RunInfo;
use nbeam_shared::Scenario;

/// The scenario the processes read: overrides applied and `[model.beam]`
/// replaced by the coefficients it gives.
pub fn resolve(scenario: &Scenario, options: &RunOptions) -> Scenario {
    let mut s = scenario.clone();
    if let Some(mode) = options.mode {
        s.pipeline.mode = mode;
    }
    if let Some(d) = options.duration {
        s.timing.duration = d;
    }
    if let Some(listen) = &options.live {
        let live = s.pipeline.live.get_or_insert_with(Default::default);
        live.listen.clone_from(listen);
    }
    if s.model.beam.is_some() {
        let c = crate::coefficients(&s);
        s.model = nbeam_shared::config::ModelConfig {
            k1: Some(c.k1),
            k2: Some(c.k2),
            g: Some(c.g),
            beam: None,
        };
    }
    s
}

/// Remove the resources of dead nodes (of any earlier run); returns how many.
pub fn clean_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// The scenario with the command line's overrides, validated again (an
/// override can break a rule the file kept).
fn resolve_valid(scenario: &Scenario, options: &RunOptions) -> anyhow::Result<Scenario> {
    let resolved = resolve(scenario, options);
    let problems = resolved.validate();
    if !problems.is_empty() {
        return Err(nbeam_shared::ConfigError::Invalid {
            origin: "command-line overrides".to_string(),
            problems,
        }
        .into());
    }
    Ok(resolved)
}

/// Where one run lives: its directory, the scenario copy the processes
/// read, and its service prefix.
struct RunPlace {
    run_dir: PathBuf,
    scenario_path: PathBuf,
    prefix: String,
}

impl RunPlace {
    fn create(resolved: &Scenario, out: &std::path::Path, tag: &str) -> anyhow::Result<RunPlace> {
        let run_dir = run_dir::create(out, tag)?;
        let scenario_path = run_dir.join("scenario.toml");
        std::fs::write(&scenario_path, resolved.to_toml_string())
            .with_context(|| format!("writing {}", scenario_path.display()))?;
        Ok(RunPlace {
            run_dir,
            scenario_path,
            prefix: run_dir::unique_prefix(&resolved.name),
        })
    }

    fn spawn(
        &self,
        resolved: &Scenario,
        role: Role,
        restarts: u32,
    ) -> anyhow::Result<launch::Process> {
        launch::spawn(
            resolved,
            role,
            &self.scenario_path,
            &self.prefix,
            &self.run_dir,
            restarts,
        )
    }

    /// Stop what was started and say in which run directory it failed.
    fn abandon<E>(&self, processes: &mut [launch::Process], e: E, what: &str) -> anyhow::Error
    where
        E: Into<anyhow::Error>,
    {
        watch::kill_all(processes);
        clean_dead_nodes();
        e.into()
            .context(format!("{what} (run directory {})", self.run_dir.display()))
    }
}

/// Start every role, the plant first: it creates its services with its own
/// layouts, which are checked before anything else opens them.
fn start_all(
    resolved: &Scenario,
    place: &RunPlace,
    startup: Duration,
) -> anyhow::Result<Vec<launch::Process>> {
    let mut processes = Vec::new();
    for role in ROLES {
        match place.spawn(resolved, role, 0) {
            Ok(p) => processes.push(p),
            Err(e) => {
                watch::kill_all(&mut processes);
                return Err(e);
            }
        }
        if role == Role::Plant {
            let plant = processes.last_mut().expect("just pushed");
            if let Err(e) = compat::check_plant(&place.prefix, plant, startup) {
                return Err(place.abandon(&mut processes, e, "checking the plant's sample types"));
            }
        }
    }
    Ok(processes)
}

/// Run the scenario as a pipeline of processes.
pub fn run(scenario: &Scenario, options: &RunOptions) -> anyhow::Result<PipelineOutcome> {
    let resolved = resolve_valid(scenario, options)?;
    ipc::quiet_logging();
    let cleaned_before = clean_dead_nodes();
    let place = RunPlace::create(&resolved, &options.out, &resolved.name)?;
    let node = ipc::node("supervisor")?;
    let started = Instant::now();
    let startup = Duration::from_secs_f64(resolved.pipeline.startup_timeout);
    let mut processes = start_all(&resolved, &place, startup)?;
    let ports = handshake::Ports {
        prefix: &place.prefix,
        delivery: ipc::Delivery::for_mode(resolved.pipeline.mode),
        logger_listens: resolved.settings(Role::Logger).wait.strategy != WaitStrategy::Poll,
        expect: &handshake::EXPECT,
    };
    let info = RunInfo::of(&resolved, resolved.simulated_plant());
    let run_info = match run_info::RunInfoBoard::publish(&node, &place.prefix, info) {
        Ok(board) => board,
        Err(e) => return Err(place.abandon(&mut processes, e, "publishing the run's information")),
    };
    let interrupted = || node.wait(Duration::ZERO).is_err();
    if let Err(e) = handshake::handshake(&node, &ports, &mut processes, startup, &interrupted) {
        return Err(place.abandon(&mut processes, e, "starting the pipeline"));
    }
    let rule = |role: Role| resolved.settings(role).restart;
    let mut respawn = |role: Role, restarts: u32| place.spawn(&resolved, role, restarts);
    let restarter = watch::Restarter {
        rule: &rule,
        spawn: &mut respawn,
    };
    let steps = resolved.timing.steps();
    let (ending, exits, restarts) = watch::watch(
        &node,
        &place.prefix,
        &run_info,
        &mut processes,
        steps,
        options.progress,
        restarter,
    )?;
    let facts = summary::RunFacts {
        run_dir: &place.run_dir,
        prefix: &place.prefix,
        wall_s: started.elapsed().as_secs_f64(),
        cleaned_nodes: cleaned_before + clean_dead_nodes(),
    };
    let watched = summary::Watched {
        ending: &ending,
        exits: &exits,
        restarts: &restarts,
    };
    let outcome = summary::build(&resolved, facts, watched);
    let path = place.run_dir.join(nbeam_report::summary::FILE_NAME);
    let text = outcome
        .summary
        .to_json_pretty()
        .context("serialising the summary")?;
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(outcome)
}

impl PipelineOutcome {
    /// The exit status of `supervisor run`.
    pub fn exit_code(&self) -> Exit {
        match &self.ending {
            watch::Ending::Interrupted => Exit::Interrupted,
            watch::Ending::ProcessFailed { .. } => Exit::ProcessFailed,
            watch::Ending::Completed if !self.all_clean => Exit::ProcessFailed,
            watch::Ending::Completed if self.samples_lost > 0 => Exit::SamplesLost,
            watch::Ending::Completed => Exit::Success,
        }
    }
}

/// The exit status for a run or check that could not finish: a bad
/// configuration, a process that failed before the pipeline started (it
/// exited before opening its services, or during the handshake), or any
/// other failure.
pub fn exit_status(err: &anyhow::Error) -> Exit {
    for cause in err.chain() {
        if cause.is::<nbeam_shared::ConfigError>() {
            return Exit::Config;
        }
        let exited = matches!(
            cause.downcast_ref(),
            Some(handshake::HandshakeError::Exited { .. })
        ) || matches!(
            cause.downcast_ref(),
            Some(compat::CompatError::Exited { .. })
        );
        if exited {
            return Exit::ProcessFailed;
        }
    }
    Exit::Failure
}

/// `supervisor check`: validate the scenario, start only the plant, check its
/// sample types against the ABI, stop it. Returns a line per check passed.
pub fn check(scenario: &Scenario, options: &RunOptions) -> anyhow::Result<Vec<String>> {
    let resolved = resolve_valid(scenario, options)?;
    ipc::quiet_logging();
    let mut passed = vec![format!("scenario {} is valid", resolved.name)];
    let place = RunPlace::create(&resolved, &options.out, &format!("{}-check", resolved.name))?;
    let startup = Duration::from_secs_f64(resolved.pipeline.startup_timeout);
    let mut plant = vec![place.spawn(&resolved, Role::Plant, 0)?];
    if let Err(e) = compat::check_plant(&place.prefix, &mut plant[0], startup) {
        return Err(place.abandon(&mut plant, e, "checking the plant's sample types"));
    }
    watch::kill_all(&mut plant);
    clean_dead_nodes();
    passed.push(format!(
        "the plant ({}) offers nbeam::Measurement and nbeam::Command with the ABI's layouts",
        plant[0].program
    ));
    Ok(passed)
}
