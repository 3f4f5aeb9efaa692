//! The rest of the pipeline, as the contract test plays it: the
//! supervisor's start and stop requests, and a controller that answers each
//! measurement by a script, over the run's real iceoryx2 services.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{EventId, PortFactory};

use nbeam_actuator::{ActuatorReport, Hardware};
use nbeam_shared::config::ClockMode;
use nbeam_shared::ipc::{self, control, topic, Delivery, Inlet, Outlet};
use nbeam_shared::node::NodeArgs;
use nbeam_shared::samples::{Command, Measurement, FLAG_END};
use nbeam_shared::Scenario;

/// What the test's controller does with measurement `k`.
#[derive(Debug, Clone, Copy)]
pub enum Answer {
    Command(f64),
    Nothing,
}

/// What the test saw of one run.
pub struct Run {
    pub measurements: Vec<Measurement>,
    pub run_dir: PathBuf,
}

impl Run {
    pub fn report(&self) -> ActuatorReport {
        let path = self.run_dir.join("plant.report.json");
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_json::from_str(&text).expect("the report parses")
    }
}

/// Where one test's run lives.
struct Place {
    args: NodeArgs,
    scenario: Scenario,
}

const CHILD_ENV: &str = "NBEAM_CONTRACT_CHILD";

/// A run of `steps` periods of the 7.2 scenario in `mode`: 40 ms periods
/// in real time (a 36 ms deadline, so the test's answers are never late
/// by accident), 3 misses in a row allowed, safe command -0.5.
fn place(tag: &str, mode: &str, steps: u64) -> Place {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut scenario = Scenario::load(&root.join("configs/paper-7.2-tsmc-saturated.toml"))
        .expect("the 7.2 scenario loads");
    let realtime = mode == "realtime";
    scenario.pipeline.mode = if realtime {
        ClockMode::Realtime
    } else {
        ClockMode::Lockstep
    };
    scenario.timing.ts = if realtime { 0.04 } else { 1e-3 };
    scenario.timing.duration = steps as f64 * scenario.timing.ts;
    scenario.pipeline.deadline_fraction = 0.9;
    scenario.pipeline.max_consecutive_misses = 3;
    scenario.pipeline.safe_command = super::SAFE;
    scenario.pipeline.input_timeout = 5.0;
    scenario.pipeline.startup_timeout = 10.0;
    let run_dir = std::env::temp_dir().join(format!("nbeam-contract-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&run_dir).expect("run dir");
    let args = NodeArgs {
        scenario: run_dir.join("scenario.toml"),
        prefix: format!("nbeam-test/contract-{tag}/{}", std::process::id()),
        run_dir,
        restarts: 0,
    };
    Place { args, scenario }
}

/// Run the library with `hw` in a thread and play the pipeline around it;
/// with `stop_after`, send the stop request once that measurement came.
pub fn run<H: Hardware + Send + 'static>(
    tag: &str,
    mode: &str,
    steps: u64,
    mut hw: H,
    script: impl Fn(u64) -> Answer,
    stop_after: Option<u64>,
) -> (Run, anyhow::Result<()>) {
    let Place { args, scenario } = place(tag, mode, steps);
    let delivery = Delivery::for_mode(scenario.pipeline.mode);
    let library = {
        let (args, scenario) = (args.clone(), scenario.clone());
        std::thread::spawn(move || nbeam_actuator::run_with(&args, &scenario, &mut hw))
    };
    let measurements = play(&args.prefix, delivery, script, |seq| {
        stop_after == Some(seq)
    });
    let result = library.join().expect("the library's thread does not panic");
    let run = Run {
        measurements,
        run_dir: args.run_dir,
    };
    (run, result)
}

/// The controller and the supervisor: start the run, answer every
/// measurement until the end marker, and return them all. `stop(k)` says
/// whether to send the stop request after measurement `k`.
fn play(
    prefix: &str,
    delivery: Delivery,
    script: impl Fn(u64) -> Answer,
    mut stop: impl FnMut(u64) -> bool,
) -> Vec<Measurement> {
    ipc::quiet_logging();
    let node = ipc::node("contract-peer").expect("node");
    let inlet: Inlet<Measurement> =
        Inlet::open(&node, prefix, topic::MEASUREMENT, delivery).expect("measurement inlet");
    let outlet: Outlet<Command> =
        Outlet::open(&node, prefix, topic::COMMAND, delivery).expect("command outlet");
    let (_, control_service) = ipc::open_event(&node, prefix, topic::CONTROL).expect("control");
    let notifier = control_service
        .notifier_builder()
        .create()
        .expect("notifier");
    let notify = |id: usize| {
        notifier
            .notify_with_custom_event_id(EventId::new(id))
            .expect("notify");
    };
    let give_up = Instant::now() + Duration::from_secs(60);
    while control_service.dynamic_config().number_of_listeners() == 0 {
        assert!(
            Instant::now() < give_up,
            "the library never listened for start"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    notify(control::START);
    let mut seen = Vec::new();
    loop {
        assert!(Instant::now() < give_up, "no end marker within 60 s");
        ipc::wait_one(inlet.listener(), Duration::from_millis(50)).expect("wait");
        while let Some(m) = inlet.try_receive().expect("receive") {
            seen.push(m);
            if m.flags & FLAG_END != 0 {
                return seen;
            }
            if let Answer::Command(u) = script(m.seq) {
                let c = Command {
                    seq: m.seq,
                    u,
                    ..Command::default()
                };
                outlet.send(c).expect("send command");
            }
            if stop(m.seq) {
                notify(control::STOP);
            }
        }
    }
}

/// In the re-executed test binary: run the library in this process (a
/// signal reaches the whole process) and return its exit status.
pub fn child_role() -> Option<i32> {
    let tag = std::env::var(CHILD_ENV).ok()?;
    ipc::quiet_logging();
    let Place { args, scenario } = place(&tag, "lockstep", 1_000_000);
    let args = NodeArgs {
        prefix: std::env::var("NBEAM_CONTRACT_PREFIX").expect("prefix"),
        run_dir: std::env::var("NBEAM_CONTRACT_RUN_DIR")
            .expect("run dir")
            .into(),
        ..args
    };
    let result = nbeam_actuator::run_with(&args, &scenario, &mut super::Fake::default());
    Some(i32::from(nbeam_actuator::exit_status(result).code()))
}

/// Start this test binary again as the actuator, play the pipeline, and
/// send it SIGTERM after ten periods.
pub fn run_child_and_terminate(tag: &str) -> (Run, ExitStatus) {
    let Place { args, scenario } = place(tag, "lockstep", 1_000_000);
    let mut child = std::process::Command::new(std::env::current_exe().expect("test binary"))
        .args([
            "sigterm_ends_the_run_with_the_end_marker_and_the_report",
            "--exact",
            "--nocapture",
        ])
        .env(CHILD_ENV, tag)
        .env("NBEAM_CONTRACT_PREFIX", &args.prefix)
        .env("NBEAM_CONTRACT_RUN_DIR", &args.run_dir)
        .spawn()
        .expect("re-executing the test binary");
    let pid = child.id() as i32;
    let delivery = Delivery::for_mode(scenario.pipeline.mode);
    let measurements = play(
        &args.prefix,
        delivery,
        |k| Answer::Command(k as f64),
        |seq| {
            if seq == 10 {
                // SAFETY: kill(2) on the child this test started.
                unsafe { libc::kill(pid, libc::SIGTERM) };
            }
            false
        },
    );
    let status = child.wait().expect("child status");
    let run = Run {
        measurements,
        run_dir: args.run_dir,
    };
    (run, status)
}
