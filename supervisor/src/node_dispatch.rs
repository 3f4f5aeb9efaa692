//! Running one pipeline role from any executable that launches pipelines.
//!
//! The supervisor starts the roles as `<its own executable> node <role> ...`,
//! so every binary that calls [`crate::pipeline::run`] (the supervisor, the
//! tuner, the benchmarks) must answer that subcommand first thing in `main`.

use std::process::ExitCode;

use clap::Parser;

use nbeam_shared::exit::Exit;
use nbeam_shared::node::{exit_with, NodeArgs};
use nbeam_shared::Role;

/// `node <role> --scenario .. --prefix .. --run-dir ..`: the hidden
/// subcommand by which a launcher starts one pipeline process.
#[derive(Debug, Clone, Parser)]
#[command(name = "node")]
pub struct NodeCommand {
    #[arg(value_enum)]
    pub role: Role,
    #[command(flatten)]
    pub args: NodeArgs,
}

impl NodeCommand {
    /// Run the role and return its exit status.
    pub fn run(&self) -> ExitCode {
        run_role(self.role, &self.args)
    }
}

/// Run `role` as a pipeline process and return its exit status.
pub fn run_role(role: Role, args: &NodeArgs) -> ExitCode {
    let result = match role {
        Role::Plant => nbeam_plant::process::run(args),
        Role::Estimator => nbeam_estimator::process::run(args),
        Role::Controller => nbeam_controller::process::run(args),
        Role::Logger => nbeam_logger::process::run(args),
    };
    exit_with(role, result)
}

/// If this process was started as `<exe> node <role> ...`, run the role and
/// return its exit status; otherwise `None`.
pub fn dispatch_from_env() -> Option<ExitCode> {
    let mut argv = std::env::args_os();
    let exe = argv.next()?;
    let first = argv.next()?;
    if first == crate::remote::PROXY_SUBCOMMAND {
        return Some(run_proxy(std::iter::once(exe).chain(argv)));
    }
    if first != "node" {
        return None;
    }
    let cmd = match NodeCommand::try_parse_from(std::iter::once(exe).chain(argv)) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return Some(Exit::Config.into());
        }
    };
    Some(cmd.run())
}

/// `remote <role> --scenario .. --prefix .. --run-dir ..`: the role's place
/// on the leader's host when it runs on another (`crate::remote::proxy`).
fn run_proxy(argv: impl Iterator<Item = std::ffi::OsString>) -> ExitCode {
    let cmd = match NodeCommand::try_parse_from(argv) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return Exit::Config.into();
        }
    };
    match crate::remote::proxy::run(cmd.role, &cmd.args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{}: {e:#}", cmd.role);
            Exit::for_failure::<nbeam_shared::ConfigError>(&e).into()
        }
    }
}
