//! `plant`: the simulated beam and the pipeline's clock, normally started by the supervisor.

use clap::Parser;
use nbeam_shared::node::{exit_with, NodeCli};

fn main() -> std::process::ExitCode {
    let cli = NodeCli::parse();
    exit_with(
        nbeam_plant::process::ROLE,
        nbeam_plant::process::run(&cli.args),
    )
}
