//! A described sample as the JSON message of its channel, and back.
//!
//! The message is an object with every value field of the sample by name,
//! in declaration order: integers as JSON integers, floats as numbers
//! (non-finite ones as `null`, JSON having no NaN), array fields as JSON
//! arrays; padding is left out. The text is what `serde_json` writes for
//! the same values, byte for byte. Decoding reads `null` as NaN.

use std::io;

use serde_json::ser::{CompactFormatter, Formatter};
use serde_json::{Map, Value};

use nbeam_shared::abi::{Described, FieldDesc, SampleDesc, Scalar};

use crate::fields::{self, Element};

/// Append the JSON message of `sample` to `out`.
pub fn encode<T: Described>(sample: &T, out: &mut Vec<u8>) {
    encode_bytes(&T::DESC, sample.as_bytes(), out);
}

/// Append the JSON message of the sample `bytes` that `desc` describes.
pub fn encode_bytes(desc: &SampleDesc, bytes: &[u8], out: &mut Vec<u8>) {
    write_object(desc, bytes, out).expect("writing to a Vec<u8> cannot fail");
}

fn write_object(desc: &SampleDesc, bytes: &[u8], out: &mut Vec<u8>) -> io::Result<()> {
    let mut fmt = CompactFormatter;
    fmt.begin_object(out)?;
    for (n, f) in desc.value_fields().enumerate() {
        fmt.begin_object_key(out, n == 0)?;
        // Field names are Rust identifiers: nothing to escape.
        out.push(b'"');
        out.extend_from_slice(f.name.as_bytes());
        out.push(b'"');
        fmt.end_object_key(out)?;
        fmt.begin_object_value(out)?;
        if f.kind.len == 0 {
            write_element(&mut fmt, fields::element(f, 0, bytes), out)?;
        } else {
            fmt.begin_array(out)?;
            for (i, e) in fields::elements(f, bytes).enumerate() {
                fmt.begin_array_value(out, i == 0)?;
                write_element(&mut fmt, e, out)?;
                fmt.end_array_value(out)?;
            }
            fmt.end_array(out)?;
        }
        fmt.end_object_value(out)?;
    }
    fmt.end_object(out)
}

fn write_element(fmt: &mut CompactFormatter, e: Element, out: &mut Vec<u8>) -> io::Result<()> {
    match e {
        Element::Integer(n) => fmt.write_u64(out, n),
        Element::Float(x) if x.is_finite() => fmt.write_f64(out, x),
        Element::Float(_) => fmt.write_null(out),
    }
}

/// Why a message is not a sample of its channel.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("message {index} on `{channel}`{}: {problem}", at_field(*.field))]
pub struct DecodeError {
    /// The channel's topic.
    pub channel: &'static str,
    /// The message's position among those the caller read.
    pub index: u64,
    /// The field at fault; `None` when the message as a whole is.
    pub field: Option<&'static str>,
    pub problem: Problem,
}

impl DecodeError {
    /// The error of message `index` on `T`'s channel.
    pub fn of<T: Described>(
        index: u64,
        field: Option<&'static str>,
        problem: Problem,
    ) -> DecodeError {
        DecodeError {
            channel: T::DESC.topic,
            index,
            field,
            problem,
        }
    }
}

fn at_field(field: Option<&str>) -> String {
    field.map(|f| format!(", field `{f}`")).unwrap_or_default()
}

/// What is wrong with a message or one of its fields.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Problem {
    #[error("not JSON ({0})")]
    NotJson(String),
    #[error("not a JSON object")]
    NotAnObject,
    #[error("missing")]
    Missing,
    #[error("{found} where {expected} is expected")]
    WrongType { expected: String, found: String },
    #[error("{found} bytes where a CDR message of this channel has {expected}")]
    Length { found: usize, expected: usize },
    #[error("encapsulation {0:02x?} where little-endian CDR (00 01) is expected")]
    Encapsulation([u8; 2]),
    #[error("message encoding `{0}`, which this build does not read (it reads `cdr` and `json`)")]
    Encoding(String),
}

/// The sample of type `T` that the JSON message `data` holds; `index` is the
/// message's position, for the error. Fields the description does not know
/// are ignored.
pub fn decode<T: Described>(data: &[u8], index: u64) -> Result<T, DecodeError> {
    let desc = &T::DESC;
    let fail = |field, problem| DecodeError::of::<T>(index, field, problem);
    let object: Map<String, Value> = match serde_json::from_slice(data) {
        Ok(Value::Object(o)) => o,
        Ok(_) => return Err(fail(None, Problem::NotAnObject)),
        Err(e) => return Err(fail(None, Problem::NotJson(e.to_string()))),
    };
    let mut sample = fields::zeroed::<T>();
    let bytes = fields::bytes_mut(&mut sample);
    for f in desc.value_fields() {
        let value = object
            .get(f.name)
            .ok_or_else(|| fail(Some(f.name), Problem::Missing))?;
        store_field(f, value, bytes).map_err(|p| fail(Some(f.name), p))?;
    }
    Ok(sample)
}

/// Store the JSON `value` of field `f` into the sample `bytes`.
fn store_field(f: &FieldDesc, value: &Value, bytes: &mut [u8]) -> Result<(), Problem> {
    let items = match (f.kind.len, value) {
        (0, v) => std::slice::from_ref(v),
        (n, Value::Array(items)) if items.len() == n => items.as_slice(),
        (n, v) => {
            return Err(wrong_type(
                format!("an array of {n} {}", plural(f.kind.scalar)),
                v,
            ))
        }
    };
    for (i, v) in items.iter().enumerate() {
        let stored = json_element(f.kind.scalar, v).and_then(|e| fields::store(f, i, e, bytes));
        stored.ok_or_else(|| wrong_type(singular(f.kind.scalar).to_string(), v))?;
    }
    Ok(())
}

/// `v` as an element of type `scalar`, if it is one (`null` is a NaN float).
fn json_element(scalar: Scalar, v: &Value) -> Option<Element> {
    match (scalar, v) {
        (Scalar::F64, Value::Null) => Some(Element::Float(f64::NAN)),
        (Scalar::F64, v) => v.as_f64().map(Element::Float),
        (Scalar::U32 | Scalar::U64, v) => v.as_u64().map(Element::Integer),
    }
}

fn singular(scalar: Scalar) -> &'static str {
    match scalar {
        Scalar::U32 => "an integer in 0..=4294967295",
        Scalar::U64 => "an unsigned integer",
        Scalar::F64 => "a number or null",
    }
}

fn plural(scalar: Scalar) -> &'static str {
    match scalar {
        Scalar::U32 | Scalar::U64 => "unsigned integers",
        Scalar::F64 => "numbers or nulls",
    }
}

/// The error for `found` where `expected` was due: its JSON type, and the
/// value itself when short.
fn wrong_type(expected: String, found: &Value) -> Problem {
    let kind = match found {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    };
    let text = found.to_string();
    let found = if text.len() <= 24 && !found.is_null() {
        format!("{kind} ({text})")
    } else {
        kind.to_string()
    };
    Problem::WrongType { expected, found }
}
