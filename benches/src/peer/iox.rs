//! The loop over bare iceoryx2: the pipeline's own topics and event
//! services and each role's own wait policy (as the pipeline's processes
//! wait), with no supervisor, logger, truth, status or health beside it:
//! the transport's floor under the pipeline.

use nbeam_loop_kernel::{Flagged, PlantLink, StageLink};
use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::ipc::{self, topic, Delivery, Inlet, Ipc, Outlet, Wake};
use nbeam_shared::samples::{Command, Estimate, Measurement};
use nbeam_shared::wait::WaitPolicy;
use nbeam_shared::{Role, Scenario};

use iceoryx2::prelude::{Node, ZeroCopySend};
use std::fmt::Debug;

/// One input topic and one output topic.
pub struct Link<I: Debug + ZeroCopySend + 'static, O: Debug + ZeroCopySend + 'static> {
    _node: Node<Ipc>,
    inlet: Inlet<I>,
    outlet: Outlet<O>,
    wait: WaitPolicy,
    /// A stage expects its next input a period after the last one was
    /// sent; the plant expects nothing (as the pipeline's).
    period_ns: Option<u64>,
    last_stamp_ns: Option<u64>,
}

impl<I, O> Link<I, O>
where
    I: Debug + ZeroCopySend + Copy + Flagged + 'static,
    O: Debug + ZeroCopySend + Copy + 'static,
{
    fn open(
        prefix: &str,
        [input, output]: [&str; 2],
        role: Role,
        scenario: &Scenario,
    ) -> anyhow::Result<Link<I, O>> {
        let node = ipc::node("peer-bench")?;
        let inlet = Inlet::open(&node, prefix, input, Delivery::Overwrite)?;
        let outlet = Outlet::open(&node, prefix, output, Delivery::Overwrite)?;
        let period_ns = (role != Role::Plant).then(|| (scenario.timing.ts * 1e9).round() as u64);
        Ok(Link {
            _node: node,
            inlet,
            outlet,
            wait: scenario.settings(role).wait,
            period_ns,
            last_stamp_ns: None,
        })
    }

    /// The next input by `deadline_ns`, woken by the input's listener.
    fn next_by(&mut self, deadline_ns: u64) -> anyhow::Result<Option<I>> {
        loop {
            if let Some(v) = self.inlet.try_receive()? {
                self.last_stamp_ns = Some(v.stamp_ns());
                return Ok(Some(v));
            }
            if monotonic_ns() >= deadline_ns {
                return Ok(None);
            }
            let expected = self.period_ns.zip(self.last_stamp_ns).map(|(p, s)| s + p);
            let wake = self.wait.wait_on(&self.inlet, expected, deadline_ns)?;
            if wake == Wake::TerminationRequested {
                anyhow::bail!(
                    "stopped by SIGTERM or SIGINT while waiting on {}",
                    self.inlet.name()
                );
            }
        }
    }
}

/// The plant's link: measurements out, commands in.
pub fn plant(prefix: &str, s: &Scenario) -> anyhow::Result<Link<Command, Measurement>> {
    Link::open(prefix, [topic::COMMAND, topic::MEASUREMENT], Role::Plant, s)
}

pub fn estimator(prefix: &str, s: &Scenario) -> anyhow::Result<Link<Measurement, Estimate>> {
    Link::open(
        prefix,
        [topic::MEASUREMENT, topic::ESTIMATE],
        Role::Estimator,
        s,
    )
}

pub fn controller(prefix: &str, s: &Scenario) -> anyhow::Result<Link<Estimate, Command>> {
    Link::open(
        prefix,
        [topic::ESTIMATE, topic::COMMAND],
        Role::Controller,
        s,
    )
}

impl PlantLink for Link<Command, Measurement> {
    fn send(&mut self, m: &Measurement) -> anyhow::Result<()> {
        Ok(self.outlet.send(*m)?)
    }

    fn recv_until(&mut self, deadline_ns: u64) -> anyhow::Result<Option<Command>> {
        self.next_by(deadline_ns)
    }

    fn rejected(&self) -> u64 {
        0
    }
}

impl<I, O> StageLink<I, O> for Link<I, O>
where
    I: Debug + ZeroCopySend + Copy + Flagged + 'static,
    O: Debug + ZeroCopySend + Copy + 'static,
{
    fn recv_until(&mut self, deadline_ns: u64) -> anyhow::Result<Option<I>> {
        self.next_by(deadline_ns)
    }

    fn send(&mut self, out: &O) -> anyhow::Result<()> {
        Ok(self.outlet.send(*out)?)
    }

    /// Typed samples arrive whole; what the history overwrote for a
    /// subscriber that fell behind is not seen here (the plant's misses
    /// show it).
    fn rejected(&self) -> u64 {
        0
    }
}
