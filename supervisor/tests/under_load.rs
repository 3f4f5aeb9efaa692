//! The pipeline in real time with a CPU hog on every core for the whole
//! run, with the real-time profile and without: nothing is lost, the run
//! completes, and the summary's count of deadline misses and of periods the
//! watchdog answered with the safe command is exactly what the plant
//! flagged in the log, period by period. How many misses there are is the
//! host's and the scheduler's (measured in `peer_bench --hogs`), not a law.

mod common;

use std::process::{Child, Command, Stdio};

use common::{exclusive, logged, run_json, Scratch};
use nbeam_shared::samples::plant_flags;

/// Busy processes, one per core, stopped when dropped.
struct Hogs(Vec<Child>);

impl Hogs {
    fn one_per_core() -> Hogs {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        Hogs(
            (0..cores)
                .map(|_| {
                    Command::new("sh")
                        .args(["-c", "while :; do :; done"])
                        .stdout(Stdio::null())
                        .spawn()
                        .expect("starting a CPU hog")
                })
                .collect(),
        )
    }
}

impl Drop for Hogs {
    fn drop(&mut self) {
        for h in &mut self.0 {
            let _ = h.kill();
            let _ = h.wait();
        }
    }
}

#[test]
fn under_a_hog_per_core_nothing_is_lost_and_the_summary_counts_what_the_watchdog_did() {
    let _machine = exclusive();
    let scratch = Scratch::new("under-load");
    let _hogs = Hogs::one_per_core();
    for profile in ["--rt", "--no-rt"] {
        let f = run_json(
            scratch.path(),
            &["../configs/paper-7.1-tsmc.toml", "--duration", "2", profile],
        );
        let s = &f.summary;
        assert_eq!(f.code, Some(0), "{profile}: {s:#}");
        assert_eq!(
            s["ending"]["kind"], "completed",
            "{profile}: {:#}",
            s["ending"]
        );
        let p = &s["pipeline"];
        assert_eq!(p["samples_lost"], 0, "{profile}: {p:#}");
        assert_eq!(p["ticks"], 2000, "{profile}");
        let run_dir = std::path::PathBuf::from(s["run_dir"].as_str().expect("run_dir"));
        let truths = logged(&run_dir).truths;
        assert!(
            truths.len() >= 2000,
            "{profile}: {} truths logged",
            truths.len()
        );
        let flagged = |bit: u32| truths.iter().filter(|t| t.flags & bit != 0).count() as u64;
        assert_eq!(
            p["deadline_misses"].as_u64(),
            Some(flagged(plant_flags::DEADLINE_MISSED)),
            "{profile}: misses in the summary against the log"
        );
        assert_eq!(
            p["safe_command_periods"].as_u64(),
            Some(flagged(plant_flags::SAFE_COMMAND)),
            "{profile}: safe-command periods in the summary against the log"
        );
        assert!(
            truths.iter().all(|t| t.x.iter().all(|v| v.is_finite())),
            "{profile}: the beam's state stayed finite"
        );
        // As root the profile is in force on the loop processes; without
        // it, none of its settings is applied.
        let fifo = &s["processes"]["plant"]["realtime"]["fifo"];
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } == 0 && profile == "--rt" {
            assert_eq!(fifo["in_force"], true, "{fifo:#}");
        }
        if profile == "--no-rt" {
            assert!(fifo.is_null(), "{fifo:#}");
        }
    }
}
