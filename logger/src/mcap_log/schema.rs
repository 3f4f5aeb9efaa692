//! The file's channels and their JSON Schemas (`jsonschema` encoding), both
//! from the sample descriptions: one channel per described topic the logger
//! records, one schema property per value field.

use serde_json::{json, Map, Value};

use nbeam_shared::abi::{Described, FieldDesc, SampleDesc, Scalar};
use nbeam_shared::node::Sequenced;
use nbeam_shared::samples::{Command, Estimate, Measurement, PlantTruth};

/// A sample type with a channel of its own in the file.
pub trait Channel: Described + Sequenced {
    /// Position of the channel in [`CHANNELS`] and [`TOPICS`].
    const INDEX: usize;
}

/// The position of the channel of `type_name` in [`CHANNELS`]; a type
/// without one does not compile.
const fn index_of(type_name: &str) -> usize {
    let mut i = 0;
    while i < CHANNELS.len() {
        if str_eq(CHANNELS[i].type_name, type_name) {
            return i;
        }
        i += 1;
    }
    panic!("not a channel of the file")
}

const fn str_eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// The channels, in file order, and each type's [`Channel`] impl.
macro_rules! channels {
    ($($sample:ident),+) => {
        /// The description of each channel's samples, in channel order.
        pub const CHANNELS: [SampleDesc; [$(stringify!($sample)),+].len()] =
            [$(<$sample as Described>::DESC),+];
        $(
            impl Channel for $sample {
                const INDEX: usize = index_of(<$sample as Described>::DESC.type_name);
            }
        )+
    };
}

channels!(Measurement, PlantTruth, Estimate, Command);

/// Names of the topics, in channel order.
pub const TOPICS: [&str; CHANNELS.len()] = {
    let mut topics = [""; CHANNELS.len()];
    let mut i = 0;
    while i < CHANNELS.len() {
        topics[i] = CHANNELS[i].topic;
        i += 1;
    }
    topics
};

/// The JSON Schema of the messages of `desc`'s channel.
pub fn schema(desc: &SampleDesc) -> Value {
    let properties: Map<String, Value> = desc
        .value_fields()
        .map(|f| (f.name.to_string(), property(f)))
        .collect();
    let required: Vec<&str> = desc.value_fields().map(|f| f.name).collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": desc.type_name,
        "description": desc.meaning(),
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

/// The JSON Schema of `topic`'s messages, as written into the file.
pub fn schema_of(topic: &str) -> Option<Value> {
    CHANNELS.iter().find(|c| c.topic == topic).map(schema)
}

/// One field's property: its JSON type, and its meaning and unit.
fn property(f: &FieldDesc) -> Value {
    let mut description = f.meaning();
    if !f.unit.is_empty() {
        description.push_str(" Unit: ");
        description.push_str(f.unit);
        if !f.unit.ends_with('.') {
            description.push('.');
        }
    }
    if f.kind.scalar.is_float() {
        description.push_str(" Null where not finite.");
    }
    let element = element_type(f.kind.scalar);
    let mut p = match f.kind.len {
        0 => element,
        n => json!({"type": "array", "items": element, "minItems": n, "maxItems": n}),
    };
    p["description"] = Value::from(description);
    p
}

fn element_type(scalar: Scalar) -> Value {
    match scalar {
        Scalar::U32 => json!({"type": "integer", "minimum": 0, "maximum": u32::MAX}),
        Scalar::U64 => json!({"type": "integer", "minimum": 0}),
        // JSON has no NaN or infinity: the message holds null instead.
        Scalar::F64 => json!({"type": ["number", "null"]}),
    }
}
