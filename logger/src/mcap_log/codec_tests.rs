//! The JSON codec against the descriptions: what it writes, that it reads
//! back every bit, and the errors it names.

use nbeam_shared::abi::{Described, Scalar};
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

use super::codec::{decode, encode, DecodeError, Problem};
use crate::fields::{self, Element};

/// A small deterministic generator (SplitMix64): the same cases every run.
struct Cases(u64);

impl Cases {
    fn new(seed: u64) -> Cases {
        Cases(seed)
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A float from the cases an encoding gets wrong: non-finite values,
    /// signed zeros, subnormals, extremes, plain decimals and any bit pattern.
    fn float(&mut self) -> f64 {
        const SPECIAL: [f64; 9] = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            -f64::MAX,
        ];
        let pick = self.next();
        match pick % 4 {
            0 => SPECIAL[(pick >> 8) as usize % SPECIAL.len()],
            1 => (self.next() % 100_000) as f64 * 1e-3,
            _ => f64::from_bits(self.next()),
        }
    }

    fn element(&mut self, scalar: Scalar) -> Element {
        match scalar {
            Scalar::U32 => Element::Integer(self.next() >> 32),
            Scalar::U64 => Element::Integer(self.next()),
            Scalar::F64 => Element::Float(self.float()),
        }
    }

    /// A sample with every element drawn, padding included.
    fn sample<T: Described>(&mut self) -> T {
        let mut s = fields::zeroed::<T>();
        let bytes = fields::bytes_mut(&mut s);
        for f in T::DESC.fields {
            for i in 0..f.kind.len.max(1) {
                let e = self.element(f.kind.scalar);
                fields::store(f, i, e, bytes).expect("drawn for the field's type");
            }
        }
        s
    }
}

fn json<T: Described>(s: &T) -> String {
    let mut out = Vec::new();
    encode(s, &mut out);
    String::from_utf8(out).expect("JSON is UTF-8")
}

/// Every value element of `sample` is in `back` (as `keeps` judges a
/// float), integers exactly; padding comes back zero. `from` names the
/// message in the failure.
fn assert_same_values<T: Described>(
    sample: &T,
    back: &T,
    keeps: impl Fn(f64, f64) -> bool,
    from: &str,
) {
    let (a, b) = (sample.as_bytes(), back.as_bytes());
    for f in T::DESC.fields {
        for (x, y) in fields::elements(f, a).zip(fields::elements(f, b)) {
            let ok = match (x, y) {
                _ if f.is_padding() => y == Element::Integer(0),
                (Element::Float(x), Element::Float(y)) => keeps(x, y),
                (x, y) => x == y,
            };
            assert!(
                ok,
                "{}.{}: {x:?} came back as {y:?}{from}",
                T::DESC.type_name,
                f.name
            );
        }
    }
}

/// JSON: finite floats bit for bit, non-finite ones as NaN (JSON has null).
fn assert_round_trips<T: Described + std::fmt::Debug>(cases: &mut Cases, n: usize) {
    for k in 0..n {
        let s: T = cases.sample();
        let text = json(&s);
        let back: T = decode(text.as_bytes(), k as u64).expect("decodes");
        let keeps = |x: f64, y: f64| match x.is_finite() {
            true => x.to_bits() == y.to_bits(),
            false => y.is_nan(),
        };
        assert_same_values(&s, &back, keeps, &format!(" from {text}"));
    }
}

#[test]
fn decode_of_encode_keeps_every_value_bit_for_bit() {
    let mut cases = Cases::new(12);
    assert_round_trips::<Measurement>(&mut cases, 2000);
    assert_round_trips::<PlantTruth>(&mut cases, 2000);
    assert_round_trips::<Estimate>(&mut cases, 2000);
    assert_round_trips::<Command>(&mut cases, 2000);
}

/// CDR keeps every float bit for bit, NaN payloads included.
fn assert_cdr_round_trips<T: Described + std::fmt::Debug>(cases: &mut Cases, n: usize) {
    for k in 0..n {
        let s: T = cases.sample();
        let mut message = Vec::new();
        super::cdr::encode(&s, &mut message);
        assert_eq!(message.len(), super::cdr::message_len(&T::DESC));
        let back: T = super::cdr::decode(&message, k as u64).expect("decodes");
        assert_same_values(&s, &back, |x, y| x.to_bits() == y.to_bits(), "");
    }
}

#[test]
fn cdr_decode_of_encode_keeps_every_bit() {
    let mut cases = Cases::new(13);
    assert_cdr_round_trips::<Measurement>(&mut cases, 2000);
    assert_cdr_round_trips::<PlantTruth>(&mut cases, 2000);
    assert_cdr_round_trips::<Estimate>(&mut cases, 2000);
    assert_cdr_round_trips::<Command>(&mut cases, 2000);
}

#[test]
fn messages_hold_the_value_fields_in_order_without_padding() {
    let e = Estimate {
        seq: 3,
        stamp_ns: u64::MAX,
        x_hat: [0.5, f64::NAN],
        k1_hat: -0.0,
        p_diag: [1e-300, f64::INFINITY, 2.0],
        flags: 1 << 31,
        _pad: 7,
    };
    assert_eq!(
        json(&e),
        r#"{"seq":3,"stamp_ns":18446744073709551615,"x_hat":[0.5,null],"k1_hat":-0.0,"p_diag":[1e-300,null,2.0],"flags":2147483648}"#
    );
}

fn decode_err(text: &str) -> DecodeError {
    decode::<Command>(text.as_bytes(), 41).expect_err("not a command")
}

#[test]
fn a_message_that_is_not_a_sample_is_an_error_naming_channel_field_and_index() {
    let missing = decode_err(r#"{"seq":1,"stamp_ns":2,"u":0.5,"d_hat":0,"s":0,"flags":0}"#);
    assert_eq!((missing.channel, missing.index), ("command", 41));
    assert_eq!(
        (missing.field, missing.problem.clone()),
        (Some("s2"), Problem::Missing)
    );
    assert_eq!(
        missing.to_string(),
        "message 41 on `command`, field `s2`: missing"
    );

    let wrong = decode_err(r#"{"seq":1,"stamp_ns":"2","u":0,"d_hat":0,"s":0,"s2":0,"flags":0}"#);
    assert_eq!(wrong.field, Some("stamp_ns"));
    assert!(
        matches!(wrong.problem, Problem::WrongType { .. }),
        "{wrong}"
    );

    let negative = decode_err(r#"{"seq":-1,"stamp_ns":2,"u":0,"d_hat":0,"s":0,"s2":0,"flags":0}"#);
    assert_eq!(negative.field, Some("seq"));

    let wide =
        decode_err(r#"{"seq":1,"stamp_ns":2,"u":0,"d_hat":0,"s":0,"s2":0,"flags":4294967296}"#);
    assert_eq!(
        wide.field,
        Some("flags"),
        "a u32 field takes no wider integer"
    );

    assert_eq!(decode_err("[1,2]").problem, Problem::NotAnObject);
    assert!(matches!(
        decode_err("{\"seq\":").problem,
        Problem::NotJson(_)
    ));
}

#[test]
fn array_fields_must_have_their_length() {
    let base = r#""seq":1,"t":0,"stamp_ns":2,"y":0,"u_applied":0,"flags":0"#;
    let short = format!(r#"{{{base},"x_measured":[1.0]}}"#);
    let err = decode::<Measurement>(short.as_bytes(), 0).expect_err("one of two");
    assert_eq!(err.field, Some("x_measured"));
    let text = format!(r#"{{{base},"x_measured":[1.0,null]}}"#);
    let m = decode::<Measurement>(text.as_bytes(), 0).expect("two elements");
    assert_eq!(m.x_measured[0], 1.0);
    assert!(m.x_measured[1].is_nan());
}
