//! The machine's floor: one thread sleeping to a loop's schedule with
//! nothing else to do, so its lateness is what the machine gives any
//! process under the same settings.

use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::config::ProcessConfig;
use nbeam_shared::node::{ns_histogram, Percentiles};
use nbeam_shared::rt;
use nbeam_shared::wait::WaitPolicy;

/// The floor at one rate.
#[derive(Debug, Clone, Copy)]
pub struct Floor {
    pub lateness: Percentiles,
    /// Ticks later than one period: what would be a miss in the loop.
    pub misses: u64,
    /// The thread's CPU time over the ticks, s.
    pub cpu_s: f64,
}

/// Tick `steps` times every `ts_ns`, each tick started with `policy`, in a
/// thread of its own under `cfg` (timer slack is per thread, so it sets
/// its own).
pub fn measure(
    ts_ns: u64,
    steps: u64,
    policy: WaitPolicy,
    cfg: Option<ProcessConfig>,
) -> anyhow::Result<Floor> {
    let worker = std::thread::spawn(move || {
        let _ = rt::apply(cfg.as_ref());
        let mut lateness = ns_histogram();
        let mut misses = 0;
        let cpu0 = thread_cpu_ns();
        let t0 = monotonic_ns() + 2_000_000;
        for k in 0..steps {
            let scheduled = t0 + k * ts_ns;
            policy.start_tick(scheduled);
            let late = monotonic_ns() - scheduled;
            lateness.saturating_record(late);
            misses += u64::from(late > ts_ns);
        }
        Floor {
            lateness: Percentiles::of(&lateness),
            misses,
            cpu_s: (thread_cpu_ns() - cpu0) as f64 / 1e9,
        }
    });
    worker
        .join()
        .map_err(|_| anyhow::anyhow!("the floor measurement's thread panicked"))
}

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}
