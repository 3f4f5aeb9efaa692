//! A digest of a trajectory: FNV-1a (64 bit) over the IEEE-754 bit patterns
//! of every logged value, so two runs with equal digests took bit-identical
//! paths. It is a fingerprint for equality, not a cryptographic hash.

use crate::record::{StepRecord, DIGEST_FIELDS};

const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME: u64 = 0x0000_0100_0000_01b3;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TrajectoryDigest(u64);

/// The 64-bit words a record contributes, in order: `seq`, then the bit
/// patterns of its values; each word goes in as its little-endian bytes.
const WORDS: usize = 1 + DIGEST_FIELDS;

#[inline]
fn words(record: &StepRecord) -> [u64; WORDS] {
    let mut w = [record.seq; WORDS];
    for (w, v) in w[1..].iter_mut().zip(record.digest_fields()) {
        *w = v.to_bits();
    }
    w
}

impl Default for TrajectoryDigest {
    fn default() -> Self {
        TrajectoryDigest(OFFSET)
    }
}

impl TrajectoryDigest {
    #[inline]
    pub fn push(&mut self, record: &StepRecord) {
        for w in words(record) {
            self.push_u64(w);
        }
    }

    /// [`TrajectoryDigest::push`] of `records[i]` into `digests[i]`, the
    /// byte chains interleaved. Each byte waits on the previous one's
    /// multiply, so one digest runs at the multiplier's latency; several
    /// independent ones side by side run at its throughput. The digests are
    /// the ones pushing each record in turn gives (tested).
    #[inline]
    pub fn push_side_by_side<const N: usize>(
        digests: &mut [TrajectoryDigest; N],
        records: &[StepRecord; N],
    ) {
        let words = records.each_ref().map(words);
        for w in 0..WORDS {
            for byte in 0..8 {
                for (d, words) in digests.iter_mut().zip(&words) {
                    d.0 ^= (words[w] >> (8 * byte)) & 0xff;
                    d.0 = d.0.wrapping_mul(PRIME);
                }
            }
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
    fn side_by_side_digests_are_the_digests_one_at_a_time() {
        let records: [StepRecord; 3] = std::array::from_fn(|i| StepRecord {
            seq: i as u64 * 7919,
            t: 0.1 * i as f64,
            x: [1.0 / (i as f64 + 3.0), -2.5],
            y: f64::NAN,
            u: -0.0,
            s2: 1e300 * i as f64,
            ..StepRecord::default()
        });
        let mut alone = [TrajectoryDigest::default(); 3];
        let mut together = alone;
        for _ in 0..3 {
            for (d, r) in alone.iter_mut().zip(&records) {
                d.push(r);
            }
            TrajectoryDigest::push_side_by_side(&mut together, &records);
        }
        assert_eq!(alone, together);
        assert_ne!(alone[0], alone[1]);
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
