//! The loop over Unix datagram sockets, as a user would write it by hand:
//! one bound socket per stage, blocking receives, the samples' own bytes.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::Duration;

use nbeam_loop_kernel::{PlantLink, StageLink};
use nbeam_shared::clock::monotonic_ns;
use nbeam_shared::samples::{Command, Described};
use nbeam_shared::Role;

use crate::wire::Wire;

use super::socket;

/// A stage's socket and where its output goes.
pub struct Link {
    sock: UnixDatagram,
    next: PathBuf,
    buf: [u8; 256],
    out: Vec<u8>,
    rejected: u64,
}

impl Link {
    /// `role`'s socket in `dir`, sending to `next`'s.
    pub fn bind(dir: &Path, role: Role, next: Role) -> anyhow::Result<Link> {
        let own = socket(dir, role);
        let _ = std::fs::remove_file(&own);
        Ok(Link {
            sock: UnixDatagram::bind(&own)?,
            next: socket(dir, next),
            buf: [0; 256],
            out: Vec::with_capacity(256),
            rejected: 0,
        })
    }

    /// Send `value` to the next stage; while its socket is not bound yet
    /// (the row is starting) the datagram is dropped, as a probe may be.
    fn put<T: Described>(&mut self, value: &T) -> anyhow::Result<()> {
        value.encode(&mut self.out);
        match self.sock.send_to(&self.out, &self.next) {
            Ok(_) => Ok(()),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::NotFound | std::io::ErrorKind::ConnectionRefused
                ) =>
            {
                Ok(())
            }
            Err(e) => Err(anyhow::anyhow!("sending to {}: {e}", self.next.display())),
        }
    }

    /// One datagram as a `T`, `None` (counted) if it is not one.
    fn take<T: Described>(&mut self, n: usize) -> Option<T> {
        let value = T::decode(&self.buf[..n]).ok();
        self.rejected += u64::from(value.is_none());
        value
    }
}

impl PlantLink for Link {
    fn send(&mut self, m: &nbeam_shared::samples::Measurement) -> anyhow::Result<()> {
        self.put(m)
    }

    fn recv_until(&mut self, deadline_ns: u64) -> anyhow::Result<Option<Command>> {
        loop {
            let left = deadline_ns.saturating_sub(monotonic_ns());
            if left == 0 {
                return Ok(None);
            }
            self.sock
                .set_read_timeout(Some(Duration::from_nanos(left)))?;
            match self.sock.recv(&mut self.buf) {
                Ok(n) => {
                    if let Some(c) = self.take(n) {
                        return Ok(Some(c));
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return Ok(None)
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }
}

impl<I: Described, O: Described> StageLink<I, O> for Link {
    fn recv(&mut self) -> anyhow::Result<Option<I>> {
        loop {
            let n = self.sock.recv(&mut self.buf)?;
            if let Some(v) = self.take(n) {
                return Ok(Some(v));
            }
        }
    }

    fn send(&mut self, out: &O) -> anyhow::Result<()> {
        self.put(out)
    }

    fn rejected(&self) -> u64 {
        self.rejected
    }
}
