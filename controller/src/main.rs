//! `controller`: the control stage of the pipeline, normally started by the supervisor.

use clap::Parser;
use nbeam_shared::node::{exit_with, NodeCli};

fn main() -> std::process::ExitCode {
    let cli = NodeCli::parse();
    exit_with(
        nbeam_controller::process::ROLE,
        nbeam_controller::process::run(&cli.args),
    )
}
