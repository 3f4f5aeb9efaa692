//! `estimator`: the estimation stage of the pipeline, normally started by the supervisor.

use clap::Parser;
use nbeam_shared::node::{exit_with, NodeCli};

fn main() -> std::process::ExitCode {
    let cli = NodeCli::parse();
    exit_with(
        nbeam_estimator::process::ROLE,
        nbeam_estimator::process::run(&cli.args),
    )
}
