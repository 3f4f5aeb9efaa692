//! The samples as datagrams for the socket transport: each field in
//! declaration order, in native byte order, encoded and decoded by value
//! (no memory is reinterpreted). The samples are `#[repr(C)]` with explicit
//! padding fields, so a datagram is as long as the sample iceoryx2 carries
//! in shared memory and the two transports move equal payloads.

use std::fmt;

use nbeam_shared::samples::{Command, Estimate, Measurement};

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

/// The fields of one datagram, read in order.
struct Reader<'a> {
    rest: &'a [u8],
    error: WireError,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8], sample: &'static str) -> Reader<'a> {
        let error = WireError {
            sample,
            len: bytes.len(),
        };
        Reader { rest: bytes, error }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        let (head, rest) = self
            .rest
            .split_first_chunk::<N>()
            .ok_or_else(|| self.error.clone())?;
        self.rest = rest;
        Ok(*head)
    }

    /// `value`, if it used up the datagram.
    fn end<T>(self, value: T) -> Result<T, WireError> {
        if self.rest.is_empty() {
            Ok(value)
        } else {
            Err(self.error)
        }
    }
}

/// A field of a sample: a number, or an array of them.
trait Field: Sized {
    fn put(&self, buf: &mut Vec<u8>);
    fn read(r: &mut Reader) -> Result<Self, WireError>;
}

macro_rules! number_field {
    ($($t:ty),*) => {$(
        impl Field for $t {
            fn put(&self, buf: &mut Vec<u8>) {
                buf.extend_from_slice(&self.to_ne_bytes());
            }
            fn read(r: &mut Reader) -> Result<Self, WireError> {
                r.take().map(<$t>::from_ne_bytes)
            }
        }
    )*};
}

number_field!(u32, u64, f64);

impl<T: Field + Copy + Default, const N: usize> Field for [T; N] {
    fn put(&self, buf: &mut Vec<u8>) {
        self.iter().for_each(|x| x.put(buf));
    }
    fn read(r: &mut Reader) -> Result<Self, WireError> {
        let mut v = [T::default(); N];
        for x in &mut v {
            *x = T::read(r)?;
        }
        Ok(v)
    }
}

/// `Wire` for a sample whose fields are listed in declaration order. The
/// sample is destructured and built with every field named, so a field
/// added to it fails to compile here rather than go unsent.
macro_rules! wire {
    ($($sample:ident { $($field:ident),* $(,)? })*) => {$(
        impl Wire for $sample {
            fn encode(&self, buf: &mut Vec<u8>) {
                let $sample { $($field),* } = *self;
                buf.clear();
                $($field.put(buf);)*
            }

            fn decode(bytes: &[u8]) -> Result<Self, WireError> {
                let mut r = Reader::new(bytes, stringify!($sample));
                let sample = $sample { $($field: Field::read(&mut r)?),* };
                r.end(sample)
            }
        }
    )*};
}

wire! {
    Measurement { seq, t, stamp_ns, y, x_measured, u_applied, flags, _pad }
    Estimate { seq, stamp_ns, x_hat, k1_hat, p_diag, flags, _pad }
    Command { seq, stamp_ns, u, d_hat, s, s2, flags, _pad }
}

#[cfg(test)]
mod tests {
    use super::*;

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
