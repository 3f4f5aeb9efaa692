//! The actuator side of the loop, written once.
//!
//! A driver supplies a [`Hardware`]: `read` (the measurement at tick `k`) and
//! `write` (apply `u` over the coming period, say what was applied), and
//! optionally `start`, `safe` and `stop`. The library runs everything else
//! the [actuator contract](../docs/actuator.md) asks: the services and the
//! start handshake, the clock (real-time ticks or lockstep), deadlines, the
//! hold and safe command, validation of commands and readings, the end
//! marker, status, the report and SIGTERM/SIGINT. The simulated beam is one
//! `Hardware` (`nbeam-plant`); a C, C++ or Python driver is another, through
//! the C ABI of [`ffi`] (`nbeam_actuator.h`).

mod clock;
pub mod decide;
pub mod ffi;
pub mod hardware;
mod ports;
pub mod report;
mod run;

pub use hardware::{Hardware, HardwareError, Reading, Truth};
pub use report::{ActuatorReport, Ending};
pub use run::{run_with, ROLE};

use std::process::ExitCode;

use nbeam_shared::exit::Exit;
use nbeam_shared::ipc;
use nbeam_shared::node::{self, NodeArgs};
use nbeam_shared::{ConfigError, Scenario};

/// A driver's whole process: load the run's scenario, make the hardware
/// from it, run the loop, write the report.
pub fn run_process<H: Hardware>(
    args: &NodeArgs,
    make: impl FnOnce(&Scenario) -> anyhow::Result<H>,
) -> anyhow::Result<()> {
    ipc::quiet_logging();
    let scenario = node::load_scenario(args)?;
    let mut hw = make(&scenario)?;
    run_with(args, &scenario, &mut hw)
}

/// The exit status of a run's result, its error printed as the process's
/// last word.
pub fn exit_status(result: anyhow::Result<()>) -> Exit {
    match result {
        Ok(()) => Exit::Success,
        Err(e) => {
            eprintln!("{ROLE}: {e:#}");
            Exit::for_failure::<ConfigError>(&e)
        }
    }
}

/// [`exit_status`] for a Rust `main`.
pub fn exit_code(result: anyhow::Result<()>) -> ExitCode {
    exit_status(result).into()
}
