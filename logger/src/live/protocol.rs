//! The Foxglove WebSocket protocol, as far as a server that only publishes
//! needs it: what it says (`serverInfo`, `advertise`, `status`, message
//! data) and what it accepts from a client (`subscribe`, `unsubscribe`).
//! Everything a client sends is untrusted: a message that is not one of
//! these, or that names an unknown channel, is rejected with a reason.

use serde::Deserialize;
use serde_json::{json, Value};

/// The subprotocols a client may offer, in the server's order of preference.
pub const SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1", "foxglove.websocket.v1"];

/// Opcode of a binary message-data frame.
pub const MESSAGE_DATA: u8 = 0x01;

/// The most subscriptions a client may hold: more than every channel once.
pub const MAX_SUBSCRIPTIONS: usize = 64;

/// A channel as the server advertises it.
#[derive(Debug, Clone, PartialEq)]
pub struct Advertised {
    pub id: u32,
    pub topic: String,
    pub encoding: &'static str,
    pub schema_name: String,
    pub schema: String,
    pub schema_encoding: &'static str,
}

/// The subprotocol to answer a client that offered `offered` (the
/// `Sec-WebSocket-Protocol` values), if it offered one the server speaks.
pub fn choose_subprotocol<'a>(offered: impl IntoIterator<Item = &'a str>) -> Option<&'static str> {
    let offered: Vec<&str> = offered.into_iter().map(str::trim).collect();
    SUBPROTOCOLS.into_iter().find(|p| offered.contains(p))
}

pub fn server_info(name: &str, metadata: &[(&str, &str)]) -> String {
    let metadata: serde_json::Map<String, Value> = metadata
        .iter()
        .map(|(k, v)| (k.to_string(), Value::from(*v)))
        .collect();
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": metadata,
        "sessionId": name,
    })
    .to_string()
}

pub fn advertise(channels: &[Advertised]) -> String {
    let channels: Vec<Value> = channels
        .iter()
        .map(|c| {
            json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": c.encoding,
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": c.schema_encoding,
            })
        })
        .collect();
    json!({"op": "advertise", "channels": channels}).to_string()
}

/// Status levels of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info = 0,
    Warning = 1,
    Error = 2,
}

pub fn status(level: Level, message: &str) -> String {
    json!({"op": "status", "level": level as u8, "message": message}).to_string()
}

/// The binary frame of one message for subscription `subscription`.
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(MESSAGE_DATA);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&log_time_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// What a client asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Request {
    Subscribe(Vec<(u32, u32)>),
    Unsubscribe(Vec<u32>),
}

#[derive(Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
enum Incoming {
    Subscribe {
        subscriptions: Vec<Subscription>,
    },
    Unsubscribe {
        #[serde(rename = "subscriptionIds")]
        subscription_ids: Vec<u32>,
    },
}

#[derive(Deserialize)]
#[serde(rename_all = "camelCase")]
struct Subscription {
    id: u32,
    channel_id: u32,
}

/// The client's text message `text` as a request, or why it is refused.
/// `known` says whether a channel id is advertised.
pub fn parse_request(text: &str, known: impl Fn(u32) -> bool) -> Result<Request, String> {
    let incoming: Incoming = serde_json::from_str(text)
        .map_err(|e| format!("not a subscribe or unsubscribe message this server accepts ({e})"))?;
    match incoming {
        Incoming::Subscribe { subscriptions } => {
            if subscriptions.len() > MAX_SUBSCRIPTIONS {
                return Err(format!(
                    "{} subscriptions in one message; at most {MAX_SUBSCRIPTIONS}",
                    subscriptions.len()
                ));
            }
            if let Some(s) = subscriptions.iter().find(|s| !known(s.channel_id)) {
                return Err(format!("channel {} is not advertised", s.channel_id));
            }
            Ok(Request::Subscribe(
                subscriptions.iter().map(|s| (s.id, s.channel_id)).collect(),
            ))
        }
        Incoming::Unsubscribe { subscription_ids } => Ok(Request::Unsubscribe(subscription_ids)),
    }
}

/// The decimation a client asked for in its URL (`/?every=N`): every N-th
/// message of each channel; 1 when it asked for none. Refused when not a
/// positive integer.
pub fn every_from_path(path_and_query: &str) -> Result<u64, String> {
    let Some((_, query)) = path_and_query.split_once('?') else {
        return Ok(1);
    };
    for pair in query.split('&') {
        if let Some(value) = pair.strip_prefix("every=") {
            return match value.parse::<u64>() {
                Ok(n) if n >= 1 => Ok(n),
                _ => Err(format!(
                    "every={value}: the decimation must be a positive integer"
                )),
            };
        }
    }
    Ok(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_server_answers_with_a_subprotocol_the_client_offered() {
        assert_eq!(
            choose_subprotocol(["foxglove.websocket.v1"]),
            Some("foxglove.websocket.v1")
        );
        assert_eq!(
            choose_subprotocol(["x", " foxglove.sdk.v1", "foxglove.websocket.v1"]),
            Some("foxglove.sdk.v1")
        );
        assert_eq!(choose_subprotocol(["chat"]), None);
    }

    #[test]
    fn a_message_data_frame_is_opcode_subscription_time_then_payload() {
        let f = message_data(0x0102_0304, 0x1122_3344_5566_7788, b"ab");
        assert_eq!(
            f,
            [1, 4, 3, 2, 1, 0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11, b'a', b'b']
        );
    }

    #[test]
    fn requests_are_parsed_and_unknown_channels_or_ops_refused() {
        let known = |c| c < 3;
        assert_eq!(
            parse_request(
                r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":2}]}"#,
                known
            ),
            Ok(Request::Subscribe(vec![(7, 2)]))
        );
        assert_eq!(
            parse_request(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, known),
            Ok(Request::Unsubscribe(vec![7]))
        );
        let unknown = parse_request(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":9}]}"#,
            known,
        );
        assert_eq!(unknown, Err("channel 9 is not advertised".to_string()));
        for bad in [
            r#"{"op":"advertise","channels":[]}"#,
            "not json",
            r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":0}]}"#,
        ] {
            assert!(parse_request(bad, known).is_err(), "{bad}");
        }
        let many: Vec<String> = (0..=MAX_SUBSCRIPTIONS)
            .map(|i| format!(r#"{{"id":{i},"channelId":0}}"#))
            .collect();
        let text = format!(
            r#"{{"op":"subscribe","subscriptions":[{}]}}"#,
            many.join(",")
        );
        assert!(parse_request(&text, known).is_err());
    }

    #[test]
    fn decimation_comes_from_the_query() {
        assert_eq!(every_from_path("/"), Ok(1));
        assert_eq!(every_from_path("/?every=10"), Ok(10));
        assert_eq!(every_from_path("/?a=b&every=3"), Ok(3));
        assert!(every_from_path("/?every=0").is_err());
        assert!(every_from_path("/?every=x").is_err());
    }

    #[test]
    fn server_messages_carry_the_fields_the_protocol_names() {
        let info: Value =
            serde_json::from_str(&server_info("n", &[("mode", "realtime")])).expect("json");
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(info["metadata"]["mode"], "realtime");
        let ad: Value = serde_json::from_str(&advertise(&[Advertised {
            id: 1,
            topic: "measurement".into(),
            encoding: "cdr",
            schema_name: "nbeam/msg/Measurement".into(),
            schema: "uint64 seq\n".into(),
            schema_encoding: "ros2msg",
        }]))
        .expect("json");
        let c = &ad["channels"][0];
        assert_eq!(
            (&c["id"], &c["topic"], &c["encoding"], &c["schemaEncoding"]),
            (
                &json!(1),
                &json!("measurement"),
                &json!("cdr"),
                &json!("ros2msg")
            )
        );
        let st: Value = serde_json::from_str(&status(Level::Error, "no")).expect("json");
        assert_eq!((&st["op"], &st["level"]), (&json!("status"), &json!(2)));
    }
}
