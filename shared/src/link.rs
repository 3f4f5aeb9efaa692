//! Samples on a link between hosts: a frame is a small header and the
//! sample's own fixed-layout bytes, and everything that arrives is judged
//! before it is used. A link carries bytes from a foreign machine, so a
//! frame is accepted only if it is exactly one sample of the expected type
//! from a build of the same ABI, every value a stage computes with is
//! finite, and its period is new; anything else is rejected with its reason
//! and counted, never applied.
//!
//! Frame: `MAGIC` (4 bytes, the sender's byte order), `ABI_VERSION` (u32),
//! the FNV-1a hash of the sample's type name (u64), the payload length
//! (u32), the dwell (u64 ns: how long the sample's period spent on the
//! sending host since its input arrived, 0 where it begins there), then the
//! payload. Fields are in the sender's byte order; a host of
//! the other order fails the magic check, which says so.

use serde::{Deserialize, Serialize};

use crate::abi::ABI_VERSION;
use crate::node::Sequenced;
use crate::samples::Described;

/// "NBL1" read as a little-endian u32 by a host of the same order.
pub const MAGIC: u32 = u32::from_le_bytes(*b"NBL1");

/// How many periods a frame may skip ahead of the one expected: more than
/// a day at 1 kHz.
pub const MAX_AHEAD: u64 = 1 << 27;

/// Bytes before the payload.
pub const HEADER_LEN: usize = 4 + 4 + 8 + 4 + 8;

/// Why a frame was not accepted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Rejection {
    #[error("a frame of {len} bytes is shorter than the {HEADER_LEN}-byte header")]
    TooShort { len: usize },
    #[error("the frame comes from a host of the other byte order")]
    ByteOrder,
    #[error("not a frame of this project (magic {magic:#010x})")]
    Magic { magic: u32 },
    #[error(
        "ABI version {got}, this build speaks {ABI_VERSION}: run the same release on both hosts"
    )]
    Abi { got: u32 },
    #[error("a sample of another type (type hash {hash:#018x}) where {expected} was expected")]
    ForeignType { hash: u64, expected: &'static str },
    #[error("{sample}: payload of {got} bytes, the sample is {expected}")]
    Length {
        sample: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{sample} {seq}: a value is not finite")]
    NonFinite { sample: &'static str, seq: u64 },
    #[error("{sample} {seq}: further ahead than any sender gets (expected {expected})")]
    Ahead {
        sample: &'static str,
        seq: u64,
        expected: u64,
    },
    #[error("{sample} {seq}: period already passed (expected {expected} or later)")]
    Stale {
        sample: &'static str,
        seq: u64,
        expected: u64,
    },
}

/// The FNV-1a hash of a type name: what a frame says it carries.
pub const fn type_hash(name: &str) -> u64 {
    let bytes = name.as_bytes();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    h
}

/// A sample as it crossed, with the sender's dwell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame<T> {
    pub sample: T,
    pub dwell_ns: u64,
}

/// Replace `buf` with the frame of `sample`.
pub fn encode<T: Described>(sample: &T, dwell_ns: u64, buf: &mut Vec<u8>) {
    let payload = sample.as_bytes();
    buf.clear();
    buf.extend_from_slice(&MAGIC.to_ne_bytes());
    buf.extend_from_slice(&ABI_VERSION.to_ne_bytes());
    buf.extend_from_slice(&type_hash(T::DESC.type_name).to_ne_bytes());
    buf.extend_from_slice(&(payload.len() as u32).to_ne_bytes());
    buf.extend_from_slice(&dwell_ns.to_ne_bytes());
    buf.extend_from_slice(payload);
}

fn field<const N: usize>(bytes: &[u8], at: usize) -> [u8; N] {
    let mut out = [0; N];
    out.copy_from_slice(&bytes[at..at + N]);
    out
}

/// The sample of type `T` that `frame` holds, checked for its form only
/// (header, type, length); [`Inlet::accept`] also judges its values.
pub fn decode<T: Described>(frame: &[u8]) -> Result<Frame<T>, Rejection> {
    if frame.len() < HEADER_LEN {
        return Err(Rejection::TooShort { len: frame.len() });
    }
    let magic = u32::from_ne_bytes(field(frame, 0));
    if magic != MAGIC {
        return Err(if magic == MAGIC.swap_bytes() {
            Rejection::ByteOrder
        } else {
            Rejection::Magic { magic }
        });
    }
    let abi = u32::from_ne_bytes(field(frame, 4));
    if abi != ABI_VERSION {
        return Err(Rejection::Abi { got: abi });
    }
    let hash = u64::from_ne_bytes(field(frame, 8));
    if hash != type_hash(T::DESC.type_name) {
        return Err(Rejection::ForeignType {
            hash,
            expected: T::DESC.type_name,
        });
    }
    let declared = u32::from_ne_bytes(field(frame, 16)) as usize;
    let payload = &frame[HEADER_LEN..];
    let length_error = Rejection::Length {
        sample: T::DESC.type_name,
        expected: T::DESC.size,
        got: payload.len(),
    };
    if declared != payload.len() {
        return Err(length_error);
    }
    let dwell_ns = u64::from_ne_bytes(field(frame, 20));
    let sample = T::from_bytes(payload).ok_or(length_error)?;
    Ok(Frame { sample, dwell_ns })
}

/// Frames rejected on one inlet, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejected {
    pub malformed: u64,
    pub foreign: u64,
    pub non_finite: u64,
    /// Of a period already passed, or further ahead than any sender gets.
    pub stale: u64,
}

impl Rejected {
    pub fn total(&self) -> u64 {
        self.malformed + self.foreign + self.non_finite + self.stale
    }

    fn count(&mut self, r: &Rejection) {
        match r {
            Rejection::TooShort { .. } | Rejection::Length { .. } => self.malformed += 1,
            Rejection::ByteOrder | Rejection::Magic { .. } | Rejection::Abi { .. } => {
                self.foreign += 1
            }
            Rejection::ForeignType { .. } => self.foreign += 1,
            Rejection::NonFinite { .. } => self.non_finite += 1,
            Rejection::Stale { .. } | Rejection::Ahead { .. } => self.stale += 1,
        }
    }
}

/// One topic's receiving end of a link: the next period it expects and
/// what it has rejected.
#[derive(Debug, Clone, Default)]
pub struct Inlet {
    expected_seq: u64,
    rejected: Rejected,
}

impl Inlet {
    pub fn new() -> Inlet {
        Inlet::default()
    }

    /// The sample `frame` holds if it is one to use: of type `T`, finite,
    /// and of a period not yet passed (the end marker included).
    pub fn accept<T: Described + Sequenced>(
        &mut self,
        frame: &[u8],
    ) -> Result<Frame<T>, Rejection> {
        let judged = decode::<T>(frame).and_then(|f| {
            self.judge(f.sample).map(|sample| Frame {
                sample,
                dwell_ns: f.dwell_ns,
            })
        });
        if let Err(r) = &judged {
            self.rejected.count(r);
        }
        judged
    }

    fn judge<T: Described + Sequenced>(&mut self, s: T) -> Result<T, Rejection> {
        let sample = T::DESC.type_name;
        if s.seq() < self.expected_seq {
            return Err(Rejection::Stale {
                sample,
                seq: s.seq(),
                expected: self.expected_seq,
            });
        }
        // The end marker carries zeros where a period's values would be.
        if !s.is_end() && !s.finite() {
            return Err(Rejection::NonFinite {
                sample,
                seq: s.seq(),
            });
        }
        // A period this far ahead is no sender's: one such frame would
        // make every later one stale.
        let Some(next) = s
            .seq()
            .checked_add(1)
            .filter(|_| s.seq() - self.expected_seq <= MAX_AHEAD)
        else {
            return Err(Rejection::Ahead {
                sample,
                seq: s.seq(),
                expected: self.expected_seq,
            });
        };
        self.expected_seq = next;
        Ok(s)
    }

    /// Count a rejection this inlet's caller made itself (a topic judged
    /// by other rules than `accept`'s) and hand it back.
    pub fn reject(&mut self, r: Rejection) -> Rejection {
        self.rejected.count(&r);
        r
    }

    pub fn rejected(&self) -> Rejected {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::{Command, Measurement, FLAG_END};
    use proptest::prelude::*;

    fn command(seq: u64, u: f64) -> Command {
        Command {
            seq,
            stamp_ns: 1_000 + seq,
            u,
            d_hat: 0.5,
            s: -0.25,
            s2: 0.125,
            ..Command::default()
        }
    }

    /// Whether a rejection is the one a case expects.
    type IsRejection = fn(&Rejection) -> bool;

    fn frame<T: Described>(s: &T) -> Vec<u8> {
        let mut buf = Vec::new();
        encode(s, 0, &mut buf);
        buf
    }

    #[test]
    fn a_frame_is_its_header_and_the_samples_own_bytes() {
        let c = command(7, 1.5);
        let f = frame(&c);
        assert_eq!(f.len(), HEADER_LEN + Command::DESC.size);
        assert_eq!(&f[HEADER_LEN..], c.as_bytes());
        assert_eq!(&f[..4], b"NBL1");
    }

    #[test]
    fn every_form_of_wrong_frame_is_named() {
        let good = frame(&command(1, 2.0));
        let mut inlet = Inlet::new();
        let cases: Vec<(Vec<u8>, IsRejection)> = vec![
            (good[..HEADER_LEN - 1].to_vec(), |r| {
                matches!(r, Rejection::TooShort { .. })
            }),
            (
                {
                    let mut f = good.clone();
                    f[..4].reverse();
                    f
                },
                |r| *r == Rejection::ByteOrder,
            ),
            (
                {
                    let mut f = good.clone();
                    f[0] = b'X';
                    f
                },
                |r| matches!(r, Rejection::Magic { .. }),
            ),
            (
                {
                    let mut f = good.clone();
                    f[4..8].copy_from_slice(&(ABI_VERSION + 1).to_ne_bytes());
                    f
                },
                |r| matches!(r, Rejection::Abi { .. }),
            ),
            (frame(&Measurement::default()), |r| {
                matches!(r, Rejection::ForeignType { .. })
            }),
            (
                {
                    let mut f = good.clone();
                    f.push(0);
                    f
                },
                |r| matches!(r, Rejection::Length { .. }),
            ),
            (frame(&command(2, f64::NAN)), |r| {
                matches!(r, Rejection::NonFinite { .. })
            }),
        ];
        for (i, (bytes, is)) in cases.iter().enumerate() {
            let r = inlet.accept::<Command>(bytes).expect_err("a wrong frame");
            assert!(is(&r), "case {i}: {r}");
        }
        assert_eq!(
            inlet.rejected(),
            Rejected {
                malformed: 2,
                foreign: 4,
                non_finite: 1,
                stale: 0
            }
        );
    }

    #[test]
    fn a_period_already_passed_is_stale_and_the_end_marker_passes_with_its_zeros() {
        let mut inlet = Inlet::new();
        assert!(inlet.accept::<Command>(&frame(&command(5, 1.0))).is_ok());
        let again = inlet.accept::<Command>(&frame(&command(5, 1.0)));
        assert!(matches!(
            again,
            Err(Rejection::Stale {
                seq: 5,
                expected: 6,
                ..
            })
        ));
        let older = inlet.accept::<Command>(&frame(&command(3, 1.0)));
        assert!(matches!(older, Err(Rejection::Stale { .. })));
        let end = Command {
            seq: 9,
            flags: FLAG_END,
            u: f64::NAN,
            ..Command::default()
        };
        assert_eq!(
            inlet.accept::<Command>(&frame(&end)).map(|f| f.sample.seq),
            Ok(9)
        );
        assert_eq!(inlet.rejected().stale, 2);
    }

    #[test]
    fn a_period_from_far_ahead_is_refused_and_does_not_lock_the_inlet() {
        let mut inlet = Inlet::new();
        for seq in [u64::MAX, MAX_AHEAD + 1] {
            let r = inlet.accept::<Command>(&frame(&command(seq, 1.0)));
            assert!(matches!(r, Err(Rejection::Ahead { .. })), "{seq}: {r:?}");
        }
        assert!(inlet.accept::<Command>(&frame(&command(0, 1.0))).is_ok());
        assert!(inlet
            .accept::<Command>(&frame(&command(MAX_AHEAD + 1, 1.0)))
            .is_ok());
        assert_eq!(inlet.rejected().stale, 2);
    }

    proptest! {
        /// Whatever bytes arrive, the inlet answers without panicking, and
        /// it accepts only what is a well-formed frame of a finite command.
        #[test]
        fn any_bytes_are_judged_and_only_frames_of_the_type_pass(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
            let mut inlet = Inlet::new();
            if let Ok(Frame { sample: c, dwell_ns }) = inlet.accept::<Command>(&bytes) {
                let mut again = Vec::new();
                encode(&c, dwell_ns, &mut again);
                prop_assert_eq!(again, bytes);
                prop_assert!(c.u.is_finite());
            } else {
                prop_assert_eq!(inlet.rejected().total(), 1);
            }
        }

        /// A finite command of any period a fresh inlet takes crosses bit
        /// for bit, its dwell too.
        #[test]
        fn a_finite_sample_crosses_bit_for_bit(seq in 0u64..=MAX_AHEAD, u in -1e6f64..1e6, d in -1e3f64..1e3, dwell in any::<u64>()) {
            let c = Command { d_hat: d, ..command(seq, u) };
            let mut buf = Vec::new();
            encode(&c, dwell, &mut buf);
            let got = Inlet::new().accept::<Command>(&buf).expect("accepted");
            prop_assert_eq!(got.sample.as_bytes(), c.as_bytes());
            prop_assert_eq!(got.dwell_ns, dwell);
        }
    }
}
