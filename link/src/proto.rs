//! What a leader and an agent say to each other: JSON on the link. Nothing
//! in it becomes a command line: the agent runs only the programs its own
//! file lists.

use serde::{Deserialize, Serialize};

/// The leader asks an agent to run its share of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRequest {
    /// The run's name on the link (a key-expression chunk).
    pub run: String,
    /// The host the request is for (the agent checks it is its own).
    pub host: String,
    /// The leader's host.
    pub leader: String,
    /// The resolved scenario, as TOML; the agent parses and validates it.
    pub scenario: String,
}

/// The agent's answer to a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Answer {
    Accepted,
    Refused { reason: String },
}

/// A file of the rig's run directory, brought back to the leader's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunFile {
    pub name: String,
    pub text: String,
}

/// The agent's news about a run it accepted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum AgentEvent {
    /// Every port on the rig is connected: the leader may start.
    Ready,
    /// The rig's role ended: its exit code (`None`: killed by a signal),
    /// how, and the files it left.
    Finished {
        code: Option<i32>,
        how: String,
        files: Vec<RunFile>,
    },
    /// The rig's share could not start or went wrong before its role ran.
    Failed { reason: String, files: Vec<RunFile> },
}

/// The largest message either side accepts (a run's files included).
pub const MAX_MESSAGE: usize = 16 << 20;

/// Parse a message from the link, refusing oversized ones.
pub fn parse<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    if bytes.len() > MAX_MESSAGE {
        return Err(format!(
            "a message of {} bytes (at most {MAX_MESSAGE})",
            bytes.len()
        ));
    }
    serde_json::from_slice(bytes).map_err(|e| format!("not a message of this protocol: {e}"))
}

/// A message as bytes.
pub fn to_bytes<T: Serialize>(m: &T) -> Vec<u8> {
    // Serialising these plain structs cannot fail.
    serde_json::to_vec(m).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_and_foreign_bytes_are_refused() {
        let e = AgentEvent::Finished {
            code: Some(0),
            how: "exit status 0".into(),
            files: vec![RunFile {
                name: "plant.log".into(),
                text: "ok".into(),
            }],
        };
        assert_eq!(parse::<AgentEvent>(&to_bytes(&e)), Ok(e));
        assert!(parse::<RunRequest>(b"{\"run\":1}").is_err());
        assert!(parse::<Answer>(b"\xff\xfe").is_err());
        let extra = br#"{"run":"a","host":"h","leader":"l","scenario":"","command":["sh"]}"#;
        assert!(
            parse::<RunRequest>(extra).is_err(),
            "unknown fields are refused"
        );
    }
}
