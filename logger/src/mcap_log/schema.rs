//! The channels' JSON Schemas (`jsonschema` encoding): one property per
//! message field, with its unit and, for floats, that non-finite values are
//! `null`.

use serde_json::{json, Map, Value};

use nbeam_shared::ipc::topic;

/// One property of a schema: JSON type, description with unit, array length.
struct Prop {
    name: &'static str,
    ty: &'static str,
    len: usize,
    description: &'static str,
}

const fn p(name: &'static str, ty: &'static str, description: &'static str) -> Prop {
    Prop {
        name,
        ty,
        len: 0,
        description,
    }
}

const fn arr(name: &'static str, len: usize, description: &'static str) -> Prop {
    Prop {
        name,
        ty: "number",
        len,
        description,
    }
}

const SEQ: Prop = p("seq", "integer", "period k, from 0");
const STAMP: Prop = p(
    "stamp_ns",
    "integer",
    "CLOCK_MONOTONIC when published, ns (also the message's log and publish time)",
);

/// What the file says about a channel.
pub(super) struct ChannelSpec {
    pub topic: &'static str,
    /// The iceoryx2 type name.
    pub schema_name: &'static str,
    pub description: &'static str,
    props: &'static [Prop],
}

impl ChannelSpec {
    /// The JSON Schema of the channel's messages.
    pub fn schema(&self) -> Value {
        json_schema(self.schema_name, self.description, self.props)
    }
}

/// The channels, in the order of [`TOPICS`].
pub(super) const CHANNELS: [ChannelSpec; 4] = [
    ChannelSpec {
        topic: topic::MEASUREMENT,
        schema_name: "nbeam::Measurement",
        description: "Measurement k, published by the plant at tick k",
        props: &[
            SEQ,
            p("t", "number", "plant time t_k = k Ts, s"),
            STAMP,
            p("y", "number", "output y = x1 + v"),
            arr("x_measured", 2, "measured [x1, x2]"),
            p(
                "u_applied",
                "number",
                "command applied over [t_{k-1}, t_k), after the plant's limits",
            ),
            p("flags", "integer", "bit 31: end of run"),
        ],
    },
    ChannelSpec {
        topic: topic::TRUTH,
        schema_name: "nbeam::PlantTruth",
        description: "Truth at tick k (simulation only), published once command k is applied",
        props: &[
            SEQ,
            p("t", "number", "plant time t_k, s"),
            STAMP,
            arr("x", 2, "true [x1, x2] at t_k"),
            p("d", "number", "disturbance d(t_k)"),
            p("u_applied", "number", "command applied over [t_k, t_{k+1})"),
            p(
                "flags",
                "integer",
                "1 deadline missed, 2 safe command, 4 saturated, 8 non-finite replaced; bit 31 end",
            ),
        ],
    },
    ChannelSpec {
        topic: topic::ESTIMATE,
        schema_name: "nbeam::Estimate",
        description: "Estimate k, published by the estimator",
        props: &[
            SEQ,
            STAMP,
            arr("x_hat", 2, "estimated [x1, x2]"),
            p("k1_hat", "number", "estimated stiffness K1"),
            arr(
                "p_diag",
                3,
                "diagonal of the covariance P (zeros for measured states)",
            ),
            p("flags", "integer", "bit 31: end of run"),
        ],
    },
    ChannelSpec {
        topic: topic::COMMAND,
        schema_name: "nbeam::Command",
        description: "Command k, published by the controller",
        props: &[
            SEQ,
            STAMP,
            p("u", "number", "requested input u_c for [t_k, t_{k+1})"),
            p(
                "d_hat",
                "number",
                "disturbance estimate d-hat (D-hat in the saturated law)",
            ),
            p("s", "number", "observer variable s"),
            p("s2", "number", "sliding variable s2 (SMC: s)"),
            p(
                "flags",
                "integer",
                "1 singular term floored, 2 non-finite replaced; bit 31 end",
            ),
        ],
    },
];

/// The JSON Schema of a channel's messages.
fn json_schema(title: &str, description: &str, props: &[Prop]) -> Value {
    let mut properties = Map::new();
    for prop in props {
        let number_note = " (null where not finite)";
        let v = match (prop.len, prop.ty) {
            (0, "integer") => {
                json!({"type": "integer", "minimum": 0, "description": prop.description})
            }
            (0, ty) => {
                json!({"type": ty, "description": format!("{}{number_note}", prop.description)})
            }
            (n, ty) => json!({
                "type": "array",
                "items": {"type": ty},
                "minItems": n,
                "maxItems": n,
                "description": format!("{}{number_note}", prop.description),
            }),
        };
        properties.insert(prop.name.to_string(), v);
    }
    let required: Vec<Value> = props.iter().map(|p| Value::from(p.name)).collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
    })
}

/// The JSON Schema of `topic`'s messages, as written into the file.
pub fn schema_of(topic: &str) -> Option<Value> {
    CHANNELS
        .iter()
        .find(|c| c.topic == topic)
        .map(ChannelSpec::schema)
}

/// Names of the topics, in channel order.
pub const TOPICS: [&str; 4] = [
    CHANNELS[0].topic,
    CHANNELS[1].topic,
    CHANNELS[2].topic,
    CHANNELS[3].topic,
];
