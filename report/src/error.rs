//! What can go wrong reading a run directory and writing its report.

use std::path::{Path, PathBuf};

use nbeam_shared::ConfigError;

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("reading {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}, line {line}: {message}")]
    Csv {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    Json { path: PathBuf, message: String },
    #[error(transparent)]
    Scenario(#[from] ConfigError),
    #[error("drawing {path}: {message} (are fonts installed? the figures need fontconfig and a sans-serif font such as fonts-dejavu-core)")]
    Plot { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error("{path}: {source} (not the JSON this build writes)")]
    Decode {
        path: PathBuf,
        source: nbeam_logger::mcap_log::DecodeError,
    },
    #[error("{dir} is not a run directory: {missing} is missing ({hint})")]
    NotARun {
        dir: PathBuf,
        missing: &'static str,
        hint: &'static str,
    },
}

impl ReportError {
    /// A `Write` error for `path`, for `map_err`.
    pub(crate) fn writing(path: &Path) -> impl Fn(std::io::Error) -> ReportError {
        let path = path.to_path_buf();
        move |source| ReportError::Write {
            path: path.clone(),
            source,
        }
    }

    /// A `Read` error for `path`, for `map_err`.
    pub(crate) fn reading(path: &Path) -> impl Fn(std::io::Error) -> ReportError {
        let path = path.to_path_buf();
        move |source| ReportError::Read {
            path: path.clone(),
            source,
        }
    }
}
