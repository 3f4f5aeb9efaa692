//! A command that is not finite never leaves the controller: it publishes
//! the configured safe command, flags it and counts it, and a bad input does
//! not poison its state.

use nbeam_controller::Controller;
use nbeam_shared::record::{command_flags, EstimateOut};
use nbeam_shared::{Coefficients, Scenario};

fn controller(safe_command: f64) -> Controller {
    let text = include_str!("../../configs/paper-7.2-tsmc-saturated.toml");
    let mut scenario = Scenario::from_toml_str(text, "7.2").expect("parses");
    scenario.pipeline.safe_command = safe_command;
    Controller::from_scenario(&scenario, Coefficients::PAPER).expect("builds")
}

fn estimate(seq: u64, x: [f64; 2]) -> EstimateOut {
    EstimateOut {
        seq,
        x_hat: x,
        k1_hat: 97.4,
        p_diag: [0.0; 3],
    }
}

#[test]
fn a_non_finite_estimate_gets_the_configured_safe_command_and_no_lasting_harm() {
    let mut good = controller(-2.5);
    let mut hit = controller(-2.5);
    let first = good.step(&estimate(0, [1.0, 5.0]));
    assert_eq!(hit.step(&estimate(0, [1.0, 5.0])), first);

    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let cmd = hit.step(&estimate(1, [bad, 5.0]));
        assert_eq!(cmd.u, -2.5, "the configured safe command for {bad}");
        assert_ne!(cmd.flags & command_flags::NON_FINITE_REPLACED, 0);
    }
    assert_eq!(hit.counters().non_finite_replaced, 3);

    // The observer did not take the bad steps: from the same estimate both
    // controllers compute the same finite command again.
    let a = good.step(&estimate(1, [0.99, 4.9]));
    let b = hit.step(&estimate(1, [0.99, 4.9]));
    assert!(a.u.is_finite());
    assert_eq!(a.u, b.u);
}
