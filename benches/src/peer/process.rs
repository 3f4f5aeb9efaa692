//! Starting and stopping a row's processes.

use std::process::{Child, Command as Process};
use std::time::{Duration, Instant};

use anyhow::Context;

/// A process of a row, by what it is.
pub struct Running {
    pub name: String,
    pub child: Child,
}

pub fn start(name: impl Into<String>, cmd: &mut Process) -> anyhow::Result<Running> {
    let name = name.into();
    let child = cmd
        .spawn()
        .with_context(|| format!("starting {name} ({:?})", cmd.get_program()))?;
    Ok(Running { name, child })
}

/// Start each of `cmds`; if one cannot start, stop those that did.
pub fn start_all(cmds: Vec<(String, Process)>) -> anyhow::Result<Vec<Running>> {
    let mut running = Vec::new();
    for (name, mut cmd) in cmds {
        match start(name, &mut cmd) {
            Ok(r) => running.push(r),
            Err(e) => {
                stop_all(&mut running);
                return Err(e);
            }
        }
    }
    Ok(running)
}

/// SIGTERM, then SIGKILL to what has not ended within a second, so that
/// processes that can clean up their shared memory do.
pub fn stop_all(running: &mut [Running]) {
    for r in running.iter_mut() {
        // Only a child not yet reaped: a reaped one's pid may be another's.
        if matches!(r.child.try_wait(), Ok(None)) {
            // SAFETY: kill(2) on the pid of a child not yet waited for.
            unsafe { libc::kill(r.child.id() as libc::pid_t, libc::SIGTERM) };
        }
    }
    let until = Instant::now() + Duration::from_secs(1);
    for r in running.iter_mut() {
        while Instant::now() < until && matches!(r.child.try_wait(), Ok(None)) {
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = r.child.kill();
        let _ = r.child.wait();
    }
}

/// CPU time of every child this process has waited for, s.
pub fn children_cpu_s() -> f64 {
    // SAFETY: getrusage writes one rusage.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut u) };
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 / 1e6;
    s(u.ru_utime) + s(u.ru_stime)
}
