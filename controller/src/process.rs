//! The controller as a process: estimate `k` in, command `k` out.

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{self, topic};
use nbeam_shared::node::{self, NodeArgs, Transform};
use nbeam_shared::samples::{Command, Estimate, FLAG_END, FLAG_INPUT_REJECTED};
use nbeam_shared::Role;

use crate::Controller;

pub const ROLE: Role = Role::Controller;

pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let mut controller = Controller::from_scenario(&scenario, scenario.model.coefficients())?;
    let safe_command = scenario.pipeline.safe_command;
    let stage = Transform {
        step: |e: &Estimate| Command::from_output(&controller.step(&e.to_output()), monotonic_ns()),
        end: |e: &Estimate| Command {
            seq: e.seq,
            stamp_ns: monotonic_ns(),
            flags: FLAG_END,
            ..Command::default()
        },
        reject: |e: &Estimate| Command {
            seq: e.seq,
            stamp_ns: monotonic_ns(),
            u: safe_command,
            d_hat: f64::NAN,
            s: f64::NAN,
            s2: f64::NAN,
            flags: FLAG_INPUT_REJECTED,
            _pad: 0,
        },
    };
    let topics = (topic::ESTIMATE, topic::COMMAND);
    let mut report = node::run_transform(&scenario.settings(ROLE), args, &scenario, topics, stage)?;
    let c = controller.counters();
    report
        .counters
        .insert("singularity_floored".into(), c.singularity_floored);
    report
        .counters
        .insert("non_finite_replaced".into(), c.non_finite_replaced);
    node::write_report(&args.run_dir, ROLE, &report)
}
