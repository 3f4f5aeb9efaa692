//! The loop's stages as dora-rs nodes: three Rust nodes in one dataflow,
//! started with `dora run` as dora's users start one. Each sends its
//! sample's bytes with `send_output_bytes`; small messages take dora's
//! direct node-to-node path (Zenoh) below its zero-copy threshold.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use dora_node_api::dora_core::config::DataId;
use dora_node_api::{DoraNode, Event, EventStream, MetadataParameters};

use nbeam_loop_kernel::{run_role, ByteLink, Flagged, ProcessResult};
use nbeam_peers::NodeArgs;
use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::samples::Described;

/// A node's one output and its event stream.
struct Link {
    node: DoraNode,
    events: EventStream,
    output: DataId,
    rejected: u64,
}

impl Link {
    fn open(output: &str) -> anyhow::Result<Link> {
        let (node, events) =
            DoraNode::init_from_env().map_err(|e| anyhow::anyhow!("dora node init: {e}"))?;
        Ok(Link {
            node,
            events,
            output: DataId::from(output.to_string()),
            rejected: 0,
        })
    }

    /// What an event holds: `Some(Some(v))` a sample, `Some(None)` nothing
    /// for this loop, `None` the end of the stream.
    fn take<T: Described>(&mut self, event: Event) -> Option<Option<T>> {
        match event {
            Event::Input { data, .. } => {
                let value = <&[u8]>::try_from(&data).ok().and_then(T::from_bytes);
                self.rejected += u64::from(value.is_none());
                Some(value)
            }
            Event::Stop(_) | Event::InputClosed { .. } => None,
            _ => Some(None),
        }
    }
}

impl ByteLink for Link {
    fn send_sample<T: Described + Flagged>(&mut self, value: &T) -> anyhow::Result<()> {
        let bytes = value.as_bytes();
        self.node
            .send_output_bytes(
                self.output.clone(),
                MetadataParameters::default(),
                bytes.len(),
                bytes,
            )
            .map_err(|e| anyhow::anyhow!("sending {}: {e}", self.output))
    }

    /// The next `T` to arrive by `deadline_ns`. A timeout comes back from
    /// dora as an `Event::Error`, which `take` passes over like any event
    /// that is not an input; the deadline then ends the wait.
    fn recv_sample_until<T: Described>(&mut self, deadline_ns: u64) -> anyhow::Result<Option<T>> {
        loop {
            let left = deadline_ns.saturating_sub(monotonic_ns());
            if left == 0 {
                return Ok(None);
            }
            let Some(event) = self.events.recv_timeout(Duration::from_nanos(left)) else {
                anyhow::bail!("dora closed the node's event stream before the end marker");
            };
            match self.take(event) {
                Some(Some(v)) => return Ok(Some(v)),
                Some(None) => continue,
                None => anyhow::bail!(
                    "dora stopped the node, or closed its input, before the end marker"
                ),
            }
        }
    }

    fn lost(&self) -> u64 {
        self.rejected
    }
}

fn run(args: &NodeArgs) -> anyhow::Result<ProcessResult> {
    let (scenario, rt) = args.prepare()?;
    run_role(
        &scenario,
        &rt,
        args.role,
        || Link::open("measurement"),
        || Link::open("estimate"),
        || Link::open("command"),
    )
    .context("dora node")
}

fn main() -> ExitCode {
    match NodeArgs::parse() {
        Ok(args) => {
            let result = run(&args);
            args.finish(result)
        }
        Err(e) => {
            eprintln!("peer-dora: {e:#}");
            ExitCode::FAILURE
        }
    }
}
