//! Ctrl-C and SIGTERM: the first asks the tuning to stop after the current
//! generation (which then writes its best so far); the second abandons the
//! generation. In pipeline mode the second is passed on to the handler that
//! was there before (iceoryx2's, which the running pipelines watch, so they
//! stop in order); otherwise the process exits at once with status 130,
//! losing only the generation in flight (history.csv and best.toml are
//! written as each generation ends).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

pub static STOP: AtomicBool = AtomicBool::new(false);
static HITS: AtomicUsize = AtomicUsize::new(0);

const SIGNALS: [libc::c_int; 2] = [libc::SIGINT, libc::SIGTERM];
/// The handler each signal had before ours (0: none to chain to).
static PREVIOUS: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];

pub fn requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

extern "C" fn on_signal(signal: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
    if HITS.fetch_add(1, Ordering::SeqCst) == 0 {
        return;
    }
    let slot = SIGNALS.iter().position(|&s| s == signal).unwrap_or(0);
    let previous = PREVIOUS[slot].load(Ordering::SeqCst);
    if previous == 0 {
        // SAFETY: _exit is async-signal-safe.
        unsafe { libc::_exit(130) }
    }
    // SAFETY: `previous` is a plain one-argument handler that sigaction
    // reported (install() stores only those), called as the kernel would.
    let handler: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(previous) };
    handler(signal);
}

pub fn install() -> std::io::Result<()> {
    for (slot, &signal) in SIGNALS.iter().enumerate() {
        // SAFETY: plain sigaction(2) with a handler that only touches atomics,
        // calls _exit, or chains to the previous plain handler.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            action.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut action.sa_mask);
            let mut old: libc::sigaction = std::mem::zeroed();
            if libc::sigaction(signal, &action, &mut old) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            let plain = old.sa_flags & libc::SA_SIGINFO == 0;
            let h = old.sa_sigaction;
            if plain && h != libc::SIG_DFL && h != libc::SIG_IGN {
                PREVIOUS[slot].store(h, Ordering::SeqCst);
            }
        }
    }
    Ok(())
}
