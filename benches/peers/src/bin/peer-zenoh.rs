//! The loop's stages as Zenoh peers over TCP on loopback, each publishing
//! its output on a key the next subscribes to.
//!
//! Configured as Zenoh's documentation recommends for low latency: the
//! low-latency unicast transport (which needs QoS off, so no priorities),
//! express publishers (no batching) with blocking congestion control, and
//! explicit endpoints with scouting off, so no discovery runs beside the loop. Payloads of 64
//! and 56 bytes are far below the size at which Zenoh's shared memory
//! pays, so it is switched off and the loop uses the network transport.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Config, Session, Wait};

use nbeam_loop_kernel::{run_role, ByteLink, Flagged, ProcessResult};
use nbeam_peers::NodeArgs;
use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::samples::Described;

const MEASUREMENT: &str = "nbeam/peer/measurement";
const ESTIMATE: &str = "nbeam/peer/estimate";
const COMMAND: &str = "nbeam/peer/command";

fn config(args: &NodeArgs) -> anyhow::Result<Config> {
    let mut c = Config::default();
    let set = |c: &mut Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"".into())?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "transport/unicast/lowlatency", "true".into())?;
    set(&mut c, "transport/unicast/qos/enabled", "false".into())?;
    // Not announced either: its segment would outlive the process.
    set(&mut c, "transport/shared_memory/enabled", "false".into())?;
    let list = |v: &[String]| {
        format!(
            "[{}]",
            v.iter()
                .map(|e| format!("\"{e}\""))
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    set(&mut c, "listen/endpoints", list(args.listen.as_slice()))?;
    set(&mut c, "connect/endpoints", list(&args.connect))?;
    Ok(c)
}

/// One input key and one output key of a session.
struct Link {
    _session: Session,
    publisher: Publisher<'static>,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    rejected: u64,
}

impl Link {
    fn open(args: &NodeArgs, input: &'static str, output: &'static str) -> anyhow::Result<Link> {
        let session = zenoh::open(config(args)?)
            .wait()
            .map_err(|e| anyhow::anyhow!("opening a zenoh session: {e}"))?;
        let publisher = session
            .declare_publisher(output)
            .express(true)
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow::anyhow!("publisher on {output}: {e}"))?;
        let subscriber = session
            .declare_subscriber(input)
            .wait()
            .map_err(|e| anyhow::anyhow!("subscriber on {input}: {e}"))?;
        Ok(Link {
            _session: session,
            publisher,
            subscriber,
            rejected: 0,
        })
    }

    /// A sample of `T`, or `None` (counted) for bytes that are not one.
    fn take<T: Described>(&mut self, sample: Sample) -> Option<T> {
        let value = T::from_bytes(&sample.payload().to_bytes());
        self.rejected += u64::from(value.is_none());
        value
    }
}

impl ByteLink for Link {
    fn send_sample<T: Described + Flagged>(&mut self, value: &T) -> anyhow::Result<()> {
        self.publisher
            .put(value.as_bytes())
            .wait()
            .map_err(|e| anyhow::anyhow!("put on {}: {e}", self.publisher.key_expr()))
    }

    /// The next `T` to arrive by `deadline_ns`.
    fn recv_sample_until<T: Described>(&mut self, deadline_ns: u64) -> anyhow::Result<Option<T>> {
        loop {
            let left = Duration::from_nanos(deadline_ns.saturating_sub(monotonic_ns()));
            let got = self
                .subscriber
                .recv_deadline(Instant::now() + left)
                .map_err(|e| anyhow::anyhow!("receiving on {}: {e}", self.subscriber.key_expr()))?;
            let Some(sample) = got else { return Ok(None) };
            if let Some(v) = self.take(sample) {
                return Ok(Some(v));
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
        || Link::open(args, COMMAND, MEASUREMENT),
        || Link::open(args, MEASUREMENT, ESTIMATE),
        || Link::open(args, ESTIMATE, COMMAND),
    )
    .context("zenoh peer")
}

fn main() -> ExitCode {
    match NodeArgs::parse() {
        Ok(args) => {
            let result = run(&args);
            args.finish(result)
        }
        Err(e) => {
            eprintln!("peer-zenoh: {e:#}");
            ExitCode::FAILURE
        }
    }
}
