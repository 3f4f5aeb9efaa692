//! The loop over Unix datagram sockets, as a user would write it by hand:
//! one bound socket per stage, blocking receives, the samples' own bytes.
//! Sends do not block: a stage's queue holds `net.unix.max_dgram_qlen`
//! datagrams (10 by default), and in a ring of blocking sends three full
//! queues wait on each other for ever once the loop falls behind its rate.
//! A datagram that finds its queue full is dropped and counted, as a full
//! iceoryx2 buffer discards.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::Duration;

use nbeam_loop_kernel::{ByteLink, Flagged};
use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::samples::{Described, FLAG_END};
use nbeam_shared::Role;

use crate::wire::Wire;

use super::socket;

/// Milliseconds the end marker waits for room in a full queue.
const END_PATIENCE: u32 = 1000;

/// A stage's socket and where its output goes.
pub struct Link {
    sock: UnixDatagram,
    own: PathBuf,
    next: PathBuf,
    buf: [u8; 256],
    out: Vec<u8>,
    /// Arrivals that were not one sample, and sends dropped on a full queue.
    lost: u64,
}

impl Link {
    /// `role`'s socket in `dir`, sending to `next`'s.
    pub fn bind(dir: &Path, role: Role, next: Role) -> anyhow::Result<Link> {
        let own = socket(dir, role);
        let _ = std::fs::remove_file(&own);
        let sock = UnixDatagram::bind(&own).map_err(|e| {
            anyhow::anyhow!(
                "binding {}: {e} (a shorter TMPDIR helps if the path is too long)",
                own.display()
            )
        })?;
        Ok(Link {
            sock,
            own,
            next: socket(dir, next),
            buf: [0; 256],
            out: Vec::with_capacity(256),
            lost: 0,
        })
    }

    /// One datagram as a `T`, `None` (counted) if it is not one.
    fn take<T: Described>(&mut self, n: usize) -> Option<T> {
        let value = T::decode(&self.buf[..n]).ok();
        self.lost += u64::from(value.is_none());
        value
    }
}

impl ByteLink for Link {
    /// Send `value` to the next stage without blocking. While its socket is
    /// not bound yet (the row is starting) or after it has closed, the
    /// datagram is dropped, as a probe may be; on a full queue it is dropped
    /// and counted, except the end marker, which waits up to a second for
    /// room: without it the next stage would wait out its input timeout.
    fn send_sample<T: Described + Flagged>(&mut self, value: &T) -> anyhow::Result<()> {
        use std::io::ErrorKind::{ConnectionRefused, NotFound, WouldBlock};
        value.encode(&mut self.out);
        let patience = if value.flags() & FLAG_END != 0 {
            END_PATIENCE
        } else {
            0
        };
        for attempt in 0..=patience {
            match send_to_dontwait(&self.sock, &self.out, &self.next) {
                Ok(()) => return Ok(()),
                Err(e) if e.kind() == WouldBlock => {
                    if attempt < patience {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
                Err(e) if matches!(e.kind(), NotFound | ConnectionRefused) => return Ok(()),
                Err(e) => anyhow::bail!("sending to {}: {e}", self.next.display()),
            }
        }
        self.lost += 1;
        Ok(())
    }

    /// The next `T` to arrive by `deadline_ns`.
    fn recv_sample_until<T: Described>(&mut self, deadline_ns: u64) -> anyhow::Result<Option<T>> {
        use std::io::ErrorKind::{TimedOut, WouldBlock};
        loop {
            let left = deadline_ns.saturating_sub(monotonic_ns());
            if left == 0 {
                return Ok(None);
            }
            self.sock
                .set_read_timeout(Some(Duration::from_nanos(left)))?;
            match self.sock.recv(&mut self.buf) {
                Ok(n) => {
                    if let Some(v) = self.take(n) {
                        return Ok(Some(v));
                    }
                }
                Err(e) if matches!(e.kind(), WouldBlock | TimedOut) => return Ok(None),
                Err(e) => anyhow::bail!("receiving on {}: {e}", self.own.display()),
            }
        }
    }

    fn lost(&self) -> u64 {
        self.lost
    }
}

/// `sendto(2)` with `MSG_DONTWAIT`: std's `send_to` has no flags, and a
/// connected datagram socket refuses every sender but its peer (EPERM).
fn send_to_dontwait(sock: &UnixDatagram, bytes: &[u8], to: &Path) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    use std::os::unix::ffi::OsStrExt;
    // SAFETY: sockaddr_un is plain data.
    let mut addr: libc::sockaddr_un = unsafe { std::mem::zeroed() };
    addr.sun_family = libc::AF_UNIX as libc::sa_family_t;
    let path = to.as_os_str().as_bytes();
    if path.len() >= addr.sun_path.len() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{} is too long for a socket address (use a shorter TMPDIR)",
                to.display()
            ),
        ));
    }
    for (d, &b) in addr.sun_path.iter_mut().zip(path) {
        *d = b as libc::c_char;
    }
    // SAFETY: a valid socket, `bytes.len()` readable bytes and a complete
    // sockaddr_un of the size given.
    let n = unsafe {
        libc::sendto(
            sock.as_raw_fd(),
            bytes.as_ptr().cast(),
            bytes.len(),
            libc::MSG_DONTWAIT,
            (&addr as *const libc::sockaddr_un).cast(),
            std::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t,
        )
    };
    if n < 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(())
    }
}
