//! The actuator contract, tested once against the library with a fake
//! `Hardware`: the test plays the rest of the pipeline (the supervisor's
//! start and stop, and a controller that answers each measurement by a
//! script) over the real iceoryx2 services, and checks what the hardware
//! was asked to do, what was published, and the report.

mod peer;

use std::sync::{Arc, Mutex};

use nbeam_actuator::{ActuatorReport, Hardware, HardwareError, Reading};
use nbeam_shared::samples::{measurement_flags, FLAG_END};

use peer::{Answer, Run};

/// Everything the library asked of the fake hardware, in order.
#[derive(Debug, Default, Clone, PartialEq)]
struct Calls {
    started: bool,
    reads: Vec<u64>,
    /// `("write" | "safe", value)`.
    applied: Vec<(&'static str, f64)>,
    stops: u32,
}

/// Hardware that records its calls, limits the input to [-5, 5], and fails
/// where the script says.
#[derive(Clone, Default)]
struct Fake {
    calls: Arc<Mutex<Calls>>,
    failing_reads: Vec<u64>,
    non_finite_reads: Vec<u64>,
    failing_writes: Vec<u64>,
    tick: u64,
}

impl Fake {
    fn calls(&self) -> Calls {
        self.calls.lock().expect("calls").clone()
    }

    fn record(&self, what: &'static str, u: f64) {
        self.calls.lock().expect("calls").applied.push((what, u));
    }
}

impl Hardware for Fake {
    fn name(&self) -> &str {
        "fake rig"
    }

    fn start(&mut self, _run: &nbeam_shared::samples::RunInfo) -> Result<(), HardwareError> {
        self.calls.lock().expect("calls").started = true;
        Ok(())
    }

    fn read(&mut self, k: u64, _t: f64) -> Result<Reading, HardwareError> {
        self.tick = k;
        self.calls.lock().expect("calls").reads.push(k);
        if self.failing_reads.contains(&k) {
            return Err(HardwareError::new("sensor unplugged"));
        }
        let y = if self.non_finite_reads.contains(&k) {
            f64::NAN
        } else {
            k as f64
        };
        Ok(Reading {
            y,
            x_measured: [y, 0.0],
        })
    }

    fn write(&mut self, u: f64) -> Result<f64, HardwareError> {
        self.record("write", u);
        if self.failing_writes.contains(&self.tick) {
            return Err(HardwareError::new("amplifier tripped"));
        }
        Ok(u.clamp(-5.0, 5.0))
    }

    fn safe(&mut self, u_safe: f64) -> Result<f64, HardwareError> {
        self.record("safe", u_safe);
        Ok(u_safe)
    }

    fn stop(&mut self) {
        self.calls.lock().expect("calls").stops += 1;
    }
}

const SAFE: f64 = -0.5;

/// The script's command for period `k`: inside the fake's limits for the
/// first ten periods.
fn answer_k(k: u64) -> Answer {
    Answer::Command(0.5 * k as f64)
}

/// The applied command of each period, as measurement `k + 1` reports it.
fn applied_per_period(run: &Run) -> Vec<f64> {
    run.measurements
        .iter()
        .skip(1)
        .map(|m| m.u_applied)
        .collect()
}

fn ended_cleanly(run: &Run, report: &ActuatorReport) {
    let last = run.measurements.last().expect("an end marker");
    assert_ne!(
        last.flags & FLAG_END,
        0,
        "the last measurement is the end marker"
    );
    assert_eq!(report.hardware, "fake rig");
}

#[test]
fn a_late_command_is_held_then_the_safe_command_after_the_limit() {
    // Real time, 40 ms periods, 3 misses allowed: commands 2..=5 never come.
    let fake = Fake::default();
    let script = |k: u64| match k {
        2..=5 => Answer::Nothing,
        _ => answer_k(k),
    };
    let (run, result) = peer::run("hold", "realtime", 8, fake.clone(), script, None);
    result.expect("the run succeeds");
    let report = run.report();
    ended_cleanly(&run, &report);
    // Periods: fresh 0, fresh 1, held 1, held 1, safe, safe, fresh 6, fresh 7.
    assert_eq!(
        applied_per_period(&run),
        [0.0, 0.5, 0.5, 0.5, SAFE, SAFE, 3.0, 3.5]
    );
    let calls = fake.calls();
    assert_eq!(
        calls.applied.iter().map(|(w, _)| *w).collect::<Vec<_>>(),
        ["write", "write", "write", "write", "safe", "safe", "write", "write"],
        "the safe command goes through the hardware's safe hook"
    );
    assert_eq!(report.deadline_misses, 4);
    assert_eq!(report.safe_command_periods, 2);
    assert!(calls.started);
    assert_eq!(calls.stops, 1);
}

#[test]
fn a_non_finite_command_is_answered_with_the_safe_command_and_counted() {
    let fake = Fake::default();
    let script = |k: u64| match k {
        3 => Answer::Command(f64::NAN),
        4 => Answer::Command(f64::INFINITY),
        9 => Answer::Command(100.0),
        _ => answer_k(k),
    };
    let (run, result) = peer::run("nonfinite", "lockstep", 10, fake.clone(), script, None);
    result.expect("the run succeeds");
    let report = run.report();
    ended_cleanly(&run, &report);
    let applied = applied_per_period(&run);
    assert_eq!(&applied[..6], [0.0, 0.5, 1.0, SAFE, SAFE, 2.5]);
    assert_eq!(applied[9], 5.0, "the hardware's own limit is reported");
    assert_eq!(report.non_finite_replaced, 2);
    assert_eq!(report.saturated, 1);
    assert_eq!(report.deadline_misses, 0);
    assert!(fake.calls().applied.iter().all(|(_, u)| u.is_finite()));
}

#[test]
fn the_stop_request_ends_the_run_with_the_end_marker_and_the_report() {
    let fake = Fake::default();
    let (run, result) = peer::run("stop", "lockstep", 1000, fake.clone(), answer_k, Some(5));
    result.expect("a stopped run succeeds");
    let report = run.report();
    ended_cleanly(&run, &report);
    assert_eq!(report.process.ended_by, "stopped");
    assert!(report.ticks < 1000, "stopped after {} ticks", report.ticks);
    let end = run.measurements.last().expect("end");
    assert_eq!(
        end.seq, report.ticks,
        "the end marker's seq is the first period not run"
    );
    assert_eq!(fake.calls().stops, 1);
}

#[test]
fn a_failing_read_is_published_as_a_fault_and_answered_with_the_safe_command() {
    let fake = Fake {
        failing_reads: vec![3],
        non_finite_reads: vec![6],
        ..Fake::default()
    };
    let (run, result) = peer::run("readfault", "lockstep", 10, fake.clone(), answer_k, None);
    result.expect("scattered faults are tolerated");
    let report = run.report();
    ended_cleanly(&run, &report);
    for k in [3, 6] {
        let m = run.measurements[k];
        assert_ne!(
            m.flags & measurement_flags::READ_FAULT,
            0,
            "measurement {k}"
        );
        assert!(m.y.is_nan() && m.x_measured.iter().all(|v| v.is_nan()));
    }
    let applied = applied_per_period(&run);
    assert_eq!((applied[3], applied[6]), (SAFE, SAFE));
    assert_eq!(report.read_faults, 2);
    assert!(
        report.last_fault.contains("period 6"),
        "{}",
        report.last_fault
    );
}

#[test]
fn persistent_faults_fail_the_run_naming_the_hardware() {
    // max_consecutive_misses is 3: reads fail from period 4 on.
    let fake = Fake {
        failing_reads: (4..100).collect(),
        ..Fake::default()
    };
    let (run, result) = peer::run("persist", "lockstep", 50, fake.clone(), answer_k, None);
    let err = result.expect_err("the run fails").to_string();
    assert!(err.contains("hardware fake rig"), "{err}");
    assert!(err.contains("3 faulty periods in a row"), "{err}");
    assert!(
        err.contains("period 6: read failed: sensor unplugged"),
        "{err}"
    );
    let report = run.report();
    ended_cleanly(&run, &report);
    assert_eq!(report.ticks, 7, "periods 0..=6 ran");
    assert_eq!(
        fake.calls().stops,
        1,
        "the hardware is stopped on failure too"
    );
}

#[test]
fn a_failing_write_is_answered_with_the_safe_command() {
    let fake = Fake {
        failing_writes: vec![2],
        ..Fake::default()
    };
    let (run, result) = peer::run("writefault", "lockstep", 5, fake.clone(), answer_k, None);
    result.expect("one fault is tolerated");
    let report = run.report();
    assert_eq!(applied_per_period(&run)[2], SAFE);
    assert_eq!(report.write_faults, 1);
    assert_eq!(report.safe_command_periods, 1);
    let calls = fake.calls();
    assert_eq!(calls.applied[2], ("write", 1.0));
    assert_eq!(calls.applied[3], ("safe", SAFE));
}

#[test]
fn sigterm_ends_the_run_with_the_end_marker_and_the_report() {
    if let Some(code) = peer::child_role() {
        // The re-executed test binary: run the library in this process.
        std::process::exit(code);
    }
    let (run, status) = peer::run_child_and_terminate("sigterm");
    assert!(
        status.success(),
        "the actuator exits 0 on SIGTERM: {status:?}"
    );
    let report = run.report();
    ended_cleanly(&run, &report);
    assert_eq!(report.process.ended_by, "terminated");
}
