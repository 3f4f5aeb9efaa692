//! A described sample as a ROS 2 message: its `ros2msg` definition and its
//! CDR bytes, both from the sample's description.
//!
//! Why ROS 2 CDR: it is the one binary encoding that Foxglove, PlotJuggler
//! and Python's `mcap-ros2-support` all decode from a schema carried in the
//! file, with no generated code; and a `#[repr(C)]` struct of naturally
//! aligned `u32`/`u64`/`f64` fields *is* its CDR body (CDR aligns each
//! primitive to its own size, counted from the end of the 4-byte
//! encapsulation header), so a message costs one copy of the sample and
//! not a formatted number per field. Fixed-size arrays carry no length.
//!
//! The message is the little-endian encapsulation header `00 01 00 00`
//! followed by the value fields in declaration order, each aligned; the
//! padding fields are left out of the definition, and trailing padding is
//! not sent, so the body ends at the last value field.

use nbeam_shared::abi::{Described, FieldDesc, SampleDesc, Scalar};

use super::codec::{DecodeError, Problem};
use crate::fields::{self, Element};

/// CDR, little endian, no options.
pub const ENCAPSULATION: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The MCAP schema encoding and message encoding of these messages.
pub const SCHEMA_ENCODING: &str = "ros2msg";
pub const MESSAGE_ENCODING: &str = "cdr";

/// The ROS 2 name of `desc`'s message: `nbeam::Measurement` is
/// `nbeam/msg/Measurement`.
pub fn type_name(desc: &SampleDesc) -> String {
    match desc.type_name.split_once("::") {
        Some((package, name)) => format!("{package}/msg/{name}"),
        None => format!("nbeam/msg/{}", desc.type_name),
    }
}

fn ros_type(scalar: Scalar) -> &'static str {
    match scalar {
        Scalar::U32 => "uint32",
        Scalar::U64 => "uint64",
        Scalar::F64 => "float64",
    }
}

/// The `ros2msg` definition of `desc`'s message: its meaning, its flag bits
/// as constants, and one line per value field with its meaning and unit as
/// a comment.
pub fn definition(desc: &SampleDesc) -> String {
    let mut text = format!("# {}\n", desc.meaning());
    for flag in desc.flags {
        text.push_str(&format!(
            "uint32 {}={} # {}\n",
            flag.name,
            1u64 << flag.bit,
            one_line(flag.meaning)
        ));
    }
    for f in desc.value_fields() {
        let ty = ros_type(f.kind.scalar);
        let array = match f.kind.len {
            0 => String::new(),
            n => format!("[{n}]"),
        };
        let unit = match f.unit {
            "" => String::new(),
            u => format!(" [{u}]"),
        };
        text.push_str(&format!("{ty}{array} {} # {}{unit}\n", f.name, f.meaning()));
    }
    text
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Where each element of a value field lies in the CDR body (from the end
/// of the header), and where the body ends.
fn body_offsets(desc: &SampleDesc) -> impl Iterator<Item = (&FieldDesc, usize)> {
    let mut at = 0usize;
    desc.value_fields().map(move |f| {
        let size = f.kind.scalar.size();
        at = at.next_multiple_of(size);
        let here = at;
        at += size * f.kind.len.max(1);
        (f, here)
    })
}

/// Bytes of a message of `desc`, header included.
pub fn message_len(desc: &SampleDesc) -> usize {
    let body = body_offsets(desc)
        .map(|(f, at)| at + f.kind.scalar.size() * f.kind.len.max(1))
        .max()
        .unwrap_or(0);
    ENCAPSULATION.len() + body
}

/// Append the CDR message of `sample` to `out`.
pub fn encode<T: Described>(sample: &T, out: &mut Vec<u8>) {
    encode_bytes(&T::DESC, sample.as_bytes(), out);
}

/// Append the CDR message of the sample `bytes` that `desc` describes.
pub fn encode_bytes(desc: &SampleDesc, bytes: &[u8], out: &mut Vec<u8>) {
    let start = out.len();
    out.extend_from_slice(&ENCAPSULATION);
    let body = start + ENCAPSULATION.len();
    for (f, at) in body_offsets(desc) {
        // Alignment padding is zero, whatever the sample's padding held.
        out.resize(body + at, 0);
        for e in fields::elements(f, bytes) {
            match (f.kind.scalar, e) {
                (Scalar::U32, Element::Integer(n)) => {
                    out.extend_from_slice(&(n as u32).to_le_bytes())
                }
                (_, Element::Integer(n)) => out.extend_from_slice(&n.to_le_bytes()),
                (_, Element::Float(x)) => out.extend_from_slice(&x.to_le_bytes()),
            }
        }
    }
}

/// The sample of type `T` that the CDR message `data` holds; `index` is the
/// message's position, for the error.
pub fn decode<T: Described>(data: &[u8], index: u64) -> Result<T, DecodeError> {
    let desc = &T::DESC;
    let fail = |field, problem| DecodeError::of::<T>(index, field, problem);
    let expected = message_len(desc);
    if data.len() != expected {
        return Err(fail(
            None,
            Problem::Length {
                found: data.len(),
                expected,
            },
        ));
    }
    if data[..2] != ENCAPSULATION[..2] {
        return Err(fail(None, Problem::Encapsulation([data[0], data[1]])));
    }
    let body = &data[ENCAPSULATION.len()..];
    let mut sample = fields::zeroed::<T>();
    let bytes = fields::bytes_mut(&mut sample);
    for (f, at) in body_offsets(desc) {
        let size = f.kind.scalar.size();
        for i in 0..f.kind.len.max(1) {
            let from = at + i * size;
            let e = element(f.kind.scalar, &body[from..from + size]);
            fields::store(f, i, e, bytes).expect("an element of the field's own type");
        }
    }
    Ok(sample)
}

/// The little-endian element of type `scalar` in `b` (of its size).
fn element(scalar: Scalar, b: &[u8]) -> Element {
    let word = |b: &[u8]| {
        let mut w = [0u8; 8];
        w[..b.len()].copy_from_slice(b);
        u64::from_le_bytes(w)
    };
    match scalar {
        Scalar::U32 | Scalar::U64 => Element::Integer(word(b)),
        Scalar::F64 => Element::Float(f64::from_bits(word(b))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

    /// Each value field's CDR offset is its offset in the struct: the
    /// reason a message is one copy of the sample (see the module comment).
    #[test]
    fn the_cdr_body_of_every_channel_is_the_struct_layout() {
        for desc in super::super::CHANNELS {
            for (f, at) in body_offsets(&desc) {
                assert_eq!(at, f.offset, "{}.{}", desc.type_name, f.name);
            }
            let last = desc.value_fields().last().expect("fields");
            assert_eq!(
                message_len(&desc),
                4 + last.offset + last.kind.scalar.size() * last.kind.len.max(1),
                "{}",
                desc.type_name
            );
        }
    }

    #[test]
    fn a_message_is_the_header_then_the_little_endian_fields() {
        let c = Command {
            seq: 7,
            stamp_ns: 9,
            u: -1.5,
            d_hat: 0.25,
            s: f64::NAN,
            s2: -0.0,
            flags: 0x8000_0001,
            _pad: 0xdead_beef,
        };
        let mut out = Vec::new();
        encode(&c, &mut out);
        let mut expected = ENCAPSULATION.to_vec();
        expected.extend_from_slice(&7u64.to_le_bytes());
        expected.extend_from_slice(&9u64.to_le_bytes());
        for x in [-1.5f64, 0.25, f64::NAN, -0.0] {
            expected.extend_from_slice(&x.to_le_bytes());
        }
        expected.extend_from_slice(&0x8000_0001u32.to_le_bytes());
        assert_eq!(out, expected, "the padding is not sent");
    }

    #[test]
    fn definitions_name_every_value_field_with_its_ros_type() {
        let text = definition(&Measurement::DESC);
        let fields: Vec<&str> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .filter(|l| !l.split(' ').nth(1).is_some_and(|name| name.contains('=')))
            .map(|l| l.split(" #").next().unwrap_or(l))
            .collect();
        assert_eq!(
            fields,
            [
                "uint64 seq",
                "float64 t",
                "uint64 stamp_ns",
                "float64 y",
                "float64[2] x_measured",
                "float64 u_applied",
                "uint32 flags"
            ]
        );
        assert!(text.contains("uint32 READ_FAULT=1 #"), "{text}");
        assert!(text.contains("uint32 FLAG_END=2147483648 #"), "{text}");
        assert_eq!(type_name(&Estimate::DESC), "nbeam/msg/Estimate");
    }

    #[test]
    fn a_message_of_the_wrong_length_or_byte_order_is_an_error() {
        let t = PlantTruth {
            seq: 1,
            t: 0.0,
            stamp_ns: 0,
            x: [0.0; 2],
            d: 0.0,
            u_applied: 0.0,
            flags: 0,
            modes: 1,
            q: [0.0; 8],
            q_dot: [0.0; 8],
        };
        let mut out = Vec::new();
        encode(&t, &mut out);
        let short = decode::<PlantTruth>(&out[..out.len() - 1], 3).expect_err("short");
        assert_eq!(short.index, 3);
        assert!(matches!(short.problem, Problem::Length { .. }), "{short}");
        out[1] = 0x00;
        let big = decode::<PlantTruth>(&out, 3).expect_err("big endian");
        assert_eq!(big.problem, Problem::Encapsulation([0, 0]));
        out[1] = 0x01;
        let e = decode::<Estimate>(&out, 0).expect_err("a truth is not an estimate");
        assert_eq!(
            e.problem,
            Problem::Length {
                found: 196,
                expected: 72
            }
        );
    }
}
