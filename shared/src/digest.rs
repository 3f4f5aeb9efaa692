//! A digest of a trajectory: FNV-1a (64 bit) over the IEEE-754 bit patterns
//! of every logged value, so two runs with equal digests took bit-identical
//! paths. It is a fingerprint for equality, not a cryptographic hash.

use crate::record::StepRecord;

const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrajectoryDigest(u64);

impl Default for TrajectoryDigest {
    fn default() -> Self {
        TrajectoryDigest(OFFSET)
    }
}

impl TrajectoryDigest {
    #[inline]
    pub fn push(&mut self, record: &StepRecord) {
        self.push_u64(record.seq);
        for v in record.digest_fields() {
            self.push_u64(v.to_bits());
        }
    }

    #[inline]
    fn push_u64(&mut self, v: u64) {
        self.push_bytes(&v.to_le_bytes());
    }

    #[inline]
    fn push_bytes(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            self.0 ^= u64::from(byte);
            self.0 = self.0.wrapping_mul(PRIME);
        }
    }

    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_bit_changes_the_digest() {
        let r = StepRecord {
            u: 1.0,
            ..StepRecord::default()
        };
        let mut a = TrajectoryDigest::default();
        a.push(&r);
        let mut b = TrajectoryDigest::default();
        b.push(&StepRecord {
            u: f64::from_bits(1.0f64.to_bits() ^ 1),
            ..r
        });
        assert_ne!(a, b);
        let mut c = TrajectoryDigest::default();
        c.push(&r);
        assert_eq!(a, c);
    }

    #[test]
    fn fnv1a_published_test_vectors() {
        for (input, expected) in [
            (&b""[..], 0xcbf2_9ce4_8422_2325u64),
            (&b"a"[..], 0xaf63_dc4c_8601_ec8c),
            (&b"foobar"[..], 0x8594_4171_f739_67e8),
        ] {
            let mut d = TrajectoryDigest::default();
            d.push_bytes(input);
            assert_eq!(d.0, expected, "{input:?}");
        }
    }
}
