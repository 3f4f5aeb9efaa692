//! Two hosts on one machine (`netns/two_hosts.sh`): two network namespaces
//! joined by a veth pair, each command on a side in a mount namespace with
//! its own `/dev/shm` and iceoryx2 root, so only the network crosses.
//! Taken down, with every process on either side, when dropped.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A side of the pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The rig's computer, 10.77.0.1.
    Rig,
    /// The operator's machine, 10.77.0.2.
    Op,
}

impl Side {
    pub fn name(self) -> &'static str {
        match self {
            Side::Rig => "rig",
            Side::Op => "op",
        }
    }

    pub fn address(self) -> &'static str {
        match self {
            Side::Rig => "10.77.0.1",
            Side::Op => "10.77.0.2",
        }
    }
}

/// The pair, up while this lives.
pub struct TwoHosts {
    name: String,
    private: Vec<PathBuf>,
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("netns/two_hosts.sh")
}

impl TwoHosts {
    /// Bring the pair up as `name` (at most 8 characters); `private` are
    /// directories each side gets a private, empty copy of (a test domain's
    /// iceoryx2 root, say).
    pub fn up(name: &str, private: &[&Path]) -> TwoHosts {
        let out = Command::new(script())
            .args(["up", name])
            .output()
            .expect("running two_hosts.sh");
        assert!(
            out.status.success(),
            "two_hosts.sh up {name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        TwoHosts {
            name: name.to_string(),
            private: private.iter().map(|p| p.to_path_buf()).collect(),
        }
    }

    /// `program args` to run on `side`.
    pub fn command(&self, side: Side, program: &str, args: &[&str]) -> Command {
        let mut c = Command::new(script());
        c.args(["run", &self.name, side.name(), program]).args(args);
        let private: Vec<String> = self
            .private
            .iter()
            .map(|p| p.display().to_string())
            .collect();
        c.env("TWO_HOSTS_PRIVATE", private.join(":"));
        c
    }

    /// Run `sh -c script` on `side` to its end.
    pub fn sh(&self, side: Side, script: &str) -> Output {
        self.command(side, "sh", &["-c", script])
            .output()
            .expect("running a command on a side")
    }

    pub fn namespace(&self, side: Side) -> String {
        format!("{}-{}", self.name, side.name())
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        let _ = Command::new(script()).args(["down", &self.name]).output();
    }
}
