//! The controller as a process: estimate `k` in, command `k` out.

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{self, topic};
use nbeam_shared::node::{self, NodeArgs};
use nbeam_shared::samples::{Command, Estimate, FLAG_END, FLAG_INPUT_REJECTED};
use nbeam_shared::Coefficients;

use crate::Controller;

pub const ROLE: &str = "controller";

pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let coefficients = scenario
        .model
        .stated_coefficients()
        .unwrap_or(Coefficients::PAPER);
    let mut controller = Controller::from_scenario(&scenario, coefficients)?;
    let safe_command = scenario.pipeline.safe_command;
    let mut report = node::run_transform::<Estimate, Command>(
        ROLE,
        args,
        &scenario,
        (topic::ESTIMATE, topic::COMMAND),
        |e| Command::from_output(&controller.step(&e.to_output()), monotonic_ns()),
        |e| Command {
            seq: e.seq,
            stamp_ns: monotonic_ns(),
            flags: FLAG_END,
            ..Command::default()
        },
        |e| Command {
            seq: e.seq,
            stamp_ns: monotonic_ns(),
            u: safe_command,
            d_hat: f64::NAN,
            s: f64::NAN,
            s2: f64::NAN,
            flags: FLAG_INPUT_REJECTED,
            _pad: 0,
        },
    )?;
    let c = controller.counters();
    report
        .counters
        .insert("singularity_floored".into(), c.singularity_floored);
    report
        .counters
        .insert("non_finite_replaced".into(), c.non_finite_replaced);
    node::write_report(&args.run_dir, ROLE, &report)
}
