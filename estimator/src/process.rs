//! The estimator as a process: measurement `k` in, estimate `k` out.

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{self, topic};
use nbeam_shared::node::{self, NodeArgs};
use nbeam_shared::samples::{Estimate, Measurement, FLAG_END, FLAG_INPUT_REJECTED};
use nbeam_shared::Coefficients;

use crate::Estimator;

pub const ROLE: &str = "estimator";

pub fn run(args: &NodeArgs) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let coefficients = scenario
        .model
        .stated_coefficients()
        .unwrap_or(Coefficients::PAPER);
    let mut estimator = Estimator::from_scenario(&scenario, coefficients)?;
    let report = node::run_transform::<Measurement, Estimate>(
        ROLE,
        args,
        &scenario,
        (topic::MEASUREMENT, topic::ESTIMATE),
        |m| Estimate::from_output(&estimator.step(&m.to_input()), monotonic_ns()),
        |m| Estimate {
            seq: m.seq,
            stamp_ns: monotonic_ns(),
            flags: FLAG_END,
            ..Estimate::default()
        },
        // No estimate from a rejected measurement: the controller sees a
        // non-finite estimate and answers with the safe command.
        |m| Estimate {
            seq: m.seq,
            stamp_ns: monotonic_ns(),
            x_hat: [f64::NAN; 2],
            k1_hat: f64::NAN,
            p_diag: [f64::NAN; 3],
            flags: FLAG_INPUT_REJECTED,
            _pad: 0,
        },
    )?;
    node::write_report(&args.run_dir, ROLE, &report)
}
