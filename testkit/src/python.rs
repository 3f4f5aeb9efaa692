//! The Python interpreter with the iceoryx2 package for the Python-actuator
//! tests: `NBEAM_PYTHON` if set, else the checkout's `.venv`, made on first
//! use (`python3 -m venv .venv`, then `pip install` of [`PACKAGES`]: iceoryx2
//! at the version of the Rust crate, and the clients the tests read the
//! pipeline's output with). Where Python exists but the environment cannot
//! be made, the tests fail with the reason instead of being skipped.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

/// The iceoryx2 Python package matching the Rust crate.
pub const ICEORYX2_PACKAGE: &str = "iceoryx2==0.10.0";

/// Every package the tests' `.venv` holds: iceoryx2 for the Python
/// actuator, `websockets` for the Foxglove-protocol and Chromium
/// DevTools clients, `mcap` and `mcap-ros2-support` to read `run.mcap` as a
/// third party does.
pub const PACKAGES: [&str; 4] = [
    ICEORYX2_PACKAGE,
    "websockets==17.4",
    "mcap==1.6.0",
    "mcap-ros2-support==0.6.0",
];

/// The module each of [`PACKAGES`] is imported as, in the same order.
const MODULES: [&str; 4] = ["iceoryx2", "websockets", "mcap", "mcap_ros2"];

/// Whether `python` can import iceoryx2.
pub fn has_iceoryx2(python: &str) -> bool {
    imports(python, &MODULES[..1])
}

/// Whether `python` can import every one of `modules`.
fn imports(python: &str, modules: &[&str]) -> bool {
    Command::new(python)
        .args(["-c", &format!("import {}", modules.join(", "))])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn python3_exists() -> bool {
    Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run(cmd: &mut Command, what: &str) -> Result<(), String> {
    let out = cmd.output().map_err(|e| format!("{what}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{what} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Make `<workspace>/.venv` with [`PACKAGES`], unless it has them.
fn ensure_venv(workspace: &Path) -> Result<PathBuf, String> {
    let venv = workspace.join(".venv");
    let python = venv.join("bin/python");
    let py = python.display().to_string();
    if python.is_file() && imports(&py, &MODULES) {
        return Ok(python);
    }
    if !python.is_file() {
        run(
            Command::new("python3").args(["-m", "venv"]).arg(&venv),
            "python3 -m venv .venv (on Debian: apt-get install python3-venv)",
        )?;
    }
    run(
        Command::new(&python)
            .args(["-m", "pip", "install", "-q"])
            .args(PACKAGES),
        &format!("pip install {} into .venv (needs PyPI)", PACKAGES.join(" ")),
    )?;
    if imports(&py, &MODULES) {
        Ok(python)
    } else {
        Err(format!(
            "{py} still cannot import {} after installing them",
            MODULES.join(", ")
        ))
    }
}

/// The interpreter the Python tests use; `None` only when the machine has no
/// Python at all. Panics with the reason when Python exists but the
/// environment cannot be made.
pub fn interpreter(workspace: &Path) -> Option<String> {
    static MAKING: Mutex<()> = Mutex::new(());
    if let Ok(p) = std::env::var("NBEAM_PYTHON") {
        assert!(
            imports(&p, &MODULES),
            "NBEAM_PYTHON={p} cannot import {}",
            MODULES.join(", ")
        );
        return Some(p);
    }
    if !python3_exists() {
        return None;
    }
    // Tests of one binary run in parallel threads: one of them makes it.
    let _guard = MAKING.lock().unwrap_or_else(|e| e.into_inner());
    match ensure_venv(workspace) {
        Ok(p) => Some(p.display().to_string()),
        Err(why) => panic!(
            "the Python tests need .venv with {}: {why}",
            PACKAGES.join(" ")
        ),
    }
}
