//! The loop across two hosts (two network namespaces joined by a veth
//! pair, each side with its own shared memory): the plant on the rig under
//! `supervisor agent`, the rest under `supervisor run` on the operator's
//! side. A run loses nothing and both sides report what crossed; a cut link
//! is covered by the plant's own watchdog and shows in both reports; a
//! lost agent ends the leader's run naming the host; a lost leader has the
//! agent stop the plant and serve the next run; a second run is refused
//! while one runs; without the credentials the agent asks for, a leader is
//! refused by the link.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{exclusive, logged};
use nbeam_shared::samples::plant_flags;
use nbeam_testkit::two_hosts::{Side, TwoHosts};
use serde_json::Value;

const SUPERVISOR: &str = env!("CARGO_BIN_EXE_supervisor");

/// A pair of hosts with an agent serving on the rig.
struct Pair {
    hosts: TwoHosts,
    name: String,
    dir: PathBuf,
    agent: Option<Child>,
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

impl Pair {
    /// `agent_extra`: more lines of the agent's file.
    fn up(tag: &str, agent_extra: &str) -> Pair {
        let name = format!("nb{}{tag}", std::process::id() % 10_000);
        let dir = std::env::temp_dir().join(format!("nbeam-across-{name}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch directory");
        let hosts = TwoHosts::up(&name, &[]);
        let mut pair = Pair {
            hosts,
            name,
            dir,
            agent: None,
        };
        let agent_file = pair.dir.join("agent.toml");
        std::fs::write(
            &agent_file,
            format!(
                "host = \"rig\"\nlisten = [\"tcp/10.77.0.1:7447\"]\nruns = \"{}\"\n{agent_extra}\n[roles.plant]\n",
                pair.dir.join("rig-runs").display()
            ),
        )
        .expect("agent file");
        pair.start_agent();
        pair
    }

    fn start_agent(&mut self) {
        let log = self.dir.join("agent.log");
        let out = std::fs::File::create(&log).expect("agent log");
        let agent_file = self.dir.join("agent.toml").display().to_string();
        let child = self
            .hosts
            .command(Side::Rig, SUPERVISOR, &["agent", "--config", &agent_file])
            .stdout(out.try_clone().expect("log"))
            .stderr(out)
            .spawn()
            .expect("starting the agent");
        self.agent = Some(child);
        let t0 = Instant::now();
        while !std::fs::read_to_string(&log)
            .unwrap_or_default()
            .contains("listening on")
        {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "the agent did not start: {}",
                self.agent_log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn agent_log(&self) -> String {
        std::fs::read_to_string(self.dir.join("agent.log")).unwrap_or_default()
    }

    /// The paper's 7.2 scenario with the plant on the rig; `extra` goes
    /// into the operator's host section.
    fn scenario(&self, file: &str, operator_extra: &str) -> PathBuf {
        let base = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/paper-7.2-tsmc-saturated.toml"),
        )
        .expect("the 7.2 scenario");
        let text = format!(
            "{base}\n[pipeline]\nhost = \"operator\"\n\n[processes.plant]\nhost = \"rig\"\n\n\
             [hosts.rig]\nlisten = [\"tcp/10.77.0.1:7447\"]\n\n\
             [hosts.operator]\nconnect = [\"tcp/10.77.0.1:7447\"]\n{operator_extra}\n"
        );
        let path = self.dir.join(file);
        std::fs::write(&path, text).expect("scenario");
        path
    }

    /// `supervisor run SCENARIO --duration D --json` on the operator's side.
    fn leader(&self, scenario: &Path, duration: &str) -> Command {
        let out = self.dir.join("op-runs").display().to_string();
        let s = scenario.display().to_string();
        let mut c = self.hosts.command(
            Side::Op,
            SUPERVISOR,
            &[
                "run",
                &s,
                "--duration",
                duration,
                "--json",
                "--no-report",
                "--out",
                &out,
            ],
        );
        c.stdout(Stdio::piped()).stderr(Stdio::piped());
        c
    }

    fn pids(&self, side: Side) -> Vec<u32> {
        let out = Command::new("ip")
            .args(["netns", "pids", &self.hosts.namespace(side)])
            .output()
            .expect("ip netns pids");
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .filter_map(|p| p.parse().ok())
            .collect()
    }

    fn agent_pid(&self) -> u32 {
        self.agent.as_ref().map(|a| a.id()).unwrap_or(0)
    }

    /// Processes on the rig besides the agent (and the wrapper that
    /// started it).
    fn rig_others(&self) -> Vec<u32> {
        let agent = self.agent_pid();
        self.pids(Side::Rig)
            .into_iter()
            .filter(|&p| p != agent && !cmdline(p).contains(" agent --config"))
            .collect()
    }

    /// Cut the veth pair for `d`, from the rig's end.
    fn cut(&self, d: Duration) {
        let ns = self.hosts.namespace(Side::Rig);
        let dev = format!("{}r", self.name);
        let set = |state: &str| {
            let st = Command::new("ip")
                .args(["-n", &ns, "link", "set", &dev, state])
                .status()
                .expect("ip link set");
            assert!(st.success(), "ip link set {dev} {state}");
        };
        set("down");
        std::thread::sleep(d);
        set("up");
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        if let Some(a) = self.agent.as_mut() {
            let _ = a.kill();
            let _ = a.wait();
        }
    }
}

fn cmdline(pid: u32) -> String {
    std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|b| String::from_utf8_lossy(&b).replace('\0', " "))
        .unwrap_or_default()
}

fn summary(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "no JSON summary ({e}); status {:?}; stderr {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn run_dir(s: &Value) -> PathBuf {
    PathBuf::from(s["run_dir"].as_str().expect("run_dir"))
}

fn side<'a>(s: &'a Value, name: &str) -> &'a Value {
    s["link"]["sides"]
        .as_array()
        .and_then(|v| v.iter().find(|x| x["side"] == name))
        .unwrap_or_else(|| panic!("no {name} side in {:#}", s["link"]))
}

fn topic<'a>(side: &'a Value, name: &str) -> &'a Value {
    side["topics"]
        .as_array()
        .and_then(|v| v.iter().find(|t| t["topic"] == name))
        .unwrap_or_else(|| panic!("no topic {name} in {side:#}"))
}

/// A clean run across the hosts: completed, nothing lost on the loop or
/// the link, both sides' reports and the rig's files in the run directory.
fn assert_clean(out: &Output, ticks: u64) -> Value {
    let s = summary(out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{:#}\n{}",
        s["ending"],
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(s["ending"]["kind"], "completed", "{:#}", s["ending"]);
    assert_eq!(s["pipeline"]["samples_lost"], 0, "{:#}", s["pipeline"]);
    assert_eq!(s["pipeline"]["ticks"], ticks);
    let lost = s["link"]["lost"].as_object().expect("link.lost");
    assert!(lost.values().all(|v| v == 0), "lost on the link: {lost:?}");
    let rig = side(&s, "rig");
    assert_eq!(rig["host"], "rig");
    assert_eq!(side(&s, "leader")["host"], "operator");
    // Every measurement the plant published crossed: the periods and the end.
    assert_eq!(topic(rig, "measurement")["sent"], ticks + 1);
    assert_eq!(
        topic(side(&s, "leader"), "measurement")["delivered"],
        ticks + 1
    );
    assert!(
        rig["round_trip_us"]["count"].as_u64() > Some(ticks / 2),
        "{rig:#}"
    );
    let link = rig["link_us"]["p50"].as_f64().expect("the link's share");
    let round_trip = rig["round_trip_us"]["p50"]
        .as_f64()
        .expect("the round trip");
    assert!(
        link > 0.0 && link < round_trip,
        "link {link} µs, round trip {round_trip} µs"
    );
    let dir = run_dir(&s);
    assert!(
        dir.join("rig/plant.log").exists(),
        "the rig's log was brought home"
    );
    assert!(dir.join("plant.report.json").exists());
    s
}

#[test]
fn a_run_across_two_hosts_loses_nothing_and_a_second_is_refused_while_it_runs() {
    if !is_root() {
        eprintln!("skipped: network namespaces need root");
        return;
    }
    let _machine = exclusive();
    let pair = Pair::up("a", "");
    let scenario = pair.scenario("s.toml", "");
    let first = pair.leader(&scenario, "3").spawn().expect("first leader");
    // The second leader asks while the first run holds the agent.
    let t0 = Instant::now();
    while !pair.agent_log().contains("run nbeam-") {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "{}",
            pair.agent_log()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = pair.leader(&scenario, "1").output().expect("second leader");
    assert_ne!(second.status.code(), Some(0));
    let s2 = summary_or_stderr(&second);
    assert!(
        s2.contains("refused the run") && s2.contains("runs one at a time"),
        "{s2}"
    );
    let out = first.wait_with_output().expect("first leader ends");
    assert_clean(&out, 3000);
    assert!(
        pair.rig_others().is_empty(),
        "left on the rig: {:?}",
        pair.rig_others()
    );
}

/// What a failed leader said: its summary's ending, or its error.
fn summary_or_stderr(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    match serde_json::from_slice::<Value>(&out.stdout) {
        Ok(s) => format!("{:#} {stderr}", s["ending"]),
        Err(_) => stderr,
    }
}

#[test]
fn a_link_cut_for_half_a_second_is_covered_by_the_plants_watchdog_and_both_sides_report_it() {
    if !is_root() {
        eprintln!("skipped: network namespaces need root");
        return;
    }
    let _machine = exclusive();
    let pair = Pair::up("c", "");
    let scenario = pair.scenario("s.toml", "");
    let leader = pair.leader(&scenario, "3").spawn().expect("leader");
    std::thread::sleep(Duration::from_millis(1500));
    pair.cut(Duration::from_millis(500));
    let out = leader.wait_with_output().expect("leader ends");
    let s = assert_clean(&out, 3000);
    // The rig heard no command, and the leader no measurement, for at
    // least the cut.
    let rig_silence = topic(side(&s, "rig"), "command")["longest_silence_ms"].as_f64();
    let op_silence = topic(side(&s, "leader"), "measurement")["longest_silence_ms"].as_f64();
    assert!(rig_silence >= Some(500.0), "rig: {rig_silence:?}");
    assert!(op_silence >= Some(500.0), "leader: {op_silence:?}");
    // Within max_consecutive_misses periods of the first miss of the cut,
    // the plant applied the safe command, by its own watchdog.
    let truths = logged(&run_dir(&s)).truths;
    let max_misses: usize = 10;
    let first_miss = truths
        .windows(max_misses + 1)
        .position(|w| {
            w.iter()
                .all(|t| t.flags & plant_flags::DEADLINE_MISSED != 0)
        })
        .expect("a run of misses during the cut");
    let first_safe = truths
        .iter()
        .position(|t| t.flags & plant_flags::SAFE_COMMAND != 0)
        .expect("the safe command was applied");
    assert!(
        first_safe <= first_miss + max_misses,
        "first miss {first_miss}, first safe command {first_safe}"
    );
    let safe = s["pipeline"]["safe_command_periods"]
        .as_u64()
        .expect("safe periods");
    assert!(
        safe + max_misses as u64 >= 500,
        "{safe} safe-command periods for a 0.5 s cut"
    );
    assert!(
        pair.rig_others().is_empty(),
        "left on the rig: {:?}",
        pair.rig_others()
    );
    // The next run is clean.
    let next = pair.leader(&scenario, "1").output().expect("next leader");
    let n = assert_clean(&next, 1000);
    assert_eq!(
        n["pipeline"]["safe_command_periods"], 0,
        "{:#}",
        n["pipeline"]
    );
}

#[test]
fn a_lost_agent_ends_the_run_naming_the_host_and_a_lost_leader_has_the_agent_stop_the_plant() {
    if !is_root() {
        eprintln!("skipped: network namespaces need root");
        return;
    }
    let _machine = exclusive();
    let mut pair = Pair::up("k", "");
    let scenario = pair.scenario("s.toml", "");

    // The agent killed mid-run.
    let leader = pair.leader(&scenario, "5").spawn().expect("leader");
    std::thread::sleep(Duration::from_millis(1500));
    common::faults::signal(pair.agent_pid(), libc::SIGKILL);
    let killed = Instant::now();
    let out = leader.wait_with_output().expect("leader ends");
    let took = killed.elapsed();
    eprintln!(
        "the leader ended {:.0} ms after the agent was killed",
        took.as_secs_f64() * 1e3
    );
    assert!(took < Duration::from_secs(3), "{took:?}");
    assert_eq!(out.status.code(), Some(3), "{}", summary_or_stderr(&out));
    let s = summary(&out);
    let how = s["ending"].to_string();
    assert!(
        how.contains("host `rig`") && how.contains("agent was lost"),
        "{how}"
    );
    let _ = pair.agent.as_mut().map(|a| a.wait());
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        pair.pids(Side::Rig).is_empty(),
        "the plant died with its agent: {:?}",
        pair.pids(Side::Rig)
    );
    assert!(
        pair.pids(Side::Op).is_empty(),
        "left on the operator's side: {:?}",
        pair.pids(Side::Op)
    );

    // The leader killed mid-run, every process of its side.
    pair.start_agent();
    let mut leader = pair.leader(&scenario, "5").spawn().expect("leader");
    let t0 = Instant::now();
    let plant = loop {
        if let Some(&p) = pair
            .rig_others()
            .iter()
            .find(|&&p| cmdline(p).contains("node plant"))
        {
            break p;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no plant on the rig"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(1000));
    for p in pair.pids(Side::Op) {
        common::faults::signal(p, libc::SIGKILL);
    }
    let killed = Instant::now();
    let _ = leader.wait();
    while Path::new(&format!("/proc/{plant}")).exists()
        && killed.elapsed() < Duration::from_secs(10)
    {
        std::thread::sleep(Duration::from_millis(5));
    }
    let took = killed.elapsed();
    eprintln!(
        "the agent stopped the plant {:.0} ms after the leader was killed",
        took.as_secs_f64() * 1e3
    );
    // The agent's stated time: the stop at once, SIGTERM after 1 s, SIGKILL
    // after 2 s, on top of the lease when the leader's socket stays open.
    assert!(took < Duration::from_secs(5), "{took:?}");
    assert!(
        pair.agent_log().contains("LeaderLost"),
        "{}",
        pair.agent_log()
    );
    // And it serves the next run.
    let next = pair.leader(&scenario, "1").output().expect("next leader");
    assert_clean(&next, 1000);
}

#[test]
fn a_leader_without_the_agents_credentials_is_refused_and_one_with_them_runs() {
    if !is_root() {
        eprintln!("skipped: network namespaces need root");
        return;
    }
    let _machine = exclusive();
    let dir = std::env::temp_dir().join(format!("nbeam-across-users-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let users = dir.join("users");
    std::fs::write(&users, "operator:s3cret\n").expect("users");
    let pair = Pair::up("u", &format!("dictionary_file = \"{}\"", users.display()));
    let without = pair.scenario("no-credentials.toml", "");
    let out = pair.leader(&without, "1").output().expect("leader");
    assert_ne!(out.status.code(), Some(0));
    let said = summary_or_stderr(&out);
    assert!(said.contains("no agent answered"), "{said}");
    assert!(
        !pair.agent_log().contains("run nbeam-"),
        "{}",
        pair.agent_log()
    );

    let password = dir.join("password");
    std::fs::write(&password, "wrong\n").expect("password");
    let wrong = pair.scenario(
        "wrong.toml",
        &format!(
            "user = \"operator\"\npassword_file = \"{}\"",
            password.display()
        ),
    );
    let out = pair.leader(&wrong, "1").output().expect("leader");
    assert!(summary_or_stderr(&out).contains("no agent answered"));

    std::fs::write(&password, "s3cret\n").expect("password");
    let out = pair.leader(&wrong, "1").output().expect("leader");
    assert_clean(&out, 1000);
    let _ = std::fs::remove_dir_all(&dir);
}
