//! What every stage of the pipeline agrees on: the scenario configuration,
//! the nominal model known to the estimator and the controller, the signed
//! power used by every terminal sliding law, Lemma 1's bound, and the records
//! that pass between stages.

pub mod abi;
pub mod clock;
pub mod config;
pub mod digest;
pub mod exit;
pub mod galerkin;
pub mod health;
pub mod ipc;
pub mod json;
pub mod lemma;
pub mod link;
pub mod link_report;
pub mod math;
pub mod model;
pub mod node;
pub mod record;
pub mod role;
pub mod rt;
pub mod samples;
pub mod wait;

pub use config::{ConfigError, Problem, Scenario};
pub use digest::TrajectoryDigest;
pub use lemma::Lemma1;
pub use math::{sgn, sig};
pub use model::{Coefficients, NominalModel};
pub use role::Role;
