//! A three-hop chain a → b → c → a with the pipeline's sample types, over
//! iceoryx2 (event, spin, hybrid) and over Unix datagram sockets, in one run,
//! so the advantage is a measured ratio. `a` sends every `--period-us` on an
//! absolute schedule and records the round trip.
//!
//! `transport_bench [--n 20000] [--period-us 1000] [--json FILE]`

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, ExitCode};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use serde_json::{json, Value};

use nbeam_benches::{cell, machine};
use nbeam_shared::clock::{monotonic_ns, sleep_until_ns};
use nbeam_shared::config::WaitStrategy;
use nbeam_shared::ipc::{self, topic, Delivery, Inlet, Outlet};
use nbeam_shared::node::{ns_histogram, Percentiles};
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
    #[arg(long, default_value = "transport_bench.json")]
    json: PathBuf,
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

const WARMUP: u64 = 200;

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

fn slack() {
    // SAFETY: prctl with an integer argument.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
}

fn as_bytes<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: the samples are #[repr(C)] plain data without padding holes
    // that matter to the receiver, which reads them back as the same type.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), std::mem::size_of::<T>()) }
}

fn from_bytes<T: Copy + Default>(b: &[u8]) -> T {
    let mut v = T::default();
    let n = b.len().min(std::mem::size_of::<T>());
    // SAFETY: copies at most size_of::<T>() bytes into a plain-data T.
    unsafe { std::ptr::copy_nonoverlapping(b.as_ptr(), (&mut v as *mut T).cast::<u8>(), n) };
    v
}

/// Stage b or c over iceoryx2: forward each sample to the next hop.
fn relay_iox<I, O>(
    prefix: &str,
    input: &str,
    output: &str,
    wait: &WaitPolicy,
    map: impl Fn(&I) -> O,
    end: impl Fn(&I) -> bool,
    period_ns: u64,
) -> anyhow::Result<()>
where
    I: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static + Stamped,
    O: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + Copy + 'static,
{
    let node = ipc::node("bench-relay")?;
    let inlet = Inlet::<I>::open(&node, prefix, input, Delivery::Overwrite)?;
    let outlet = Outlet::<O>::open(&node, prefix, output, Delivery::Overwrite)?;
    let mut due = None;
    loop {
        wait.wait(
            inlet.listener(),
            || inlet.has_samples(),
            || inlet.drain(),
            due,
            monotonic_ns() + 10_000_000_000,
        )?;
        while let Some(s) = inlet.try_receive()? {
            outlet.send(map(&s))?;
            if end(&s) {
                return Ok(());
            }
            due = Some(s.stamp() + period_ns);
        }
    }
}

trait Stamped {
    fn stamp(&self) -> u64;
}
impl Stamped for Measurement {
    fn stamp(&self) -> u64 {
        self.stamp_ns
    }
}
impl Stamped for Estimate {
    fn stamp(&self) -> u64 {
        self.stamp_ns
    }
}
impl Stamped for Command {
    fn stamp(&self) -> u64 {
        self.stamp_ns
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

fn child(args: &Args) -> anyhow::Result<()> {
    slack();
    let role = args.role.as_deref().unwrap_or("");
    let transport = args.transport.as_deref().unwrap_or("iceoryx2");
    let wait = policy(args.wait.as_deref().unwrap_or("event"));
    let period_ns = args.period_us * 1000;
    if transport == "uds" {
        let dir = args.dir.clone().context("--dir")?;
        let sock = UnixDatagram::bind(dir.join(format!("{role}.sock")))?;
        let next = dir.join(if role == "b" { "c.sock" } else { "a.sock" });
        let mut buf = [0u8; 128];
        loop {
            let n = sock.recv(&mut buf)?;
            let (out, end): (Vec<u8>, bool) = if role == "b" {
                let m: Measurement = from_bytes(&buf[..n]);
                (as_bytes(&to_estimate(&m)).to_vec(), m.flags & FLAG_END != 0)
            } else {
                let e: Estimate = from_bytes(&buf[..n]);
                (as_bytes(&to_command(&e)).to_vec(), e.flags & FLAG_END != 0)
            };
            while sock.send_to(&out, &next).is_err() {
                std::thread::sleep(Duration::from_millis(1));
            }
            if end {
                return Ok(());
            }
        }
    }
    let prefix = args.prefix.clone().context("--prefix")?;
    let end_m = |m: &Measurement| m.flags & FLAG_END != 0;
    let end_e = |e: &Estimate| e.flags & FLAG_END != 0;
    match role {
        "b" => relay_iox(
            &prefix,
            topic::MEASUREMENT,
            topic::ESTIMATE,
            &wait,
            to_estimate,
            end_m,
            period_ns,
        ),
        _ => relay_iox(
            &prefix,
            topic::ESTIMATE,
            topic::COMMAND,
            &wait,
            to_command,
            end_e,
            period_ns,
        ),
    }
}

/// Side a: send, wait for the reply, record the round trip.
fn origin(
    args: &Args,
    transport: &str,
    wait_name: &str,
    dir: &Path,
    prefix: &str,
) -> anyhow::Result<Percentiles> {
    slack();
    let wait = policy(wait_name);
    let period = args.period_us * 1000;
    let mut hist = ns_histogram();
    let total = WARMUP + args.n;
    if transport == "uds" {
        let sock = UnixDatagram::bind(dir.join("a.sock"))?;
        sock.set_read_timeout(Some(Duration::from_secs(5)))?;
        let b = dir.join("b.sock");
        let mut buf = [0u8; 128];
        let t0 = monotonic_ns() + 50_000_000;
        for k in 0..=total {
            sleep_until_ns(t0 + k * period);
            let m = Measurement {
                seq: k,
                stamp_ns: monotonic_ns(),
                flags: if k == total { FLAG_END } else { 0 },
                ..Measurement::default()
            };
            let sent = m.stamp_ns;
            while sock.send_to(as_bytes(&m), &b).is_err() {
                std::thread::sleep(Duration::from_millis(1));
            }
            let n = sock.recv(&mut buf).context("no reply within 5 s")?;
            let c: Command = from_bytes(&buf[..n]);
            if k >= WARMUP && k < total && c.seq == k {
                hist.saturating_record(monotonic_ns() - sent);
            }
        }
        return Ok(Percentiles::of(&hist));
    }
    let node = ipc::node("bench-origin")?;
    let outlet =
        Outlet::<Measurement>::open(&node, prefix, topic::MEASUREMENT, Delivery::Overwrite)?;
    let inlet = Inlet::<Command>::open(&node, prefix, topic::COMMAND, Delivery::Overwrite)?;
    // Wait for the chain to connect: b and c subscribe.
    let (_, svc) =
        ipc::open_topic::<Measurement>(&node, prefix, topic::MEASUREMENT, Delivery::Overwrite)?;
    let (_, est) =
        ipc::open_topic::<Estimate>(&node, prefix, topic::ESTIMATE, Delivery::Overwrite)?;
    use iceoryx2::prelude::PortFactory;
    let start = monotonic_ns();
    while svc.dynamic_config().number_of_subscribers() < 1
        || est.dynamic_config().number_of_subscribers() < 1
    {
        anyhow::ensure!(
            monotonic_ns() - start < 10_000_000_000,
            "the relays did not connect"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let t0 = monotonic_ns() + 50_000_000;
    for k in 0..=total {
        let due = t0 + k * period;
        if wait.strategy == WaitStrategy::Event {
            sleep_until_ns(due);
        } else {
            sleep_until_ns(due.saturating_sub(wait.prewake_ns));
            while monotonic_ns() < due {
                std::hint::spin_loop();
            }
        }
        let sent = monotonic_ns();
        outlet.send(Measurement {
            seq: k,
            stamp_ns: sent,
            flags: if k == total { FLAG_END } else { 0 },
            ..Measurement::default()
        })?;
        let deadline = sent + 5_000_000_000;
        'reply: loop {
            while let Some(c) = inlet.try_receive()? {
                if c.seq == k {
                    if k >= WARMUP && k < total {
                        hist.saturating_record(monotonic_ns() - sent);
                    }
                    break 'reply;
                }
            }
            anyhow::ensure!(monotonic_ns() < deadline, "no reply to {k} within 5 s");
            wait.wait(
                inlet.listener(),
                || inlet.has_samples(),
                || inlet.drain(),
                None,
                deadline,
            )?;
        }
    }
    Ok(Percentiles::of(&hist))
}

fn run(args: &Args) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    let configs = [
        ("iceoryx2", "event"),
        ("iceoryx2", "hybrid"),
        ("iceoryx2", "spin"),
        ("uds", "event"),
    ];
    let mut rows = Vec::new();
    println!(
        "{:>9} {:>7} | {:>8} {:>8} {:>8} {:>9}  (round trip a→b→c→a, µs, period {} µs)",
        "transport", "wait", "p50", "p99", "p99.9", "max", args.period_us
    );
    for (i, (transport, wait)) in configs.iter().enumerate() {
        let dir = std::env::temp_dir().join(format!("nbeam-transport-{}-{i}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        let prefix = format!("nbeam-bench/{}-{i}", std::process::id());
        let mut children = Vec::new();
        for role in ["c", "b"] {
            children.push(
                Process::new(&exe)
                    .args([
                        "--role",
                        role,
                        "--transport",
                        transport,
                        "--wait",
                        wait,
                        "--prefix",
                        &prefix,
                    ])
                    .arg("--dir")
                    .arg(&dir)
                    .arg("--period-us")
                    .arg(args.period_us.to_string())
                    .spawn()
                    .context("starting a relay")?,
            );
        }
        if *transport == "uds" {
            std::thread::sleep(Duration::from_millis(200));
        }
        let result = origin(args, transport, wait, &dir, &prefix);
        for mut c in children {
            let _ = c.wait();
        }
        let _ = std::fs::remove_dir_all(&dir);
        let p = result?;
        println!(
            "{:>9} {:>7} | {:>8.1} {:>8.1} {:>8.1} {:>9.1}",
            transport, wait, p.p50, p.p99, p.p999, p.max
        );
        rows.push(json!({"transport": transport, "wait": wait, "round_trip_us": p}));
    }
    let find = |t: &str, w: &str| {
        rows.iter()
            .find(|r| r["transport"] == t && r["wait"] == w)
            .map(|r| r["round_trip_us"].clone())
    };
    let mut ratios = serde_json::Map::new();
    if let Some(uds) = find("uds", "event") {
        for w in ["event", "hybrid", "spin"] {
            if let Some(iox) = find("iceoryx2", w) {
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
        }
    }
    let result: Value = json!({"bench": "transport", "machine": machine(), "n": args.n, "period_us": args.period_us, "runs": rows, "ratios": ratios});
    std::fs::write(&args.json, serde_json::to_string_pretty(&result)?)
        .with_context(|| format!("writing {}", args.json.display()))?;
    println!("results written to {}", args.json.display());
    Ok(())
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
