//! What the peer nodes share: their command line and their role's stage.

use std::path::PathBuf;

use anyhow::Context;

use nbeam_loop_kernel::{prepare, ProcessResult};
use nbeam_shared::rt::RtReport;
use nbeam_shared::{Role, Scenario};

/// `ROLE --scenario PATH --result PATH [--listen ENDPOINT] [--connect ENDPOINT,...]`.
pub struct NodeArgs {
    pub role: Role,
    pub scenario: PathBuf,
    pub result: PathBuf,
    pub listen: Option<String>,
    pub connect: Vec<String>,
}

impl NodeArgs {
    pub fn parse() -> anyhow::Result<NodeArgs> {
        let mut args = std::env::args().skip(1);
        let role = args
            .next()
            .context("usage: ROLE --scenario PATH --result PATH")?;
        let role = match role.as_str() {
            "plant" => Role::Plant,
            "estimator" => Role::Estimator,
            "controller" => Role::Controller,
            other => anyhow::bail!("role {other:?}: one of plant, estimator, controller"),
        };
        let (mut scenario, mut result, mut listen, mut connect) = (None, None, None, Vec::new());
        while let Some(flag) = args.next() {
            let value = args
                .next()
                .with_context(|| format!("{flag} needs a value"))?;
            match flag.as_str() {
                "--scenario" => scenario = Some(PathBuf::from(value)),
                "--result" => result = Some(PathBuf::from(value)),
                "--listen" => listen = Some(value),
                "--connect" => connect = value.split(',').map(str::to_string).collect(),
                other => anyhow::bail!("unknown option {other}"),
            }
        }
        Ok(NodeArgs {
            role,
            scenario: scenario.context("--scenario PATH is required")?,
            result: result.context("--result PATH is required")?,
            listen,
            connect,
        })
    }

    /// The row's scenario, with this role's real-time options applied.
    pub fn prepare(&self) -> anyhow::Result<(Scenario, RtReport)> {
        prepare(&self.scenario, self.role)
    }

    pub fn finish(&self, result: anyhow::Result<ProcessResult>) -> std::process::ExitCode {
        match result.and_then(|r| r.write(&self.result)) {
            Ok(()) => std::process::ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("{}: {e:#}", self.role);
                std::process::ExitCode::FAILURE
            }
        }
    }
}
