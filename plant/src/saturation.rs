//! The actuator's limits: the non-symmetric saturation (18).

use nbeam_shared::config::Saturation;

/// Limits the plant applies to a requested command. With no saturation
/// configured the plant still refuses non-finite commands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub u_min: f64,
    pub u_max: f64,
}

impl Limits {
    pub fn new(saturation: Option<&Saturation>) -> Limits {
        match saturation {
            Some(s) => Limits {
                u_min: s.u_min,
                u_max: s.u_max,
            },
            None => Limits {
                u_min: f64::NEG_INFINITY,
                u_max: f64::INFINITY,
            },
        }
    }

    /// (18): `u = clamp(u_c, u_min, u_max)`; returns whether it limited.
    #[inline]
    pub fn apply(&self, u_c: f64) -> (f64, bool) {
        if u_c > self.u_max {
            (self.u_max, true)
        } else if u_c < self.u_min {
            (self.u_min, true)
        } else {
            (u_c, false)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn saturation_is_the_clamp_of_eq_18(u in -1e3f64..1e3) {
            let l = Limits::new(Some(&Saturation { u_min: -30.0, u_max: 10.0 }));
            let (v, limited) = l.apply(u);
            prop_assert!((-30.0..=10.0).contains(&v));
            prop_assert_eq!(limited, !(-30.0..=10.0).contains(&u));
            if !limited { prop_assert_eq!(v, u); }
        }
    }

    #[test]
    fn no_saturation_passes_everything_finite() {
        let l = Limits::new(None);
        assert_eq!(l.apply(1e9), (1e9, false));
    }
}
