//! A three-hop chain a → b → c → a with the pipeline's sample types, over
//! iceoryx2 (event, spin, hybrid) and over Unix datagram sockets, in one run,
//! so the advantage is a measured ratio. `a` sends every `--period-us` on an
//! absolute schedule and records the round trip.
//!
//! `transport_bench [--n 20000] [--period-us 1000] [--out PATH]`, writing its
//! JSON to `target/bench/transport_bench.json` unless `--out` says where.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, ExitCode};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use iceoryx2::prelude::{Node, ZeroCopySend};
use serde_json::{json, Value};

use nbeam_benches::output::{create_parent, default_out, write_results};
use nbeam_benches::wire::Wire;
use nbeam_benches::{cell, machine};
use nbeam_shared::clock::{monotonic_ns, sleep_until_ns};
use nbeam_shared::config::{ProcessConfig, WaitStrategy};
use nbeam_shared::ipc::{self, topic, Delivery, Inlet, Outlet};
use nbeam_shared::node::{ns_histogram, Percentiles};
use nbeam_shared::rt;
use nbeam_shared::samples::{Command, Estimate, Measurement, FLAG_END};
use nbeam_shared::wait::WaitPolicy;

#[derive(Parser, Clone)]
struct Args {
    /// Round trips measured per configuration (after 200 warm-up trips).
    #[arg(long, default_value_t = 20_000)]
    n: u64,
    /// Period between trips, µs.
    #[arg(long, default_value_t = 1000)]
    period_us: u64,
    /// Write the results here as JSON (its directory is created).
    #[arg(long, value_name = "PATH", alias = "json", default_value_os_t = default_out("transport_bench.json"))]
    out: PathBuf,
    /// Internal: the role of a child process.
    #[arg(long, hide = true)]
    role: Option<String>,
    #[arg(long, hide = true)]
    transport: Option<String>,
    #[arg(long, hide = true)]
    wait: Option<String>,
    #[arg(long, hide = true)]
    prefix: Option<String>,
    #[arg(long, hide = true)]
    dir: Option<PathBuf>,
}

/// The configurations measured, in order: (transport, wait).
const CONFIGS: [(&str, &str); 4] = [
    ("iceoryx2", "event"),
    ("iceoryx2", "hybrid"),
    ("iceoryx2", "spin"),
    ("uds", "event"),
];

const WARMUP: u64 = 200;

/// How long side a waits for a reply before the run fails.
const REPLY_TIMEOUT: Duration = Duration::from_secs(5);

fn policy(name: &str) -> WaitPolicy {
    let strategy = match name {
        "spin" => WaitStrategy::Spin,
        "hybrid" => WaitStrategy::Hybrid,
        _ => WaitStrategy::Event,
    };
    WaitPolicy {
        strategy,
        prewake_ns: 60_000,
        spin_ns: 250_000,
    }
}

/// The smallest timer slack, so that sleeps end when asked.
fn least_timer_slack() {
    let cfg = ProcessConfig {
        timer_slack_ns: Some(1),
        ..ProcessConfig::default()
    };
    // Refused only where prctl is missing; the run then measures the default.
    let _ = rt::apply(Some(&cfg));
}

/// What a relay needs of its input: when it was sent and whether it is the last.
trait Relayed {
    fn stamp(&self) -> u64;
    fn is_end(&self) -> bool;
}

impl Relayed for Measurement {
    fn stamp(&self) -> u64 {
        self.stamp_ns
    }
    fn is_end(&self) -> bool {
        self.flags & FLAG_END != 0
    }
}

impl Relayed for Estimate {
    fn stamp(&self) -> u64 {
        self.stamp_ns
    }
    fn is_end(&self) -> bool {
        self.flags & FLAG_END != 0
    }
}

fn to_estimate(m: &Measurement) -> Estimate {
    Estimate {
        seq: m.seq,
        stamp_ns: m.stamp_ns,
        x_hat: m.x_measured,
        flags: m.flags,
        ..Estimate::default()
    }
}

fn to_command(e: &Estimate) -> Command {
    Command {
        seq: e.seq,
        stamp_ns: e.stamp_ns,
        u: e.x_hat[0],
        flags: e.flags,
        ..Command::default()
    }
}

/// A child process: relay b (measurements to estimates) or c (estimates to
/// commands) until the end marker has passed.
fn child(args: &Args) -> anyhow::Result<()> {
    least_timer_slack();
    let role = args.role.as_deref().unwrap_or("");
    let uds = args.transport.as_deref() == Some("uds");
    match (role, uds) {
        ("b", true) => relay_uds(args, "b", "c", to_estimate),
        ("c", true) => relay_uds(args, "c", "a", to_command),
        ("b", false) => relay_iox(args, [topic::MEASUREMENT, topic::ESTIMATE], to_estimate),
        ("c", false) => relay_iox(args, [topic::ESTIMATE, topic::COMMAND], to_command),
        (other, _) => anyhow::bail!("--role {other:?}: a relay is b or c"),
    }
}

/// Send `datagram` to `to`, retrying while its socket is not bound yet or full.
fn send_until_accepted(sock: &UnixDatagram, datagram: &[u8], to: &Path) {
    while sock.send_to(datagram, to).is_err() {
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Relay `own` over Unix datagram sockets: forward each sample to `next`.
fn relay_uds<I: Wire + Relayed, O: Wire>(
    args: &Args,
    own: &str,
    next: &str,
    map: fn(&I) -> O,
) -> anyhow::Result<()> {
    let dir = args.dir.as_deref().context("--dir")?;
    let sock = UnixDatagram::bind(dir.join(format!("{own}.sock")))?;
    let next = dir.join(format!("{next}.sock"));
    let (mut buf, mut out) = ([0u8; 128], Vec::with_capacity(128));
    loop {
        let n = sock.recv(&mut buf)?;
        let sample = I::decode(&buf[..n])?;
        map(&sample).encode(&mut out);
        send_until_accepted(&sock, &out, &next);
        if sample.is_end() {
            return Ok(());
        }
    }
}

/// Relay over iceoryx2 from topic `input` to topic `output`.
fn relay_iox<I, O>(args: &Args, [input, output]: [&str; 2], map: fn(&I) -> O) -> anyhow::Result<()>
where
    I: std::fmt::Debug + ZeroCopySend + Copy + 'static + Relayed,
    O: std::fmt::Debug + ZeroCopySend + Copy + 'static,
{
    let prefix = args.prefix.as_deref().context("--prefix")?;
    let wait = policy(args.wait.as_deref().unwrap_or("event"));
    let period_ns = args.period_us * 1000;
    let node = ipc::node("bench-relay")?;
    let inlet = Inlet::<I>::open(&node, prefix, input, Delivery::Overwrite)?;
    let outlet = Outlet::<O>::open(&node, prefix, output, Delivery::Overwrite)?;
    let mut due = None;
    loop {
        wait.wait_on(&inlet, due, monotonic_ns() + 10_000_000_000)?;
        while let Some(s) = inlet.try_receive()? {
            outlet.send(map(&s))?;
            if s.is_end() {
                return Ok(());
            }
            due = Some(s.stamp() + period_ns);
        }
    }
}

/// The trips side a makes on an absolute schedule: `WARMUP` unrecorded, `n`
/// recorded, then one carrying the end marker.
struct Trips {
    t0: u64,
    period_ns: u64,
    total: u64,
}

impl Trips {
    /// The schedule, starting shortly from now.
    fn start(args: &Args) -> Trips {
        Trips {
            t0: monotonic_ns() + 50_000_000,
            period_ns: args.period_us * 1000,
            total: WARMUP + args.n,
        }
    }

    fn all(&self) -> std::ops::RangeInclusive<u64> {
        0..=self.total
    }

    fn due(&self, k: u64) -> u64 {
        self.t0 + k * self.period_ns
    }

    fn measurement(&self, k: u64, stamp_ns: u64) -> Measurement {
        Measurement {
            seq: k,
            stamp_ns,
            flags: if k == self.total { FLAG_END } else { 0 },
            ..Measurement::default()
        }
    }

    /// Whether trip `k`'s round trip counts: neither warm-up nor the end marker.
    fn is_recorded(&self, k: u64) -> bool {
        k >= WARMUP && k < self.total
    }
}

/// Side a over Unix datagram sockets: send, block for the reply.
fn origin_uds(args: &Args, dir: &Path) -> anyhow::Result<Percentiles> {
    let sock = UnixDatagram::bind(dir.join("a.sock"))?;
    sock.set_read_timeout(Some(REPLY_TIMEOUT))?;
    let b = dir.join("b.sock");
    let (mut buf, mut out) = ([0u8; 128], Vec::with_capacity(128));
    let mut round_trips = ns_histogram();
    let trips = Trips::start(args);
    for k in trips.all() {
        sleep_until_ns(trips.due(k));
        let m = trips.measurement(k, monotonic_ns());
        m.encode(&mut out);
        send_until_accepted(&sock, &out, &b);
        let n = sock.recv(&mut buf).context("no reply within 5 s")?;
        let reply = Command::decode(&buf[..n])?;
        if trips.is_recorded(k) && reply.seq == k {
            round_trips.saturating_record(monotonic_ns() - m.stamp_ns);
        }
    }
    Ok(Percentiles::of(&round_trips))
}

/// Side a over iceoryx2: send, wait for the reply with `wait`.
fn origin_iox(args: &Args, wait: &WaitPolicy, prefix: &str) -> anyhow::Result<Percentiles> {
    let node = ipc::node("bench-origin")?;
    let outlet =
        Outlet::<Measurement>::open(&node, prefix, topic::MEASUREMENT, Delivery::Overwrite)?;
    let inlet = Inlet::<Command>::open(&node, prefix, topic::COMMAND, Delivery::Overwrite)?;
    await_relays(&node, prefix)?;
    let mut round_trips = ns_histogram();
    let trips = Trips::start(args);
    for k in trips.all() {
        sleep_until(trips.due(k), wait);
        let sent = monotonic_ns();
        outlet.send(trips.measurement(k, sent))?;
        let received = await_reply(&inlet, wait, k, sent + REPLY_TIMEOUT.as_nanos() as u64)?;
        if trips.is_recorded(k) {
            round_trips.saturating_record(received - sent);
        }
    }
    Ok(Percentiles::of(&round_trips))
}

/// Wait for the chain to connect: b and c subscribed.
fn await_relays(node: &Node<ipc::Ipc>, prefix: &str) -> anyhow::Result<()> {
    use iceoryx2::prelude::PortFactory;
    let (_, measurements) =
        ipc::open_topic::<Measurement>(node, prefix, topic::MEASUREMENT, Delivery::Overwrite)?;
    let (_, estimates) =
        ipc::open_topic::<Estimate>(node, prefix, topic::ESTIMATE, Delivery::Overwrite)?;
    let start = monotonic_ns();
    while measurements.dynamic_config().number_of_subscribers() < 1
        || estimates.dynamic_config().number_of_subscribers() < 1
    {
        anyhow::ensure!(
            monotonic_ns() - start < 10_000_000_000,
            "the relays did not connect"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

/// Sleep to `due`; spinning strategies sleep to `prewake` before and spin the rest.
fn sleep_until(due: u64, wait: &WaitPolicy) {
    if wait.strategy == WaitStrategy::Event {
        sleep_until_ns(due);
    } else {
        sleep_until_ns(due.saturating_sub(wait.prewake_ns));
        while monotonic_ns() < due {
            std::hint::spin_loop();
        }
    }
}

/// When the reply to trip `k` arrived.
fn await_reply(
    inlet: &Inlet<Command>,
    wait: &WaitPolicy,
    k: u64,
    deadline: u64,
) -> anyhow::Result<u64> {
    loop {
        while let Some(c) = inlet.try_receive()? {
            if c.seq == k {
                return Ok(monotonic_ns());
            }
        }
        anyhow::ensure!(monotonic_ns() < deadline, "no reply to {k} within 5 s");
        wait.wait_on(inlet, None, deadline)?;
    }
}

/// One configuration's chain: its socket directory and its iceoryx2 prefix,
/// both private to this process.
struct Chain {
    transport: &'static str,
    wait: &'static str,
    dir: PathBuf,
    prefix: String,
}

impl Chain {
    fn new(index: usize, (transport, wait): (&'static str, &'static str)) -> anyhow::Result<Chain> {
        let pid = std::process::id();
        let dir = std::env::temp_dir().join(format!("nbeam-transport-{pid}-{index}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("creating the socket directory {}", dir.display()))?;
        Ok(Chain {
            transport,
            wait,
            dir,
            prefix: format!("nbeam-bench/{pid}-{index}"),
        })
    }

    fn spawn_relay(&self, args: &Args, exe: &Path, role: &str) -> anyhow::Result<Child> {
        Process::new(exe)
            .args(["--role", role, "--transport", self.transport])
            .args(["--wait", self.wait, "--prefix", &self.prefix])
            .arg("--dir")
            .arg(&self.dir)
            .arg("--period-us")
            .arg(args.period_us.to_string())
            .spawn()
            .with_context(|| format!("starting relay {role} ({})", exe.display()))
    }

    /// Start relays c and b, run side a here, and wait for the relays to end
    /// (or end them, if side a failed).
    fn measure(&self, args: &Args, exe: &Path) -> anyhow::Result<Percentiles> {
        let mut relays = Vec::new();
        let result = ["c", "b"]
            .into_iter()
            .try_for_each(|role| {
                relays.push(self.spawn_relay(args, exe, role)?);
                anyhow::Ok(())
            })
            .and_then(|()| self.origin(args));
        for mut relay in relays {
            if result.is_err() {
                let _ = relay.kill();
            }
            let _ = relay.wait();
        }
        result
    }

    fn origin(&self, args: &Args) -> anyhow::Result<Percentiles> {
        least_timer_slack();
        if self.transport == "uds" {
            // Give the relays time to bind their sockets.
            std::thread::sleep(Duration::from_millis(200));
            origin_uds(args, &self.dir)
        } else {
            origin_iox(args, &policy(self.wait), &self.prefix)
        }
    }
}

impl Drop for Chain {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// How many times longer the UDS round trip is than each iceoryx2 one, at
/// p50 and p99, printed and returned.
fn uds_over_iceoryx2(rows: &[Value]) -> serde_json::Map<String, Value> {
    let find = |t: &str, w: &str| {
        rows.iter()
            .find(|r| r["transport"] == t && r["wait"] == w)
            .map(|r| &r["round_trip_us"])
    };
    let mut ratios = serde_json::Map::new();
    let Some(uds) = find("uds", "event") else {
        return ratios;
    };
    for w in ["event", "hybrid", "spin"] {
        let Some(iox) = find("iceoryx2", w) else {
            continue;
        };
        let r = |k: &str| uds[k].as_f64().zip(iox[k].as_f64()).map(|(u, i)| u / i);
        ratios.insert(
            format!("uds_over_iceoryx2_{w}"),
            json!({"p50": r("p50"), "p99": r("p99")}),
        );
        println!(
            "UDS / iceoryx2 {w}: p50 ×{}  p99 ×{}",
            cell(&json!(r("p50")), 2),
            cell(&json!(r("p99")), 2)
        );
    }
    ratios
}

fn run(args: &Args) -> anyhow::Result<()> {
    create_parent(&args.out)?;
    let exe = std::env::current_exe().context("locating this program to start the relays")?;
    println!(
        "{:>9} {:>7} | {:>8} {:>8} {:>8} {:>9}  (round trip a→b→c→a, µs, period {} µs)",
        "transport", "wait", "p50", "p99", "p99.9", "max", args.period_us
    );
    let mut rows = Vec::new();
    for (i, config) in CONFIGS.into_iter().enumerate() {
        let (transport, wait) = config;
        let p = Chain::new(i, config)?.measure(args, &exe)?;
        println!(
            "{:>9} {:>7} | {:>8.1} {:>8.1} {:>8.1} {:>9.1}",
            transport, wait, p.p50, p.p99, p.p999, p.max
        );
        rows.push(json!({"transport": transport, "wait": wait, "round_trip_us": p}));
    }
    let ratios = uds_over_iceoryx2(&rows);
    let result = json!({
        "bench": "transport",
        "machine": machine(),
        "n": args.n,
        "period_us": args.period_us,
        "runs": rows,
        "ratios": ratios,
    });
    write_results(&args.out, &result)
}

fn main() -> ExitCode {
    ipc::quiet_logging();
    let args = Args::parse();
    let result = if args.role.is_some() {
        child(&args)
    } else {
        run(&args)
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("transport_bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}
