//! Several trials' plants integrated side by side, one lane each.
//!
//! A period's RK4 is a chain of dependent floating-point operations, so a
//! single trial waits on its latency; `LANES` independent trials fill those
//! waits, packed two to a 128-bit vector register (SSE2, which every x86-64
//! CPU has; other targets use plain arrays). IEEE addition, subtraction,
//! multiplication and negation give the same bits in a vector lane as in a
//! scalar register, and the lanes perform the scalar operations in the
//! scalar order, so each lane's result is bit-identical to the scalar
//! integration.

use std::ops::{Add, Mul, Neg, Sub};

/// Trials integrated together.
pub const LANES: usize = 8;

#[cfg(target_arch = "x86_64")]
mod repr {
    use std::arch::x86_64::{
        __m128d, _mm_add_pd, _mm_cvtsd_f64, _mm_mul_pd, _mm_set1_pd, _mm_set_pd, _mm_sub_pd,
        _mm_unpackhi_pd, _mm_xor_pd,
    };

    use super::LANES;

    const PAIRS: usize = LANES / 2;

    // SAFETY (every `unsafe` below): the intrinsics only need SSE2, which
    // the x86-64 baseline includes, so every CPU this code runs on has it;
    // they take and return values, no pointers.

    /// Lanes `2i` and `2i + 1` in register `i`.
    #[derive(Clone, Copy, Debug)]
    pub struct Repr([__m128d; PAIRS]);

    impl Repr {
        #[inline(always)]
        pub fn from_array(v: [f64; LANES]) -> Repr {
            Repr(std::array::from_fn(|i| unsafe {
                _mm_set_pd(v[2 * i + 1], v[2 * i])
            }))
        }

        #[inline(always)]
        pub fn to_array(self) -> [f64; LANES] {
            std::array::from_fn(|i| {
                let pair = self.0[i / 2];
                unsafe {
                    if i % 2 == 0 {
                        _mm_cvtsd_f64(pair)
                    } else {
                        _mm_cvtsd_f64(_mm_unpackhi_pd(pair, pair))
                    }
                }
            })
        }

        #[inline(always)]
        pub fn splat(v: f64) -> Repr {
            Repr([unsafe { _mm_set1_pd(v) }; PAIRS])
        }

        #[inline(always)]
        pub fn add(self, b: Repr) -> Repr {
            Repr(std::array::from_fn(|i| unsafe {
                _mm_add_pd(self.0[i], b.0[i])
            }))
        }

        #[inline(always)]
        pub fn sub(self, b: Repr) -> Repr {
            Repr(std::array::from_fn(|i| unsafe {
                _mm_sub_pd(self.0[i], b.0[i])
            }))
        }

        #[inline(always)]
        pub fn mul(self, b: Repr) -> Repr {
            Repr(std::array::from_fn(|i| unsafe {
                _mm_mul_pd(self.0[i], b.0[i])
            }))
        }

        /// The sign bit flipped, as scalar negation does.
        #[inline(always)]
        pub fn neg(self) -> Repr {
            let sign = unsafe { _mm_set1_pd(-0.0) };
            Repr(self.0.map(|v| unsafe { _mm_xor_pd(v, sign) }))
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod repr {
    use super::LANES;

    #[derive(Clone, Copy, Debug)]
    pub struct Repr([f64; LANES]);

    impl Repr {
        #[inline(always)]
        pub fn from_array(v: [f64; LANES]) -> Repr {
            Repr(v)
        }
        #[inline(always)]
        pub fn to_array(self) -> [f64; LANES] {
            self.0
        }
        #[inline(always)]
        pub fn splat(v: f64) -> Repr {
            Repr([v; LANES])
        }
        #[inline(always)]
        pub fn add(self, b: Repr) -> Repr {
            Repr(std::array::from_fn(|i| self.0[i] + b.0[i]))
        }
        #[inline(always)]
        pub fn sub(self, b: Repr) -> Repr {
            Repr(std::array::from_fn(|i| self.0[i] - b.0[i]))
        }
        #[inline(always)]
        pub fn mul(self, b: Repr) -> Repr {
            Repr(std::array::from_fn(|i| self.0[i] * b.0[i]))
        }
        #[inline(always)]
        pub fn neg(self) -> Repr {
            Repr(self.0.map(|v| -v))
        }
    }
}

/// One `f64` per lane.
#[derive(Clone, Copy, Debug)]
pub struct Lanes(repr::Repr);

impl Lanes {
    #[inline(always)]
    pub fn from_array(v: [f64; LANES]) -> Lanes {
        Lanes(repr::Repr::from_array(v))
    }

    #[inline(always)]
    pub fn to_array(self) -> [f64; LANES] {
        self.0.to_array()
    }

    #[inline(always)]
    pub fn splat(v: f64) -> Lanes {
        Lanes(repr::Repr::splat(v))
    }
}

impl PartialEq for Lanes {
    fn eq(&self, other: &Lanes) -> bool {
        self.to_array() == other.to_array()
    }
}

impl Add for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn add(self, rhs: Lanes) -> Lanes {
        Lanes(self.0.add(rhs.0))
    }
}

impl Sub for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn sub(self, rhs: Lanes) -> Lanes {
        Lanes(self.0.sub(rhs.0))
    }
}

impl Mul for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn mul(self, rhs: Lanes) -> Lanes {
        Lanes(self.0.mul(rhs.0))
    }
}

impl Neg for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn neg(self) -> Lanes {
        Lanes(self.0.neg())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn every_lane_gives_the_scalar_bits(
            a in proptest::array::uniform8(proptest::num::f64::ANY),
            b in proptest::array::uniform8(proptest::num::f64::ANY),
        ) {
            let (la, lb) = (Lanes::from_array(a), Lanes::from_array(b));
            let bits = |v: [f64; LANES]| v.map(f64::to_bits);
            prop_assert_eq!(bits(la.to_array()), bits(a));
            prop_assert_eq!(bits((la + lb).to_array()), bits(std::array::from_fn(|i| a[i] + b[i])));
            prop_assert_eq!(bits((la - lb).to_array()), bits(std::array::from_fn(|i| a[i] - b[i])));
            prop_assert_eq!(bits((la * lb).to_array()), bits(std::array::from_fn(|i| a[i] * b[i])));
            prop_assert_eq!(bits((-la).to_array()), bits(a.map(|v| -v)));
            prop_assert_eq!(bits(Lanes::splat(a[3]).to_array()), bits([a[3]; LANES]));
        }
    }
}
