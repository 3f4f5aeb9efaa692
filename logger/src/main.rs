//! `logger`: records a pipeline run, normally started by the supervisor.

use clap::Parser;
use nbeam_shared::node::{exit_with, NodeCli};

fn main() -> std::process::ExitCode {
    let cli = NodeCli::parse();
    exit_with(
        nbeam_logger::process::ROLE,
        nbeam_logger::process::run(&cli.args),
    )
}
