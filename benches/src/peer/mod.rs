//! The systems of `peer_bench` that live in this workspace: the bare
//! iceoryx2 loop (the transport floor) and the Unix-datagram loop, each the
//! loop kernel's stages in three processes, and how a row's processes are
//! started and their results gathered.

pub mod iox;
pub mod process;
pub mod table;
pub mod uds;

use std::path::{Path, PathBuf};

use nbeam_loop_kernel::{self as kernel, prepare, PlantLink, ProcessResult, StageLink};
use nbeam_shared::samples::{Command, Estimate, Measurement};
use nbeam_shared::{Role, Scenario};

/// The systems, in the order a round runs them.
pub const SYSTEMS: [&str; 6] = ["nbeam", "iceoryx2", "dora", "zenoh", "uds", "floor"];

/// Where a row's processes find each other and leave their results.
#[derive(Debug, Clone)]
pub struct RowDir(pub PathBuf);

impl RowDir {
    pub fn scenario(&self) -> PathBuf {
        self.0.join("scenario.toml")
    }

    pub fn result(&self, role: Role) -> PathBuf {
        self.0.join(format!("{role}.json"))
    }

    /// The three processes' results, plant first.
    pub fn results(&self) -> anyhow::Result<[ProcessResult; 3]> {
        Ok([
            ProcessResult::read(&self.result(Role::Plant))?,
            ProcessResult::read(&self.result(Role::Estimator))?,
            ProcessResult::read(&self.result(Role::Controller))?,
        ])
    }
}

/// Run `role` of a loop whose links the functions make (each given the
/// row's scenario), and write its result.
pub fn run_role<P, E, C>(
    dir: &RowDir,
    role: Role,
    plant: impl FnOnce(&Scenario) -> anyhow::Result<P>,
    estimator: impl FnOnce(&Scenario) -> anyhow::Result<E>,
    controller: impl FnOnce(&Scenario) -> anyhow::Result<C>,
) -> anyhow::Result<()>
where
    P: PlantLink,
    E: StageLink<Measurement, Estimate>,
    C: StageLink<Estimate, Command>,
{
    let (scenario, rt) = prepare(&dir.scenario(), role)?;
    let result = kernel::run_role(
        &scenario,
        &rt,
        role,
        || plant(&scenario),
        || estimator(&scenario),
        || controller(&scenario),
    )?;
    result.write(&dir.result(role))
}

/// A path for a socket of `role` in `dir`.
pub fn socket(dir: &Path, role: Role) -> PathBuf {
    dir.join(format!("{role}.sock"))
}
