//! The description of every sample type, written once.
//!
//! Each sample struct is declared through [`sample!`](crate::sample), which
//! emits the `#[repr(C)]` struct and its [`SampleDesc`] from the same
//! declaration: iceoryx2 type name, topic, every field with its offset, type,
//! unit and meaning, the flag bits, and what the end-of-run sample carries.
//! The layout test, the MCAP schemas, the CSV columns, the ABI tables of
//! docs/pipeline.md, the C header and the Python `ctypes` module are all
//! derived from these descriptions.

pub mod c;
pub mod markdown;
pub mod python;

/// The version of the sample layouts and of the actuator's C ABI; bumped on
/// any change a foreign peer must be rebuilt for.
pub const ABI_VERSION: u32 = 3;

/// A number every peer of a run must agree on beyond the sample layouts:
/// the control event ids and the services' limits (`ipc::control`,
/// `ipc::limits`), emitted into the bindings as `NBEAM_<NAME>` / `<NAME>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Constant {
    pub name: &'static str,
    pub value: u64,
    pub meaning: &'static str,
}

/// The constants of the services, from the values the transport uses.
pub const SERVICE_CONSTANTS: [Constant; 8] = {
    use crate::ipc::{control, limits};
    [
        Constant {
            name: "CONTROL_START",
            value: control::START as u64,
            meaning: "event id on <prefix>/control: start ticking",
        },
        Constant {
            name: "CONTROL_STOP",
            value: control::STOP as u64,
            meaning: "event id on <prefix>/control: end the run at the next tick",
        },
        Constant {
            name: "SUBSCRIBER_BUFFER",
            value: limits::SUBSCRIBER_BUFFER as u64,
            meaning: "subscriber_max_buffer_size of every topic, and each subscriber's buffer_size",
        },
        Constant {
            name: "MAX_PUBLISHERS",
            value: limits::MAX_PUBLISHERS as u64,
            meaning: "max_publishers of every topic",
        },
        Constant {
            name: "MAX_SUBSCRIBERS",
            value: limits::MAX_SUBSCRIBERS as u64,
            meaning: "max_subscribers of every topic",
        },
        Constant {
            name: "MAX_LISTENERS",
            value: limits::MAX_LISTENERS as u64,
            meaning: "max_listeners of every event service",
        },
        Constant {
            name: "MAX_NOTIFIERS",
            value: limits::MAX_NOTIFIERS as u64,
            meaning: "max_notifiers of every event service",
        },
        Constant {
            name: "MAX_NODES",
            value: limits::MAX_NODES as u64,
            meaning: "max_nodes of every service",
        },
    ]
};

/// The scalar type of a field (or of each element of an array field).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    U32,
    U64,
    F64,
}

impl Scalar {
    pub const fn size(self) -> usize {
        match self {
            Scalar::U32 => 4,
            Scalar::U64 | Scalar::F64 => 8,
        }
    }

    /// The Rust spelling, as the ABI tables write it.
    pub const fn rust(self) -> &'static str {
        match self {
            Scalar::U32 => "u32",
            Scalar::U64 => "u64",
            Scalar::F64 => "f64",
        }
    }

    pub const fn is_float(self) -> bool {
        matches!(self, Scalar::F64)
    }
}

/// A field's type: a scalar, or a fixed array of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kind {
    pub scalar: Scalar,
    /// Elements; 0 for a plain scalar.
    pub len: usize,
}

impl Kind {
    pub const fn size(self) -> usize {
        self.scalar.size() * if self.len == 0 { 1 } else { self.len }
    }

    /// `u64`, `f64`, `[f64; 2]`.
    pub fn rust(self) -> String {
        match self.len {
            0 => self.scalar.rust().to_string(),
            n => format!("[{}; {n}]", self.scalar.rust()),
        }
    }
}

/// The Rust types a sample field may have.
pub trait AbiType {
    const KIND: Kind;
}

impl AbiType for u32 {
    const KIND: Kind = Kind {
        scalar: Scalar::U32,
        len: 0,
    };
}

impl AbiType for u64 {
    const KIND: Kind = Kind {
        scalar: Scalar::U64,
        len: 0,
    };
}

impl AbiType for f64 {
    const KIND: Kind = Kind {
        scalar: Scalar::F64,
        len: 0,
    };
}

impl<const N: usize> AbiType for [f64; N] {
    const KIND: Kind = Kind {
        scalar: Scalar::F64,
        len: N,
    };
}

/// One field of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldDesc {
    pub name: &'static str,
    pub offset: usize,
    pub kind: Kind,
    /// Unit, or what the number counts; empty for padding.
    pub unit: &'static str,
    /// What it is (the field's doc comment).
    pub meaning: &'static str,
    /// The CSV column of each element (array fields); empty: the field's name.
    pub columns: &'static [&'static str],
}

impl FieldDesc {
    /// Padding is in the layout (and the C and Python structs) but carries
    /// nothing: it is left out of logs and tables of values.
    pub fn is_padding(&self) -> bool {
        self.name.starts_with('_')
    }

    /// The meaning as one line, without the doc comment's leading spaces.
    pub fn meaning(&self) -> String {
        one_line(self.meaning)
    }

    /// The CSV column names of this field, one per element.
    pub fn column_names(&self) -> Vec<&'static str> {
        if self.columns.is_empty() {
            vec![self.name]
        } else {
            self.columns.to_vec()
        }
    }
}

/// One bit of a sample's `flags`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FlagDesc {
    pub bit: u32,
    /// The constant's name (`FLAG_END`, `DEADLINE_MISSED`, ...).
    pub name: &'static str,
    pub meaning: &'static str,
}

/// Bit 31 on every topic that carries a run's samples.
pub const END_FLAG: FlagDesc = FlagDesc {
    bit: 31,
    name: "FLAG_END",
    meaning: "the last sample of the run: the producer stops after it",
};

/// Bit 30 on estimates and commands.
pub const INPUT_REJECTED_FLAG: FlagDesc = FlagDesc {
    bit: 30,
    name: "FLAG_INPUT_REJECTED",
    meaning: "answers a rejected input (non-finite, or a stamp earlier than the previous one): not computed from it; a command so flagged carries the safe command",
};

/// Everything a foreign process needs to know about one sample type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleDesc {
    /// The Rust struct's name.
    pub rust_name: &'static str,
    /// The iceoryx2 type name a peer must announce.
    pub type_name: &'static str,
    /// The topic: the service is `<prefix>/<topic>`.
    pub topic: &'static str,
    pub size: usize,
    pub align: usize,
    /// Who publishes it and when (the struct's doc comment).
    pub meaning: &'static str,
    pub fields: &'static [FieldDesc],
    pub flags: &'static [FlagDesc],
    /// What the end-of-run sample carries; empty if the topic has none.
    pub end_sample: &'static str,
}

impl SampleDesc {
    pub fn meaning(&self) -> String {
        one_line(self.meaning)
    }

    pub fn field(&self, name: &str) -> Option<&FieldDesc> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// The fields that carry values (no padding).
    pub fn value_fields(&self) -> impl Iterator<Item = &FieldDesc> {
        self.fields.iter().filter(|f| !f.is_padding())
    }

    /// The CSV header: every element of every value field.
    pub fn csv_header(&self) -> String {
        self.value_fields()
            .flat_map(|f| f.column_names())
            .collect::<Vec<_>>()
            .join(",")
    }

    /// The name without the `nbeam::` namespace, in snake case for C
    /// (`nbeam_plant_truth`).
    pub fn c_name(&self) -> String {
        let mut out = String::from("nbeam");
        for ch in self.rust_name.chars() {
            if ch.is_ascii_uppercase() {
                out.push('_');
                out.push(ch.to_ascii_lowercase());
            } else {
                out.push(ch);
            }
        }
        out
    }

    /// The value of field `f` read from the bytes of one sample: each
    /// element as `f64` (integers converted exactly up to 2^53).
    pub fn read_field(&self, f: &FieldDesc, bytes: &[u8]) -> Vec<Value> {
        let n = f.kind.len.max(1);
        (0..n)
            .map(|i| {
                let at = f.offset + i * f.kind.scalar.size();
                read_scalar(f.kind.scalar, &bytes[at..at + f.kind.scalar.size()])
            })
            .collect()
    }
}

/// One element of a field, as read from a sample's bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    U(u64),
    F(f64),
}

fn read_scalar(s: Scalar, b: &[u8]) -> Value {
    match s {
        Scalar::U32 => Value::U(u64::from(u32::from_le_bytes(
            b.try_into().expect("4 bytes"),
        ))),
        Scalar::U64 => Value::U(u64::from_le_bytes(b.try_into().expect("8 bytes"))),
        Scalar::F64 => Value::F(f64::from_le_bytes(b.try_into().expect("8 bytes"))),
    }
}

/// A sample type declared through [`sample!`](crate::sample).
///
/// # Safety
/// Only the macro implements it: the type is `#[repr(C)]`, made of u32,
/// u64 and f64 fields (and arrays of f64) that tile it without implicit
/// padding (a test checks every description), so all its bytes are
/// initialised and every bit pattern is a valid value.
pub unsafe trait Described: Copy + Default + 'static {
    const DESC: SampleDesc;

    /// The sample's bytes, as a peer sees them in shared memory.
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: all bytes of a described type are initialised (the
        // trait's contract).
        unsafe {
            core::slice::from_raw_parts(
                (self as *const Self).cast::<u8>(),
                core::mem::size_of::<Self>(),
            )
        }
    }

    /// The sample `bytes` holds, if it holds exactly one.
    fn from_bytes(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != core::mem::size_of::<Self>() {
            return None;
        }
        let mut sample = Self::default();
        // SAFETY: the lengths are equal, and any bytes are a valid value of
        // a described type (the trait's contract).
        unsafe {
            core::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                (&mut sample as *mut Self).cast::<u8>(),
                bytes.len(),
            );
        }
        Some(sample)
    }
}

fn one_line(doc: &str) -> String {
    doc.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Declare a sample: the `#[repr(C)]` struct and its [`SampleDesc`] from one
/// text. Every field carries a doc comment (its meaning) and `#[unit(..)]`;
/// array fields name their CSV columns with `#[columns(..)]`.
#[macro_export]
macro_rules! sample {
    (
        $(#[doc = $doc:literal])+
        #[type_name($tn:tt)]
        #[topic($topic:expr)]
        #[flags($flags:expr)]
        #[end_sample($end:literal)]
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:literal])+
                #[unit($unit:literal)]
                $(#[columns($($col:literal),+)])?
                pub $f:ident : $ty:ty,
            )+
        }
    ) => {
        $(#[doc = $doc])+
        #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
        #[type_name($tn)]
        #[repr(C)]
        pub struct $name {
            $(
                $(#[doc = $fdoc])+
                pub $f: $ty,
            )+
        }

        // SAFETY: the fields are AbiType types; the layout test of
        // `samples.rs` checks that they tile the struct.
        unsafe impl $crate::abi::Described for $name {
            const DESC: $crate::abi::SampleDesc = $crate::abi::SampleDesc {
                rust_name: stringify!($name),
                type_name: $tn,
                topic: $topic,
                size: core::mem::size_of::<$name>(),
                align: core::mem::align_of::<$name>(),
                meaning: concat!($($doc),+),
                fields: &[
                    $(
                        $crate::abi::FieldDesc {
                            name: stringify!($f),
                            offset: core::mem::offset_of!($name, $f),
                            kind: <$ty as $crate::abi::AbiType>::KIND,
                            unit: $unit,
                            meaning: concat!($($fdoc),+),
                            columns: &[$($($col),+)?],
                        }
                    ),+
                ],
                flags: $flags,
                end_sample: $end,
            };
        }
    };
}
