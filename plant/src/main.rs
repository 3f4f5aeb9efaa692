//! `plant`: the simulated beam and the pipeline's clock, normally started by the supervisor.

use clap::Parser;
use nbeam_shared::node::NodeCli;

fn main() -> std::process::ExitCode {
    let cli = NodeCli::parse();
    nbeam_actuator::exit_code(nbeam_plant::process::run(&cli.args))
}
