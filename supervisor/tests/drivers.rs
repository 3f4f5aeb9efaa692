//! Drivers on the actuator library: the C example (examples/c_actuator,
//! built here with `cc` against the generated header) and the Python driver
//! that reaches the library through its C ABI with `ctypes`
//! (examples/python_actuator/library_actuator.py) each close the 7.2 loop
//! in lockstep and in real time.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{assert_no_process_left, exclusive, json_of, supervisor_command, Scratch};

/// Where cargo put the actuator library built for this test binary (its
/// `cdylib` beside the test in `deps/`).
fn library_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary");
    let dir = exe.parent().expect("deps dir").to_path_buf();
    assert!(
        dir.join("libnbeam_actuator.so").exists(),
        "no libnbeam_actuator.so in {}",
        dir.display()
    );
    dir
}

/// `cc` the C example exactly as its Makefile does, into `out`.
fn build_c_example(out: &Path) -> PathBuf {
    let lib = library_dir();
    let exe = out.join("beam");
    let status = Command::new("cc")
        .args(["-O2", "-std=c11", "-Wall", "-Wextra", "-Werror"])
        .arg(format!(
            "-I{}",
            common::workspace().join("actuator/include").display()
        ))
        .arg(common::workspace().join("examples/c_actuator/beam.c"))
        .arg(format!("-L{}", lib.display()))
        .arg("-lnbeam_actuator")
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .arg("-lm")
        .arg("-o")
        .arg(&exe)
        .status()
        .expect("cc runs");
    assert!(status.success(), "cc failed on examples/c_actuator/beam.c");
    exe
}

/// `config` with its plant command replaced by `command`, in `dir`.
fn with_command(config: &str, command: &[&str], dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(common::workspace().join(config)).expect("config");
    let start = text.find("[processes.plant]").expect("a plant section");
    let quoted: Vec<String> = command.iter().map(|c| format!("{c:?}")).collect();
    let text = format!(
        "{}[processes.plant]\ncommand = [{}]\n",
        &text[..start],
        quoted.join(", ")
    );
    let path = dir.join("driver.toml");
    std::fs::write(&path, text).expect("write config");
    path
}

fn run(config: &Path, out: &str, mode: &str) -> Output {
    supervisor_command()
        .arg("run")
        .arg(config)
        .args(["--out", out, "--mode", mode, "--json", "--no-report"])
        .env(
            "NBEAM_ACTUATOR_LIB",
            library_dir().join("libnbeam_actuator.so"),
        )
        .current_dir(common::workspace())
        .output()
        .expect("supervisor runs")
}

/// Completed, nothing lost, the beam inside the settling band by the end,
/// and the hardware's name in the plant's report.
fn assert_closes_the_loop(config: &Path, scratch: &Scratch, hardware: &str) {
    for mode in ["lockstep", "realtime"] {
        let out = run(config, scratch.path(), mode);
        let s = json_of(&out);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{mode}: {s:#}\n{err}");
        assert_eq!(s["ending"]["kind"], "completed", "{mode}");
        assert_eq!(s["pipeline"]["samples_lost"], 0, "{mode}");
        assert_eq!(s["pipeline"]["topics"]["truth"]["received"], 0, "{mode}");
        let band = s["metrics"]["settling_band"].as_f64().expect("band");
        let x1 = s["final"]["x1"].as_f64().expect("final x1");
        assert!(
            x1.abs() <= band,
            "{mode}: |x1| = {x1} at the end, band {band}"
        );
        let run_dir = common::workspace().join(s["run_dir"].as_str().expect("run dir"));
        let report = std::fs::read_to_string(run_dir.join("plant.report.json")).expect("report");
        let report: serde_json::Value = serde_json::from_str(&report).expect("report parses");
        assert_eq!(report["hardware"], hardware, "{mode}");
        assert_no_process_left(&s, mode);
    }
}

#[test]
fn the_c_example_closes_the_loop_in_lockstep_and_in_real_time() {
    let _machine = exclusive();
    let scratch = Scratch::new("c-driver");
    let exe = build_c_example(&scratch.0);
    let exe = exe.to_str().expect("utf-8 path");
    let config = with_command("configs/c-actuator.toml", &[exe], &scratch.0);
    assert_closes_the_loop(&config, &scratch, "C beam (examples/c_actuator)");
}

#[test]
fn the_python_driver_on_the_library_closes_the_loop_in_lockstep_and_in_real_time() {
    let _machine = exclusive();
    let scratch = Scratch::new("py-driver");
    let config = common::workspace().join("configs/python-library-actuator.toml");
    let hardware = "Python beam (examples/python_actuator/library_actuator.py)";
    assert_closes_the_loop(&config, &scratch, hardware);
}

/// The C source without its comments.
fn c_code(text: &str) -> String {
    let mut code = String::new();
    let mut rest = text;
    while let Some(start) = rest.find("/*") {
        code.push_str(&rest[..start]);
        let end = rest[start..].find("*/").expect("closed comment");
        rest = &rest[start + end + 2..];
    }
    code.push_str(rest);
    code
}

#[test]
fn the_c_example_is_only_hardware() {
    // The library owns deadlines, the watchdog and the safe command; a
    // driver that had to write them would be the thing this interface is
    // there to prevent.
    let text = std::fs::read_to_string(common::workspace().join("examples/c_actuator/beam.c"))
        .expect("beam.c");
    let lines = text.lines().count();
    assert!(lines <= 150, "beam.c has {lines} lines");
    let code = c_code(&text).to_lowercase();
    for word in [
        "deadline", "watchdog", "safe", "miss", "timeout", "signal", "clock_",
    ] {
        assert!(!code.contains(word), "beam.c's code mentions {word:?}");
    }
}
