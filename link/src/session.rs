//! Opening a Zenoh session for one side of the link.

use std::path::PathBuf;
use std::time::Duration;

use zenoh::{Config, Session, Wait};

/// Why the link could not do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("Zenoh configuration {key} = {value}: {detail}")]
    Config {
        key: String,
        value: String,
        detail: String,
    },
    #[error("reading the password of user `{user}` from {path}: {detail}")]
    Password {
        user: String,
        path: String,
        detail: String,
    },
    #[error("opening a Zenoh session (listen {listen:?}, connect {connect:?}): {detail}")]
    Open {
        listen: Vec<String>,
        connect: Vec<String>,
        detail: String,
    },
    #[error("{what} on `{key}`: {detail}")]
    Zenoh {
        what: &'static str,
        key: String,
        detail: String,
    },
    #[error(transparent)]
    Ipc(#[from] nbeam_shared::ipc::IpcError),
}

impl LinkError {
    pub fn zenoh(what: &'static str, key: &str, detail: impl std::fmt::Display) -> LinkError {
        LinkError::Zenoh {
            what,
            key: key.to_string(),
            detail: detail.to_string(),
        }
    }
}

/// What one side's session needs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionSpec {
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// Credentials this side presents: user and the file with its password.
    pub credentials: Option<(String, PathBuf)>,
    /// `user:password` lines this side accepts; with it, a peer without
    /// credentials is refused.
    pub dictionary_file: Option<PathBuf>,
    /// How long a silent peer is kept before it is declared gone.
    pub lease: Duration,
}

/// The lease of both sides: a lost peer (a killed agent's socket closes at
/// once; a cable pulled is silence) is declared gone after it; a shorter
/// cut only delays samples.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(2);

fn json_list(v: &[String]) -> String {
    let quoted: Vec<String> = v.iter().map(|e| json_string(e)).collect();
    format!("[{}]", quoted.join(","))
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

fn set(c: &mut Config, key: &str, value: String) -> Result<(), LinkError> {
    c.insert_json5(key, &value).map_err(|e| LinkError::Config {
        key: key.to_string(),
        value: if key.ends_with("password") {
            "(hidden)".into()
        } else {
            value.clone()
        },
        detail: e.to_string(),
    })
}

fn read_password(user: &str, path: &std::path::Path) -> Result<String, LinkError> {
    let text = std::fs::read_to_string(path).map_err(|e| LinkError::Password {
        user: user.to_string(),
        path: path.display().to_string(),
        detail: e.to_string(),
    })?;
    let line = text.lines().next().unwrap_or("").trim_end();
    if line.is_empty() {
        return Err(LinkError::Password {
            user: user.to_string(),
            path: path.display().to_string(),
            detail: "the first line is empty".into(),
        });
    }
    Ok(line.to_string())
}

/// The Zenoh configuration of `spec`: a peer with no scouting (it talks
/// only to the endpoints it is given), the low-latency transport, and the
/// lease.
pub fn config(spec: &SessionSpec) -> Result<Config, LinkError> {
    let mut c = Config::default();
    set(&mut c, "mode", json_string("peer"))?;
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    set(&mut c, "transport/unicast/lowlatency", "true".into())?;
    set(&mut c, "transport/unicast/qos/enabled", "false".into())?;
    set(&mut c, "listen/endpoints", json_list(&spec.listen))?;
    set(&mut c, "connect/endpoints", json_list(&spec.connect))?;
    let lease_ms = spec.lease.as_millis().max(1);
    set(&mut c, "transport/link/tx/lease", lease_ms.to_string())?;
    if let Some((user, path)) = &spec.credentials {
        let password = read_password(user, path)?;
        set(&mut c, "transport/auth/usrpwd/user", json_string(user))?;
        set(
            &mut c,
            "transport/auth/usrpwd/password",
            json_string(&password),
        )?;
    }
    if let Some(dict) = &spec.dictionary_file {
        set(
            &mut c,
            "transport/auth/usrpwd/dictionary_file",
            json_string(&dict.display().to_string()),
        )?;
    }
    Ok(c)
}

/// Open the session.
pub fn open(spec: &SessionSpec) -> Result<Session, LinkError> {
    let c = config(spec)?;
    zenoh::open(c).wait().map_err(|e| LinkError::Open {
        listen: spec.listen.clone(),
        connect: spec.connect.clone(),
        detail: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_password_file_must_hold_a_password() {
        let dir = std::env::temp_dir().join(format!("nbeam-link-pw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let empty = dir.join("empty");
        std::fs::write(&empty, "\n").expect("write");
        let err = read_password("op", &empty).expect_err("empty");
        assert!(err.to_string().contains("first line is empty"), "{err}");
        let missing = read_password("op", &dir.join("none")).expect_err("missing");
        assert!(missing.to_string().contains("user `op`"), "{missing}");
        let good = dir.join("good");
        std::fs::write(&good, "s3cret\nignored\n").expect("write");
        assert_eq!(read_password("op", &good).expect("read"), "s3cret");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_configuration_takes_every_key_this_build_sets() {
        let spec = SessionSpec {
            listen: vec!["tcp/127.0.0.1:0".into()],
            connect: vec!["tcp/127.0.0.1:7447".into()],
            dictionary_file: Some("/nonexistent/users".into()),
            lease: DEFAULT_LEASE,
            ..Default::default()
        };
        config(&spec).expect("every key is one Zenoh knows");
    }
}
