//! The estimator as a process: measurement `k` in, estimate `k` out.

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{self, topic};
use nbeam_shared::node::{self, NodeArgs, Transform};
use nbeam_shared::samples::{Estimate, Measurement, FLAG_END, FLAG_INPUT_REJECTED};
use nbeam_shared::Role;

use crate::Estimator;

pub const ROLE: Role = Role::Estimator;

pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let mut estimator = Estimator::from_scenario(&scenario, scenario.model.coefficients())?;
    let stage = Transform {
        step: |m: &Measurement| {
            Estimate::from_output(&estimator.step(&m.to_input()), monotonic_ns())
        },
        end: |m: &Measurement| Estimate {
            seq: m.seq,
            stamp_ns: monotonic_ns(),
            flags: FLAG_END,
            ..Estimate::default()
        },
        // No estimate from a rejected measurement: the controller sees a
        // non-finite estimate and answers with the safe command.
        reject: |m: &Measurement| Estimate {
            seq: m.seq,
            stamp_ns: monotonic_ns(),
            x_hat: [f64::NAN; 2],
            k1_hat: f64::NAN,
            p_diag: [f64::NAN; 3],
            flags: FLAG_INPUT_REJECTED,
            _pad: 0,
        },
    };
    let topics = (topic::MEASUREMENT, topic::ESTIMATE);
    let report = node::run_transform(&scenario.settings(ROLE), args, &scenario, topics, stage)?;
    node::write_report(&args.run_dir, ROLE, &report)
}
