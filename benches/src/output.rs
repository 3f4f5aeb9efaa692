//! Where a benchmark writes its JSON: `--out PATH`, by default
//! `<target>/bench/<name>.json` under the workspace's target directory, so
//! that a run leaves nothing in the directory it was started from.

use std::ffi::OsString;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::Value;

/// The default `--out` of the benchmark writing `file_name`.
pub fn default_out(file_name: &str) -> PathBuf {
    target_dir(std::env::var_os("CARGO_TARGET_DIR"))
        .join("bench")
        .join(file_name)
}

/// Cargo's target directory: `CARGO_TARGET_DIR` when set (as cargo reads
/// it), else `target` beside this crate in the workspace.
fn target_dir(cargo_target_dir: Option<OsString>) -> PathBuf {
    match cargo_target_dir {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => workspace_dir().join("target"),
    }
}

/// The main workspace's directory.
pub fn workspace_dir() -> &'static Path {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    crate_dir.parent().unwrap_or(crate_dir)
}

/// Create the directory `path` goes in, so that a bad `--out` fails before
/// the measurement rather than after it.
pub fn create_parent(path: &Path) -> anyhow::Result<()> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir).with_context(|| {
            format!(
                "cannot create the directory {} for the results; choose another file with --out PATH",
                dir.display()
            )
        }),
        None => Ok(()),
    }
}

/// Write `results` to `path` as pretty JSON, creating its directory, and
/// say where.
pub fn write_results(path: &Path, results: &Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(results)?;
    create_parent(path)?;
    std::fs::write(path, text).with_context(|| {
        format!(
            "cannot write the results to {}; choose a writable file with --out PATH",
            path.display()
        )
    })?;
    println!("results written to {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_under_cargo_target_dir_when_set_else_the_workspace_target() {
        assert_eq!(
            target_dir(Some("/tmp/elsewhere".into())),
            Path::new("/tmp/elsewhere")
        );
        let workspace_target = target_dir(None);
        assert_eq!(target_dir(Some(OsString::new())), workspace_target);
        assert!(workspace_target.ends_with("target"));
        let workspace = workspace_target.parent().expect("workspace");
        assert!(workspace.join("benches").join("Cargo.toml").is_file());
        assert!(default_out("x.json").ends_with("bench/x.json"));
    }

    #[test]
    fn missing_directories_are_created() {
        let dir = std::env::temp_dir().join(format!("nbeam-bench-out-{}", std::process::id()));
        let path = dir.join("a").join("b").join("r.json");
        write_results(&path, &serde_json::json!({"bench": "t"})).expect("written");
        let back: Value =
            serde_json::from_str(&std::fs::read_to_string(&path).expect("read")).expect("json");
        assert_eq!(back["bench"], "t");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_unwritable_path_is_named_in_the_error_with_the_way_out() {
        let path = Path::new("/dev/null/r.json");
        for e in [
            create_parent(path).unwrap_err(),
            write_results(path, &Value::Null).unwrap_err(),
        ] {
            let e = format!("{e:#}");
            assert!(e.contains("/dev/null"), "{e}");
            assert!(e.contains("--out PATH"), "{e}");
        }
    }
}
