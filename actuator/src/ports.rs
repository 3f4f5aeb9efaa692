//! The actuator's ports: what it publishes each period, the commands it
//! waits for, and the supervisor's start and stop requests.

use std::time::Duration;

use anyhow::Context;
use iceoryx2::port::listener::Listener;

use nbeam_shared::clock::{monotonic_ns, until};
use nbeam_shared::ipc::{self, control, topic, Delivery, Inlet, Ipc, Outlet, Wake};
use nbeam_shared::samples::{Command, Measurement, PlantStatus, PlantTruth, FLAG_END};

use crate::hardware::Truth;

pub struct Ports {
    pub measurements: Outlet<Measurement>,
    /// Only a simulation has a truth to publish.
    pub truths: Option<Outlet<PlantTruth>>,
    pub status: Outlet<PlantStatus>,
    pub commands: Inlet<Command>,
    pub control: Listener<Ipc>,
}

/// Measurement `k` as the actuator publishes it (the stamp is added on send).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outgoing {
    pub seq: u64,
    pub t: f64,
    pub y: f64,
    pub x_measured: [f64; 2],
    pub u_applied_prev: f64,
    pub flags: u32,
}

impl Ports {
    pub fn open(
        node: &iceoryx2::node::Node<Ipc>,
        prefix: &str,
        delivery: Delivery,
        with_truth: bool,
    ) -> anyhow::Result<Ports> {
        let (_, control_service) = ipc::open_event(node, prefix, topic::CONTROL)?;
        let truths = if with_truth {
            Some(Outlet::open(node, prefix, topic::TRUTH, delivery)?)
        } else {
            None
        };
        Ok(Ports {
            measurements: Outlet::open(node, prefix, topic::MEASUREMENT, delivery)?,
            truths,
            // Progress is informational: it never holds the plant back.
            status: Outlet::open(node, prefix, topic::STATUS, Delivery::Overwrite)?,
            commands: Inlet::open(node, prefix, topic::COMMAND, delivery)?,
            control: control_service
                .listener_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("{prefix}/control: create listener: {e:?}"))?,
        })
    }

    /// Publish measurement `m`, stamped now; returns the stamp.
    pub fn send_measurement(&self, m: &Outgoing) -> anyhow::Result<u64> {
        let stamp_ns = monotonic_ns();
        self.measurements.send(Measurement {
            seq: m.seq,
            t: m.t,
            stamp_ns,
            y: m.y,
            x_measured: m.x_measured,
            u_applied: m.u_applied_prev,
            flags: m.flags,
            _pad: 0,
        })?;
        Ok(stamp_ns)
    }

    /// Truth `seq` with the command applied after it (simulation only).
    pub fn send_truth(
        &self,
        (seq, t): (u64, f64),
        truth: Option<Truth>,
        u_applied: f64,
        flags: u32,
    ) -> anyhow::Result<()> {
        let (Some(out), Some(truth)) = (&self.truths, truth) else {
            return Ok(());
        };
        let (modes, q, q_dot) = truth.modal_block();
        out.send(PlantTruth {
            seq,
            t,
            stamp_ns: monotonic_ns(),
            x: truth.x,
            d: truth.d,
            u_applied,
            flags,
            modes,
            q,
            q_dot,
        })?;
        Ok(())
    }

    /// The end marker on every topic the actuator owns lets each stage
    /// stop. Truth's carries no applied command (NaN): no period follows it.
    pub fn send_end(&self, m: &Outgoing, truth: Option<Truth>) -> anyhow::Result<()> {
        self.send_measurement(&Outgoing {
            flags: m.flags | FLAG_END,
            ..*m
        })?;
        self.send_truth((m.seq, m.t), truth, f64::NAN, FLAG_END)
    }

    /// Whether the supervisor asked to stop since the last look.
    pub fn stop_requested(&self) -> bool {
        let mut stop = false;
        let _ = self
            .control
            .try_wait(|e| stop |= e.id.as_value() == control::STOP);
        stop
    }

    /// Wait for the supervisor's start request: `false` if it asked to stop
    /// first or a signal came.
    pub fn wait_for_start(&self, timeout: Duration) -> anyhow::Result<bool> {
        let deadline = monotonic_ns() + timeout.as_nanos() as u64;
        loop {
            let (mut start, mut stop) = (false, false);
            let wake =
                ipc::wait_events(&self.control, until(deadline), |e| match e.id.as_value() {
                    control::START => start = true,
                    control::STOP => stop = true,
                    _ => {}
                })
                .context("waiting for the start request")?;
            if wake == Wake::TerminationRequested || stop {
                return Ok(false);
            }
            if start {
                return Ok(true);
            }
            if monotonic_ns() >= deadline {
                anyhow::bail!(
                    "no start request within {:.1} s (pipeline.startup_timeout): the supervisor did not see every process connect",
                    timeout.as_secs_f64()
                );
            }
        }
    }
}
