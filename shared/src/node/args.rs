//! A pipeline process's command line, scenario and exit status.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::exit::Exit;
use crate::role::Role;
use crate::{ConfigError, Scenario};

/// The arguments the supervisor passes to every process.
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    /// The run's resolved scenario (the copy in the run directory).
    #[arg(long)]
    pub scenario: PathBuf,
    /// The run's service prefix: services are `<prefix>/<topic>`.
    #[arg(long)]
    pub prefix: String,
    /// Where the process writes its report.
    #[arg(long)]
    pub run_dir: PathBuf,
    /// How many times the supervisor has restarted this role in this run
    /// (0 for its first start); reported in the process's health.
    #[arg(long, default_value_t = 0)]
    pub restarts: u32,
}

/// A standalone process's command line.
#[derive(Debug, clap::Parser)]
pub struct NodeCli {
    #[command(flatten)]
    pub args: NodeArgs,
}

/// Turn a process's result into its exit status, printing the error.
pub fn exit_with(role: Role, result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{role}: {e:#}");
            Exit::for_failure::<ConfigError>(&e).into()
        }
    }
}

/// Load the run's scenario; the pipeline needs stated coefficients (the
/// supervisor resolves `[model.beam]` before it writes the run's copy).
pub fn load_scenario(args: &NodeArgs) -> anyhow::Result<Scenario> {
    let scenario = Scenario::load(&args.scenario)?;
    if scenario.model.beam.is_some() {
        anyhow::bail!(
            "{}: [model.beam] must be resolved to k1, k2, g before a pipeline process reads it (the supervisor does this)",
            args.scenario.display()
        );
    }
    Ok(scenario)
}
