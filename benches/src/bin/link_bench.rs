//! `link_bench`: the loop across two hosts on one machine. It brings up two
//! network namespaces joined by a veth pair (each side with its own shared
//! memory), starts `supervisor agent` on the rig, runs the scenario with
//! the plant there and the rest on the operator's side under each link
//! configuration (none, then a one-way delay, jitter and loss on both
//! sides' delay lines), beside the same scenario on one host and plain
//! Zenoh's round trip on the same link, prints a table, writes
//! `{"rows": [...]}` and the delay study's figure, and takes it all down.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, ensure, Context};
use clap::{Parser, Subcommand};
use serde_json::{json, Value};

use nbeam_benches::link::figure;
use nbeam_benches::link::rows::{row, LinkConfig};
use nbeam_benches::{cell, machine};
use nbeam_testkit::two_hosts::{Side, TwoHosts};

#[derive(Parser)]
#[command(name = "link_bench")]
struct Args {
    #[command(subcommand)]
    part: Option<Part>,
    /// The scenario (default: the paper's 7.2, saturated TSMC).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Seconds of each run.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// One-way delays (ms) of the study, each on both crossings.
    #[arg(long, value_delimiter = ',', default_value = "0,0.1,0.25,0.5,1")]
    delays: Vec<f64>,
    /// The jitter row: `DELAY:JITTER` in ms (none: `--jitter ''`).
    #[arg(long, default_value = "0.1:0.25")]
    jitter: String,
    /// The loss row's percent on each side (0: none).
    #[arg(long, default_value_t = 1.0)]
    loss: f64,
    /// Interleaved rounds of every row.
    #[arg(long, default_value_t = 1)]
    rounds: usize,
    /// Pings of the plain Zenoh round trip (one a millisecond).
    #[arg(long, default_value_t = 3000)]
    pings: u64,
    /// Write the results here as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw the delay study's figure here (PNG).
    #[arg(long)]
    figure: Option<PathBuf>,
    /// iceoryx2's Zenoh tunnel (`iox2-link-tunnel-zenoh`, from the crate
    /// `iceoryx2-integrations-zenoh-link-tunnel-cli` 0.10.0): also time an
    /// iceoryx2 ping-pong through one tunnel on each side of the same link.
    #[arg(long, value_name = "PATH")]
    tunnel: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Part {
    /// The rig's agent (run inside the rig's namespace).
    #[command(hide = true)]
    Agent { config: PathBuf },
    /// One run as the leader; prints its summary as JSON.
    #[command(hide = true)]
    Lead {
        scenario: PathBuf,
        #[arg(long)]
        duration: f64,
        #[arg(long)]
        out: PathBuf,
    },
    #[command(hide = true)]
    Pong { listen: String },
    #[command(hide = true)]
    Ping { connect: String, count: u64 },
    #[command(hide = true)]
    IoxPong,
    #[command(hide = true)]
    IoxPing { count: u64 },
}

const RIG_ENDPOINT: &str = "tcp/10.77.0.1:7447";
const PONG_ENDPOINT: &str = "tcp/10.77.0.1:7448";
const TUNNEL_ENDPOINT: &str = "tcp/10.77.0.1:7449";
/// The tunnel's options: as measured best on loopback (`--reactive` alone
/// never discovers; the default 100 ms poll loses most pings).
const TUNNEL_OPTIONS: &str = "--reactive --poll 1 --allow 'nbeam-bench/*'";

fn lead(scenario: &Path, duration: f64, out: &Path) -> anyhow::Result<()> {
    let s = nbeam_shared::Scenario::load(scenario)?;
    let options = nbeam_supervisor::pipeline::RunOptions {
        mode: None,
        duration: Some(duration),
        out: out.to_path_buf(),
        progress: false,
        live: None,
    };
    let outcome = nbeam_supervisor::pipeline::run(&s, &options)?;
    println!("{}", outcome.summary.to_json_pretty()?);
    Ok(())
}

/// The pair, the agent and the pong, taken down when dropped.
struct Bench {
    hosts: TwoHosts,
    name: String,
    dir: PathBuf,
    children: Vec<Child>,
}

impl Drop for Bench {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn exe() -> anyhow::Result<String> {
    Ok(std::env::current_exe()
        .context("locating link_bench")?
        .display()
        .to_string())
}

impl Bench {
    fn up() -> anyhow::Result<Bench> {
        // SAFETY: geteuid has no preconditions.
        ensure!(
            unsafe { libc::geteuid() } == 0,
            "link_bench needs root (network namespaces)"
        );
        let name = format!("lb{}", std::process::id() % 100_000);
        let dir = std::env::temp_dir().join(format!("nbeam-link-bench-{}", std::process::id()));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let hosts = TwoHosts::up(&name, &[]);
        let mut b = Bench {
            hosts,
            name,
            dir,
            children: Vec::new(),
        };
        let agent_file = b.dir.join("agent.toml");
        std::fs::write(
            &agent_file,
            format!(
                "host = \"rig\"\nlisten = [\"{RIG_ENDPOINT}\"]\nruns = \"{}\"\n[roles.plant]\n",
                b.dir.join("rig-runs").display()
            ),
        )?;
        let log = b.dir.join("agent.log");
        let file = std::fs::File::create(&log)?;
        let agent = b
            .hosts
            .command(
                Side::Rig,
                &exe()?,
                &["agent", &agent_file.display().to_string()],
            )
            .stdout(file.try_clone()?)
            .stderr(file)
            .spawn()
            .context("starting the agent on the rig")?;
        b.children.push(agent);
        let pong = b
            .hosts
            .command(Side::Rig, &exe()?, &["pong", PONG_ENDPOINT])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting the pong on the rig")?;
        b.children.push(pong);
        let t0 = Instant::now();
        while !std::fs::read_to_string(&log)
            .unwrap_or_default()
            .contains("listening on")
        {
            ensure!(
                t0.elapsed() < Duration::from_secs(10),
                "the agent did not start: see {}",
                log.display()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(b)
    }

    /// One run on the operator's side; its summary.
    fn lead(&self, scenario: &Path, duration: f64) -> anyhow::Result<Value> {
        let out = self
            .hosts
            .command(
                Side::Op,
                &exe()?,
                &[
                    "lead",
                    &scenario.display().to_string(),
                    "--duration",
                    &duration.to_string(),
                    "--out",
                    &self.dir.join("runs").display().to_string(),
                ],
            )
            .stderr(Stdio::inherit())
            .output()
            .context("running the leader")?;
        serde_json::from_slice(&out.stdout)
            .map_err(|e| anyhow!("the leader printed no summary ({e}); status {}", out.status))
    }

    fn ping(&self, count: u64) -> anyhow::Result<Value> {
        let out = self
            .hosts
            .command(
                Side::Op,
                &exe()?,
                &["ping", PONG_ENDPOINT, &count.to_string()],
            )
            .stderr(Stdio::inherit())
            .output()
            .context("running the ping")?;
        serde_json::from_slice(&out.stdout).map_err(|e| anyhow!("the ping printed no result ({e})"))
    }

    /// An iceoryx2 ping-pong through one tunnel on each side. Each side's
    /// tunnel and its end of the ping-pong share one shell, so one
    /// `/dev/shm`.
    fn tunnel_ping(&self, tunnel: &Path, count: u64) -> anyhow::Result<Value> {
        let conf = |side: &str, endpoints: &str| -> anyhow::Result<PathBuf> {
            let path = self.dir.join(format!("tunnel-{side}.json5"));
            std::fs::write(
                &path,
                format!("{{ mode: \"peer\", {endpoints}, scouting: {{ multicast: {{ enabled: false }} }} }}"),
            )?;
            Ok(path)
        };
        let rig = conf(
            "rig",
            &format!("listen: {{ endpoints: [\"{TUNNEL_ENDPOINT}\"] }}"),
        )?;
        let op = conf(
            "op",
            &format!("connect: {{ endpoints: [\"{TUNNEL_ENDPOINT}\"] }}"),
        )?;
        let t = tunnel.display();
        let me = exe()?;
        let mut pong = self
            .hosts
            .command(
                Side::Rig,
                "sh",
                &[
                    "-c",
                    &format!(
                        "{t} -z {} {TUNNEL_OPTIONS} & tunnel=$!; {me} iox-pong & pong=$!; \
                         trap 'kill $tunnel $pong; exit 0' TERM; wait $pong",
                        rig.display()
                    ),
                ],
            )
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .context("starting the rig's tunnel")?;
        let out = self
            .hosts
            .command(
                Side::Op,
                "sh",
                &["-c", &format!("{t} -z {} {TUNNEL_OPTIONS} >/dev/null 2>&1 & tunnel=$!; {me} iox-ping {count}; rc=$?; kill $tunnel; exit $rc", op.display())],
            )
            .stderr(Stdio::inherit())
            .output()
            .context("running the ping through the tunnel")?;
        // The rig's shell stops its tunnel and its pong on SIGTERM.
        // SAFETY: kill(2) of a child this process started.
        unsafe {
            libc::kill(pong.id() as libc::pid_t, libc::SIGTERM);
        }
        let _ = pong.wait();
        serde_json::from_slice(&out.stdout).map_err(|e| {
            anyhow!(
                "the tunnel's ping printed no result ({e}); status {}",
                out.status
            )
        })
    }

    /// Take everything down and check nothing is left: namespaces, the
    /// veth pair, the processes this bench started, and shared memory on
    /// the machine (each side's was a tmpfs that goes with its namespace).
    fn down(self, shm_before: &std::collections::BTreeSet<String>) -> anyhow::Result<Value> {
        let name = self.name.clone();
        let dir = self.dir.display().to_string();
        drop(self);
        let me = exe()?;
        let processes: Vec<String> = std::fs::read_dir("/proc")?
            .flatten()
            .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
            .map(|b| String::from_utf8_lossy(&b).replace('\0', " "))
            .filter(|c| {
                c.contains(&dir)
                    || (c.starts_with(&me)
                        && (c.contains(" agent ")
                            || c.contains(" pong ")
                            || c.contains("iox-pong")))
            })
            .collect();
        let shm_left: Vec<String> = shm_files().difference(shm_before).cloned().collect();
        ensure!(processes.is_empty(), "processes left behind: {processes:?}");
        ensure!(
            shm_left.is_empty(),
            "shared memory left in /dev/shm: {shm_left:?}"
        );
        let netns = Command::new("ip").args(["netns", "list"]).output()?;
        let left_ns = String::from_utf8_lossy(&netns.stdout).contains(&name);
        let link = Command::new("ip")
            .args(["link", "show", &format!("{name}r")])
            .output()?;
        let left_link = link.status.success();
        ensure!(
            !left_ns && !left_link,
            "left behind: namespaces {left_ns}, veth {left_link}"
        );
        Ok(
            json!({"namespaces_left": false, "veth_left": false, "processes_left": 0, "shared_memory_left": 0}),
        )
    }
}

fn shm_files() -> std::collections::BTreeSet<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .collect()
        })
        .unwrap_or_default()
}

fn configs(args: &Args) -> anyhow::Result<Vec<LinkConfig>> {
    let mut c = vec![LinkConfig::ONE_HOST];
    c.extend(args.delays.iter().map(|&d| LinkConfig::across(d, 0.0, 0.0)));
    if !args.jitter.is_empty() {
        let (d, j) = args
            .jitter
            .split_once(':')
            .ok_or_else(|| anyhow!("--jitter is DELAY:JITTER in ms, e.g. 0.1:0.25"))?;
        let num = |s: &str| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| anyhow!("--jitter: `{s}` is not a number"))
        };
        c.push(LinkConfig::across(num(d)?, num(j)?, 0.0));
    }
    if args.loss > 0.0 {
        c.push(LinkConfig::across(0.0, 0.0, args.loss));
    }
    Ok(c)
}

fn print_row(r: &Value) {
    let l = &r["loop_latency_us"];
    println!(
        "{:<44} {:>8} {:>8} {:>8} {:>9} | lost {:>3} misses {:>5} safe {:>5} | t_s {:>7} ey_inf {:>7} | link p50 {:>7}",
        r["config"].as_str().unwrap_or("?"),
        cell(&l["p50"], 1),
        cell(&l["p99"], 1),
        cell(&l["p999"], 1),
        cell(&l["max"], 1),
        r["samples_lost"],
        r["deadline_misses"],
        r["safe_command_periods"],
        cell(&r["settling_time"], 3),
        cell(&r["ey_inf"], 4),
        cell(&r["link_us"]["p50"], 1),
    );
}

fn print_ping(label: &str, what: &str, p: &Value) {
    let rt = &p["round_trip_us"];
    println!(
        "{label:<44} {:>8} {:>8} {:>8} {:>9}   ({} of {} back; round trip, {what})",
        cell(&rt["p50"], 1),
        cell(&rt["p99"], 1),
        cell(&rt["p999"], 1),
        cell(&rt["max"], 1),
        p["back"],
        p["sent"]
    );
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
    }
}

/// Two hosts without delay over one host, per percentile, median over rounds.
fn ratios(rows: &[Value], rounds: usize) -> Value {
    let q = |config: &str, round: usize, p: &str| {
        rows.iter()
            .find(|r| r["config"] == config && r["round"] == round)
            .and_then(|r| r["loop_latency_us"][p].as_f64())
    };
    let mut out = serde_json::Map::new();
    for p in ["p50", "p99", "p999"] {
        let per_round: Vec<f64> = (0..rounds)
            .filter_map(|k| Some(q("two hosts, delay 0 ms", k, p)? / q("one host", k, p)?))
            .collect();
        out.insert(p.to_string(), json!(median(per_round)));
    }
    Value::Object(out)
}

fn run(args: &Args) -> anyhow::Result<()> {
    let base_path = args.scenario.clone().unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/paper-7.2-tsmc-saturated.toml")
    });
    let base = std::fs::read_to_string(&base_path)
        .with_context(|| format!("reading {}", base_path.display()))?;
    let configs = configs(args)?;
    let shm_before = shm_files();
    let bench = Bench::up()?;
    println!(
        "{:<44} {:>8} {:>8} {:>8} {:>9}   loop latency µs p50 / p99 / p99.9 / max",
        "configuration", "p50", "p99", "p99.9", "max"
    );
    let mut rows = Vec::new();
    let mut failed = 0;
    for round in 0..args.rounds {
        for (i, c) in configs.iter().enumerate() {
            let path = bench.dir.join(format!("scenario-{round}-{i}.toml"));
            std::fs::write(
                &path,
                c.scenario(&base, "10.77.0.1", 1000 * round as u64 + 2 * i as u64),
            )?;
            match bench.lead(&path, args.duration) {
                Ok(summary) => {
                    let r = row(c, round, &summary);
                    print_row(&r);
                    rows.push(r);
                }
                Err(e) => {
                    failed += 1;
                    eprintln!("link_bench: {}: {e:#}", c.label());
                    rows.push(
                        json!({"config": c.label(), "round": round, "error": format!("{e:#}")}),
                    );
                }
            }
        }
        let mut record =
            |config: &str, label: &str, what: &str, measured: anyhow::Result<Value>| match measured
            {
                Ok(p) => {
                    print_ping(label, what, &p);
                    rows.push(json!({"config": config, "round": round, "ping": p}));
                }
                Err(e) => {
                    failed += 1;
                    eprintln!("link_bench: {config}: {e:#}");
                }
            };
        record(
            "zenoh ping-pong",
            "plain Zenoh ping-pong, same link",
            "8 bytes",
            bench.ping(args.pings),
        );
        if let Some(t) = &args.tunnel {
            record(
                "iceoryx2 tunnel ping-pong",
                "iceoryx2 tunnel ping-pong, same link",
                "iceoryx2 through a tunnel each side",
                bench.tunnel_ping(t, args.pings),
            );
        }
    }
    if let Some(path) = &args.figure {
        let traces: Vec<figure::Trace> = rows
            .iter()
            .filter(|r| r["round"] == 0 && r["jitter_ms"] == 0.0 && r["loss_pct"] == 0.0)
            .filter_map(|r| {
                let dir = PathBuf::from(r["run_dir"].as_str()?);
                figure::trace(r["config"].as_str()?.to_string(), &dir).ok()
            })
            .collect();
        figure::draw(path, &traces, 2e-5)?;
        println!("wrote {}", path.display());
    }
    let ratio = ratios(&rows, args.rounds);
    println!("two hosts (no added delay) / one host, loop latency: {ratio}");
    let teardown = bench.down(&shm_before)?;
    let result = json!({"bench": "link", "machine": machine(), "rows": rows, "ratio_two_hosts_over_one": ratio, "teardown": teardown});
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&result)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if failed > 0 {
        bail!("{failed} rows failed (their reasons are above and in the JSON)");
    }
    Ok(())
}

fn main() -> ExitCode {
    if let Some(code) = nbeam_supervisor::node_dispatch::dispatch_from_env() {
        return code;
    }
    let args = Args::parse();
    let result = match &args.part {
        Some(Part::Agent { config }) => {
            nbeam_supervisor::remote::agent_config::AgentConfig::load(config)
                .map_err(anyhow::Error::from)
                .and_then(|c| nbeam_supervisor::remote::agent::serve(&c))
        }
        Some(Part::Lead {
            scenario,
            duration,
            out,
        }) => lead(scenario, *duration, out),
        Some(Part::Pong { listen }) => nbeam_benches::link::ping::pong(listen),
        Some(Part::IoxPong) => nbeam_benches::link::ping::iox_pong(),
        Some(Part::IoxPing { count }) => {
            nbeam_benches::link::ping::iox_ping(*count).map(|v| println!("{v}"))
        }
        Some(Part::Ping { connect, count }) => {
            nbeam_benches::link::ping::ping(connect, *count, Duration::from_millis(1))
                .map(|v| println!("{v}"))
        }
        None => run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("link_bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}
