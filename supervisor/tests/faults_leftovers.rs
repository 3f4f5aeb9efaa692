//! Fault injection, what a run leaves: a run killed outright with all its
//! processes leaves its iceoryx2 resources for the next run to remove, and
//! a running pipeline's shared memory is closed to every other user.

mod common;

use std::collections::BTreeSet;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::faults::{assert_nothing_left, ipc_files, services_under, wait_for_rows, Run};
use common::{alive, exclusive, summary_pids, wait_for, Scratch};

/// A run whose supervisor and children all died by SIGKILL leaves its
/// iceoryx2 resources behind; the next run removes them, says how many
/// stale nodes it removed, and succeeds.
#[test]
fn the_next_run_removes_what_a_killed_run_left_behind() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-stale");
    let mut run = Run::realtime(&scratch, "killed");
    let run_dir = run.run_dir();
    let old_prefix = run.prefix();
    wait_for_rows(&run_dir, 300, Duration::from_secs(15));
    let children = run.kill_everything();
    assert_eq!(children.len(), 4, "children {children:?}");
    wait_for(Duration::from_secs(5), Duration::from_millis(10), || {
        let still = alive(&children);
        still
            .is_empty()
            .then_some(())
            .ok_or(format!("still alive: {still:?}"))
    });
    let left: BTreeSet<PathBuf> = ipc_files().difference(&run.before).cloned().collect();
    assert!(!left.is_empty(), "the killed run left nothing to clean");
    assert!(!services_under(&old_prefix).is_empty());

    let mut next = Run::start(&scratch, "next", &["--duration", "0.3"]);
    let f = next.finish(Duration::from_secs(30));
    let s = &f.summary;
    assert_eq!(f.code, Some(0), "{s:#} {}", f.stderr);
    // The supervisor and the four roles of the killed run.
    let cleaned = s["stale_nodes_cleaned"]
        .as_u64()
        .expect("stale_nodes_cleaned");
    assert!(cleaned >= 5, "stale nodes cleaned {cleaned}");
    let still: Vec<_> = left.iter().filter(|f| f.exists()).collect();
    assert!(still.is_empty(), "not cleaned: {still:?}");
    assert!(services_under(&old_prefix).is_empty());
    let mut pids = next.pids.clone();
    pids.extend(summary_pids(s));
    let prefix = s["prefix"].as_str().expect("prefix").to_string();
    assert_nothing_left(&run.before, &pids, &prefix, "after the stale run");
}

/// A command running `argv` as user `nobody`, if this machine can do that.
fn as_nobody(argv: &[&str]) -> Option<Command> {
    // SAFETY: getuid(2) has no preconditions.
    if unsafe { libc::getuid() } != 0 {
        return None;
    }
    let setpriv = ["/usr/bin/setpriv", "/bin/setpriv"]
        .into_iter()
        .find(|p| Path::new(p).is_file())?;
    let mut cmd = Command::new(setpriv);
    // In the run's own domain, so that a refusal is the permissions' doing.
    common::domain().isolate(&mut cmd);
    cmd.args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .args(argv)
        .stdin(Stdio::null());
    Some(cmd)
}

/// The run's shared memory is its owner's: every file iceoryx2 creates for
/// it in /dev/shm (and /tmp/iceoryx2) has no group or other permission bits,
/// another user can open none of them, and a role started by another user
/// on the run's prefix cannot join it (the run goes on undisturbed).
#[test]
fn the_run_s_shared_memory_is_accessible_to_its_owner_only() {
    let _machine = exclusive();
    let scratch = Scratch::new("fault-access");
    let mut run = Run::start(&scratch, "run", &["--duration", "2"]);
    let run_dir = run.run_dir();
    let prefix = run.prefix();
    run.note_children();
    wait_for_rows(&run_dir, 200, Duration::from_secs(15));
    let files: Vec<PathBuf> = ipc_files().difference(&run.before).cloned().collect();
    let shm: Vec<&PathBuf> = files.iter().filter(|f| f.starts_with("/dev/shm")).collect();
    assert!(!shm.is_empty(), "no shared memory for the run");
    // SAFETY: getuid(2) has no preconditions.
    let uid = unsafe { libc::getuid() };
    let mut open_to_others = Vec::new();
    for f in &files {
        let Ok(meta) = std::fs::symlink_metadata(f) else {
            continue; // removed meanwhile
        };
        if meta.is_dir() {
            continue;
        }
        assert_eq!(meta.uid(), uid, "{}", f.display());
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            open_to_others.push(format!("{} {mode:o}", f.display()));
        }
    }
    assert!(
        open_to_others.is_empty(),
        "readable or writable by others: {open_to_others:?}"
    );

    let intruder_dir = scratch.0.join("intruder");
    std::fs::create_dir_all(&intruder_dir).expect("intruder dir");
    std::fs::set_permissions(&intruder_dir, std::fs::Permissions::from_mode(0o777)).expect("chmod");
    let scenario = run_dir.join("scenario.toml");
    let shm_args: Vec<&str> = shm.iter().map(|p| p.to_str().expect("utf-8")).collect();
    let mut script = vec![
        "/bin/sh",
        "-c",
        r#"for f; do if : 2>/dev/null <"$f"; then echo "$f"; fi; done"#,
        "sh",
    ];
    script.extend(&shm_args);
    match as_nobody(&script) {
        None => eprintln!("skipped the other-user checks: cannot run a process as nobody"),
        Some(mut cmd) => {
            let out = cmd.output().expect("sh as nobody");
            let opened = String::from_utf8_lossy(&out.stdout);
            assert!(opened.trim().is_empty(), "nobody opened: {opened}");
            let exe = env!("CARGO_BIN_EXE_supervisor");
            let argv = [
                exe,
                "node",
                "controller",
                "--scenario",
                scenario.to_str().expect("utf-8"),
                "--prefix",
                &prefix,
                "--run-dir",
                intruder_dir.to_str().expect("utf-8"),
            ];
            let out = as_nobody(&argv)
                .expect("as nobody")
                .output()
                .expect("intruder runs");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "another user joined the run: {err}");
            assert!(err.contains("controller"), "{err}");
        }
    }
    let f = run.finish(Duration::from_secs(30));
    let s = &f.summary;
    assert_eq!(f.code, Some(0), "{s:#}");
    assert_eq!(s["pipeline"]["samples_lost"], 0);
    assert_eq!(s["pipeline"]["duplicates"], 0);
    run.assert_nothing_left(s, &prefix, "access");
}
