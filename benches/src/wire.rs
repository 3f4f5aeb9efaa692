//! The samples as datagrams for the socket transport: exactly the bytes the
//! sample occupies in shared memory (every described sample is made of
//! fields that tile it, padding included), so the two transports move equal
//! payloads.

use std::fmt;

use nbeam_shared::samples::Described;

/// A sample that travels as a datagram.
pub trait Wire: Sized {
    /// Replace the contents of `buf` with this sample's bytes.
    fn encode(&self, buf: &mut Vec<u8>);
    /// The sample `bytes` holds, which must be exactly one.
    fn decode(bytes: &[u8]) -> Result<Self, WireError>;
}

/// A datagram that does not hold exactly one sample of the expected type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WireError {
    pub sample: &'static str,
    pub len: usize,
}

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "a datagram of {} bytes is not one {}",
            self.len, self.sample
        )
    }
}

impl std::error::Error for WireError {}

impl<T: Described> Wire for T {
    fn encode(&self, buf: &mut Vec<u8>) {
        buf.clear();
        buf.extend_from_slice(self.as_bytes());
    }

    fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        T::from_bytes(bytes).ok_or(WireError {
            sample: T::DESC.rust_name,
            len: bytes.len(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nbeam_shared::samples::{Command, Estimate, Measurement};

    fn measurement() -> Measurement {
        Measurement {
            seq: 7,
            t: 0.25,
            stamp_ns: u64::MAX - 3,
            y: -1.5,
            x_measured: [2.0, f64::MIN_POSITIVE],
            u_applied: 3.5,
            flags: nbeam_shared::samples::FLAG_END,
            _pad: 9,
        }
    }

    fn estimate() -> Estimate {
        Estimate {
            seq: 8,
            stamp_ns: 123,
            x_hat: [0.5, -0.25],
            k1_hat: 97.4,
            p_diag: [1.0, 2.0, 3.0],
            flags: 5,
            _pad: 6,
        }
    }

    fn command() -> Command {
        Command {
            seq: 9,
            stamp_ns: 456,
            u: -0.125,
            d_hat: 4.0,
            s: 5.0,
            s2: 6.0,
            flags: 1,
            _pad: 2,
        }
    }

    /// A datagram as long as the shared-memory sample, decoding to it, and
    /// refusing one byte less or more.
    fn travels_whole<T: Wire + PartialEq + fmt::Debug>(sample: T) {
        let mut buf = Vec::new();
        sample.encode(&mut buf);
        assert_eq!(buf.len(), std::mem::size_of::<T>());
        assert_eq!(T::decode(&buf), Ok(sample));
        let len = buf.len();
        assert_eq!(T::decode(&buf[..len - 1]).unwrap_err().len, len - 1);
        buf.push(0);
        assert_eq!(T::decode(&buf).unwrap_err().len, len + 1);
    }

    #[test]
    fn every_sample_travels_whole_as_many_bytes_as_in_shared_memory() {
        travels_whole(measurement());
        travels_whole(estimate());
        travels_whole(command());
    }

    #[test]
    fn encoding_replaces_what_the_buffer_held() {
        let mut buf = vec![0xAA; 200];
        command().encode(&mut buf);
        assert_eq!(Command::decode(&buf), Ok(command()));
    }

    #[test]
    fn a_datagram_of_the_wrong_type_is_refused_with_its_name() {
        let mut buf = Vec::new();
        command().encode(&mut buf);
        let e = Estimate::decode(&buf).unwrap_err();
        assert_eq!(e.to_string(), "a datagram of 56 bytes is not one Estimate");
    }
}
