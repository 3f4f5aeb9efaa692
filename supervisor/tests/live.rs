//! The live stream, seen by a client of its own (tests/live/foxglove_client.py,
//! written from the Foxglove WebSocket protocol's specification): during a
//! real-time run it receives the measurements, decodes them with the
//! advertised schema, and finds them equal to those logged; a client that
//! asks for every tenth gets every tenth; a client that stops reading for
//! 5 s has its overflow dropped and counted and costs the loop no sample.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{exclusive, spawn_run, wait_json, Scratch};
use serde_json::Value;

/// A port on loopback that nothing listens on now.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port on loopback")
}

/// The client, started now against `url` with `args`; it retries until the
/// server listens.
fn client(python: &str, url: &str, args: &[&str]) -> std::thread::JoinHandle<Output> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/live/foxglove_client.py");
    let mut cmd = Command::new(python);
    cmd.arg(script).arg(url).args(args);
    std::thread::spawn(move || cmd.output().expect("the client runs"))
}

/// The client's JSON report; panics with its stderr when it failed.
fn report_of(name: &str, out: &Output) -> Value {
    assert!(
        out.status.success(),
        "{name} client failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{name} client: {e}"))
}

/// The `seq`s of a client's messages, in arrival order.
fn seqs(report: &Value) -> Vec<u64> {
    report["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .map(|m| m["fields"]["seq"].as_u64().expect("seq"))
        .collect()
}

/// A float the client printed (`null` for NaN) equals the logged one bit
/// for bit.
fn same(got: &Value, want: f64) -> bool {
    match got.as_f64() {
        Some(x) => x.to_bits() == want.to_bits(),
        None => got.is_null() && want.is_nan(),
    }
}

#[test]
fn foxglove_clients_get_the_logged_measurements_and_a_stalled_one_costs_the_loop_nothing() {
    let Some(python) = nbeam_testkit::python::interpreter(&common::workspace()) else {
        panic!("the live-stream test needs Python 3 (python3 -m venv)");
    };
    let _machine = exclusive();
    let scratch = Scratch::new("live");
    let addr = format!("127.0.0.1:{}", free_port());
    let url = format!("ws://{addr}/");
    // A backlog shorter than the stall (1 s of measurements against 5 s),
    // so that the stalled client's queue overflows, and long enough that
    // the clients that read never fill theirs.
    let config = common::config_with(
        &scratch.0,
        "live.toml",
        "../configs/paper-7.3-adaptive.toml",
        "[pipeline.live]\nbacklog = 1000\n",
    );
    let run = spawn_run(
        scratch.path(),
        &[&config, "--duration", "9", "--live", &addr, "--no-report"],
    );
    let full = client(&python, &url, &["--seconds", "2"]);
    let tenth = client(&python, &format!("{url}?every=10"), &["--seconds", "2"]);
    let stalled = client(
        &python,
        &url,
        &[
            "--seconds",
            "6.5",
            "--stall-after",
            "0.5",
            "--stall-for",
            "5",
        ],
    );
    let health = client(&python, &url, &["--topic", "health", "--seconds", "2.5"]);
    let (full, tenth, stalled, health) = (
        full.join().expect("client thread"),
        tenth.join().expect("client thread"),
        stalled.join().expect("client thread"),
        health.join().expect("client thread"),
    );
    let f = wait_json(run);
    let s = &f.summary;
    assert_eq!(f.code, Some(0), "{s:#}\n{}", f.stderr);
    assert_eq!(s["pipeline"]["samples_lost"], 0, "{s:#}");

    let full = report_of("full-rate", &full);
    let tenth = report_of("decimated", &tenth);
    let stalled = report_of("stalled", &stalled);
    let health = report_of("health", &health);
    assert_eq!(
        full["advertised"],
        serde_json::json!(["command", "estimate", "health", "measurement", "truth"])
    );
    // Each process's health report, about once a second, decoded with the
    // advertised schema.
    let mut roles: Vec<u64> = health["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .filter(|m| m["fields"]["handled"].as_u64() > Some(0))
        .map(|m| m["fields"]["role"].as_u64().expect("role"))
        .collect();
    roles.sort_unstable();
    roles.dedup();
    assert_eq!(roles, [0, 1, 2, 3], "{health:#}");
    assert_eq!(full["server_info"]["metadata"]["mode"], "realtime");

    // At least 90 % of 2 s at 1 kHz, in order and without a gap (a client
    // that keeps up loses nothing).
    let got = seqs(&full);
    assert!(got.len() >= 1800, "{} measurements in 2 s", got.len());
    assert!(
        got.windows(2).all(|w| w[1] == w[0] + 1),
        "gaps in {:?}..",
        &got[..10]
    );
    // Every 10th, at the decimated rate.
    let got10 = seqs(&tenth);
    assert!(got10.len() >= 180, "{} decimated measurements", got10.len());
    assert!(got10.windows(2).all(|w| w[1] == w[0] + 10), "{got10:?}");

    // What the clients decoded is what was logged, bit for bit.
    let dir = PathBuf::from(s["run_dir"].as_str().expect("run_dir"));
    let log = common::logged(&dir);
    for m in full["messages"].as_array().expect("messages") {
        let fields = &m["fields"];
        let seq = fields["seq"].as_u64().expect("seq");
        let logged = log
            .measurements
            .iter()
            .find(|x| x.seq == seq)
            .unwrap_or_else(|| panic!("measurement {seq} streamed but not logged"));
        assert_eq!(fields["stamp_ns"], logged.stamp_ns, "{seq}");
        assert_eq!(m["log_time"], logged.stamp_ns, "{seq}: the frame's time");
        assert_eq!(fields["flags"], logged.flags, "{seq}");
        let floats = [
            (&fields["t"], logged.t),
            (&fields["y"], logged.y),
            (&fields["x_measured"][0], logged.x_measured[0]),
            (&fields["x_measured"][1], logged.x_measured[1]),
            (&fields["u_applied"], logged.u_applied),
        ];
        for (got, want) in floats {
            assert!(same(got, want), "measurement {seq}: {got} != {want:?}");
        }
    }

    // The stalled client got what its queue held and what came after; the
    // logger's report says what it was sent and what was dropped for it.
    let logger: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("logger.report.json")).expect("logger report"),
    )
    .expect("logger report is JSON");
    let clients = logger["live"]["clients"].as_array().expect("live clients");
    assert_eq!(clients.len(), 4, "{:#}", logger["live"]);
    let stalled_seqs = seqs(&stalled);
    eprintln!(
        "live: full {} msgs, every 10th {} msgs, stalled client {} msgs; server {:#}; misses {}",
        got.len(),
        got10.len(),
        stalled_seqs.len(),
        logger["live"],
        s["pipeline"]["deadline_misses"]
    );
    assert!(
        stalled_seqs.windows(2).all(|w| w[1] > w[0]),
        "in order, whatever was dropped"
    );
    // Its overflow was dropped and counted, and shows as a gap in what it
    // got; the clients that kept reading lost nothing.
    let by_dropped: Vec<u64> = clients
        .iter()
        .map(|c| c["dropped"].as_u64().expect("dropped"))
        .collect();
    assert_eq!(
        by_dropped.iter().filter(|&&d| d > 0).count(),
        1,
        "only the stalled client drops: {by_dropped:?}"
    );
    let gaps: u64 = stalled_seqs.windows(2).map(|w| w[1] - w[0] - 1).sum();
    assert!(gaps > 0, "the stalled client saw every sample");
    for c in clients {
        assert_eq!(c["rejected"], 0, "{c}");
    }
}

#[test]
fn a_client_that_offers_no_foxglove_subprotocol_or_a_bad_request_is_refused() {
    let Some(python) = nbeam_testkit::python::interpreter(&common::workspace()) else {
        panic!("the live-stream test needs Python 3 (python3 -m venv)");
    };
    let _machine = exclusive();
    let scratch = Scratch::new("live-refused");
    let addr = format!("127.0.0.1:{}", free_port());
    let config = "../configs/paper-7.3-adaptive.toml";
    let run = spawn_run(
        scratch.path(),
        &[config, "--duration", "3", "--live", &addr, "--no-report"],
    );
    // A client of the wrong protocol, then one that sends what the server
    // does not accept: each is answered, counted, and the run goes on.
    let probe = format!(
        r#"
import asyncio, json, sys, time, websockets
async def main():
    url = "ws://{addr}/"
    for _ in range(400):
        try:
            async with websockets.connect(url, subprotocols=["chat"]) as ws:
                print("accepted a chat client"); sys.exit(1)
        except websockets.exceptions.InvalidStatus as e:
            assert e.response.status_code == 400, e.response.status_code
            break
        except OSError:
            time.sleep(0.05)
    async with websockets.connect(url, subprotocols=["foxglove.websocket.v1"]) as ws:
        await ws.recv(); await ws.recv()
        await ws.send(json.dumps({{"op": "subscribe", "subscriptions": [{{"id": 1, "channelId": 99}}]}}))
        await ws.send("{{not json")
        await ws.send(b"\x01binary")
        levels = []
        while len(levels) < 3:
            m = await asyncio.wait_for(ws.recv(), 5)
            if isinstance(m, str) and json.loads(m)["op"] == "status":
                levels.append(json.loads(m)["level"])
        # A message beyond the server's limit ends the connection.
        await ws.send("x" * 100_000)
        try:
            while True:
                await asyncio.wait_for(ws.recv(), 5)
        except websockets.exceptions.ConnectionClosed:
            pass
        print(json.dumps(levels))
asyncio.run(main())
"#
    );
    let out = Command::new(&python)
        .args(["-c", &probe])
        .output()
        .expect("probe runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), "[2, 2, 2]");
    let f = wait_json(run);
    assert_eq!(f.code, Some(0), "{:#}", f.summary);
    let dir = PathBuf::from(f.summary["run_dir"].as_str().expect("run_dir"));
    let logger: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("logger.report.json")).expect("logger report"),
    )
    .expect("JSON");
    let live = &logger["live"];
    assert!(live["refused"].as_u64().expect("refused") >= 1, "{live:#}");
    let rejected: u64 = live["clients"]
        .as_array()
        .expect("clients")
        .iter()
        .map(|c| c["rejected"].as_u64().expect("rejected"))
        .sum();
    assert_eq!(rejected, 3, "{live:#}");
}
