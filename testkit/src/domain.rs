//! An iceoryx2 domain of the test binary's own: a config file with its own
//! shared-memory prefix and root directory, handed to every process the test
//! starts through `NBEAM_ICEORYX2_CONFIG`. Two checkouts' suites then run on
//! one machine at once, and a test's leftover check sees only its own files.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The variable every project process reads (`nbeam_shared::ipc::DOMAIN_ENV`).
pub const DOMAIN_ENV: &str = "NBEAM_ICEORYX2_CONFIG";

#[derive(Debug, Clone)]
pub struct Domain {
    /// Shared-memory names start with it.
    pub prefix: String,
    /// iceoryx2's node and service directories live below it.
    pub root: PathBuf,
    pub config: PathBuf,
}

impl Domain {
    /// A fresh domain named after `tag` and this process; the domains of
    /// test processes that are gone are removed first.
    pub fn new(tag: &str) -> Domain {
        remove_stale_domains();
        let id = format!("nbt{}{tag}", std::process::id());
        let dir = std::env::temp_dir().join(format!("nbeam-domain-{id}"));
        let root = dir.join("iceoryx2");
        std::fs::create_dir_all(&root).expect("creating the test's iceoryx2 root");
        let config = dir.join("iceoryx2.toml");
        let prefix = format!("{id}_");
        let text = format!(
            "[global]\nprefix = \"{prefix}\"\nroot-path = \"{}/\"\n",
            root.display()
        );
        std::fs::write(&config, text).expect("writing the test's iceoryx2 config");
        Domain {
            prefix,
            root,
            config,
        }
    }

    /// This test binary's domain, made once.
    pub fn shared() -> &'static Domain {
        static DOMAIN: OnceLock<Domain> = OnceLock::new();
        DOMAIN.get_or_init(|| Domain::new("suite"))
    }

    /// Start `cmd` in this domain.
    pub fn isolate<'c>(&self, cmd: &'c mut Command) -> &'c mut Command {
        cmd.env(DOMAIN_ENV, &self.config)
    }

    /// The files a run may leave behind: every file of the domain but its
    /// management segment, which iceoryx2 creates with the domain's first
    /// node and keeps for the domain's life (the default domain has one too).
    pub fn run_entries(&self) -> BTreeSet<String> {
        let mut set = self.entries();
        set.retain(|e| !e.ends_with(".global_mgmt"));
        set
    }

    /// Every file of this domain: shared memory under `/dev/shm` with its
    /// prefix, and everything below its root.
    pub fn entries(&self) -> BTreeSet<String> {
        let mut set = BTreeSet::new();
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with(&self.prefix) {
                    set.insert(format!("/dev/shm/{name}"));
                }
            }
        }
        walk(&self.root, &mut set);
        set
    }
}

fn walk(dir: &Path, set: &mut BTreeSet<String>) {
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = e.path();
        if path.is_dir() {
            walk(&path, set);
        } else {
            set.insert(path.display().to_string());
        }
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        for e in self.entries() {
            let _ = std::fs::remove_file(e);
        }
        if let Some(dir) = self.config.parent() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

/// The pid in a test domain's name `nbt<pid><tag>...`.
fn owner_pid(name: &str) -> Option<u32> {
    let digits: String = name
        .strip_prefix("nbt")?
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().ok()
}

/// Remove the files of test domains whose process has exited (a killed
/// test run cannot clean up after itself).
fn remove_stale_domains() {
    let gone = |name: &str| {
        owner_pid(name).is_some_and(|pid| !Path::new(&format!("/proc/{pid}")).exists())
    };
    for e in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        if gone(&e.file_name().to_string_lossy()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
    for e in std::fs::read_dir(std::env::temp_dir())
        .into_iter()
        .flatten()
        .flatten()
    {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.strip_prefix("nbeam-domain-").is_some_and(gone) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_domain_is_named_after_its_process_and_removed_with_it() {
        let d = Domain::new("unit");
        assert_eq!(owner_pid(&d.prefix), Some(std::process::id()));
        let text = std::fs::read_to_string(&d.config).expect("config written");
        assert!(
            text.contains(&format!("prefix = \"{}\"", d.prefix)),
            "{text}"
        );
        let dir = d.config.parent().expect("dir").to_path_buf();
        drop(d);
        assert!(!dir.exists());
        assert_eq!(owner_pid("iox2_x"), None);
    }
}
