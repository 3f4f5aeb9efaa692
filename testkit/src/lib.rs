//! Test support shared by the crates' test suites; a dev-dependency only.

pub mod alloc_count;
pub mod domain;
pub mod python;
pub mod two_hosts;

pub use domain::Domain;
