//! How a process waits for its next input: block on the event, poll, or —
//! since the schedule is known (tick k at t0 + k Ts) — sleep on an absolute
//! deadline until shortly before the input is due, poll for a bounded
//! window, then fall back to blocking.

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2_bb_posix::signal::SignalHandler;

use crate::clock::{monotonic_ns, sleep_until_ns};
use crate::config::WaitStrategy;
use crate::ipc::{self, Inlet, Ipc, IpcError, Wake};

/// Polls between checks for SIGTERM/SIGINT while spinning.
const SPINS_PER_SIGNAL_CHECK: u32 = 1 << 12;

/// How a process waits for its next input (a role's is resolved once, in
/// [`crate::config::RoleSettings`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaitPolicy {
    pub strategy: WaitStrategy,
    /// Hybrid: wake this long before the input is due.
    pub prewake_ns: u64,
    /// Hybrid: poll at most this long before blocking.
    pub spin_ns: u64,
}

impl WaitPolicy {
    pub fn event() -> WaitPolicy {
        WaitPolicy {
            strategy: WaitStrategy::Event,
            prewake_ns: 0,
            spin_ns: 0,
        }
    }

    /// Begin a tick scheduled at `scheduled_ns` on time: an absolute sleep,
    /// which wakes late by the timer slack plus the wake-up cost, and with
    /// `hybrid` or `spin` a poll of the clock over the last `prewake` before
    /// the tick.
    pub fn start_tick(&self, scheduled_ns: u64) {
        let sleep_to = match self.strategy {
            WaitStrategy::Event | WaitStrategy::Poll => scheduled_ns,
            WaitStrategy::Hybrid => scheduled_ns.saturating_sub(self.prewake_ns),
            WaitStrategy::Spin => 0,
        };
        if sleep_to > monotonic_ns() {
            sleep_until_ns(sleep_to);
        }
        while monotonic_ns() < scheduled_ns {
            std::hint::spin_loop();
        }
    }

    /// Wait until `ready()` holds or `deadline_ns` passes, blocking (if at
    /// all) on the input's `listener`. `expected_ns` is when the input is
    /// due, if the schedule says. `drain` consumes the input's pending
    /// events. Returns `TerminationRequested` on SIGTERM or SIGINT.
    pub fn wait(
        &self,
        listener: &Listener<Ipc>,
        mut ready: impl FnMut() -> bool,
        mut drain: impl FnMut(),
        expected_ns: Option<u64>,
        deadline_ns: u64,
    ) -> Result<Wake, IpcError> {
        match self.strategy {
            // `Poll` is the logger's (validation keeps it off the stages).
            WaitStrategy::Event | WaitStrategy::Poll => {
                if ready() {
                    return Ok(Wake::Checked);
                }
                ipc::wait_one(listener, until(deadline_ns))
            }
            WaitStrategy::Spin => Ok(spin(&mut ready, &mut drain, deadline_ns)),
            WaitStrategy::Hybrid => {
                if let Some(due) = expected_ns {
                    let wake = due.saturating_sub(self.prewake_ns);
                    if wake > monotonic_ns() && wake < deadline_ns && !ready() {
                        sleep_until_ns(wake);
                    }
                }
                let window = (monotonic_ns() + self.spin_ns).min(deadline_ns);
                if spin(&mut ready, &mut drain, window) == Wake::TerminationRequested {
                    return Ok(Wake::TerminationRequested);
                }
                if ready() || monotonic_ns() >= deadline_ns {
                    return Ok(Wake::Checked);
                }
                ipc::wait_one(listener, until(deadline_ns))
            }
        }
    }

    /// [`WaitPolicy::wait`] for the next sample of `inlet`.
    pub fn wait_on<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        inlet: &Inlet<T>,
        expected_ns: Option<u64>,
        deadline_ns: u64,
    ) -> Result<Wake, IpcError> {
        self.wait(
            inlet.listener(),
            || inlet.has_samples(),
            || inlet.drain(),
            expected_ns,
            deadline_ns,
        )
    }
}

fn until(deadline_ns: u64) -> Duration {
    Duration::from_nanos(deadline_ns.saturating_sub(monotonic_ns()))
}

fn spin(ready: &mut impl FnMut() -> bool, drain: &mut impl FnMut(), until_ns: u64) -> Wake {
    let mut n: u32 = 0;
    loop {
        if ready() {
            // The sender notified as well; consume it so a later block waits.
            drain();
            return Wake::Checked;
        }
        if monotonic_ns() >= until_ns {
            return Wake::Checked;
        }
        n = n.wrapping_add(1);
        if n % SPINS_PER_SIGNAL_CHECK == 0 && SignalHandler::termination_requested() {
            return Wake::TerminationRequested;
        }
        // With more pollers than cores (three loop stages and the logger on
        // two cores), a bare PAUSE loop holds the core until the scheduler's
        // tick while the stage it waits for is runnable beside it: a
        // lockstep run went from 0.7 s to 75 s. Yielding hands the core over
        // and costs well under a microsecond when nothing else is runnable.
        std::thread::yield_now();
    }
}

/// Wakes every `interval_ns` on an absolute schedule, for a process that
/// takes whatever is waiting rather than waking on each sample.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    interval_ns: u64,
    next_ns: u64,
}

impl Pacer {
    pub fn new(interval_ns: u64) -> Pacer {
        Pacer {
            interval_ns,
            next_ns: monotonic_ns() + interval_ns,
        }
    }

    /// Sleep to the next wake-up; `TerminationRequested` on SIGTERM or SIGINT.
    pub fn wait(&mut self) -> Wake {
        sleep_until_ns(self.next_ns);
        // A late wake-up moves the schedule rather than catching up in a burst.
        self.next_ns = (self.next_ns + self.interval_ns).max(monotonic_ns());
        if SignalHandler::termination_requested() {
            Wake::TerminationRequested
        } else {
            Wake::Checked
        }
    }
}
