//! The loop across two hosts over Zenoh.
//!
//! A scenario that places the plant on a rig (`processes.plant.host`) runs
//! the rest of the loop on the leader's host. Each side has a bridge
//! ([`bridge`]) between its own iceoryx2 topics and the link: the rig's
//! forwards measurement, truth and status and takes in command and the
//! start/stop events; the leader's does the reverse. Every frame that
//! arrives is judged by [`nbeam_shared::link::Inlet`] and counted when
//! rejected. [`session`] opens the Zenoh sessions from the scenario's
//! `[hosts]` and the agent's own file, [`keys`] names everything on the
//! link, [`proto`] is what a leader and an agent say to each other, and
//! [`delay`] the delay line a test or a study may switch on.

pub mod bridge;
pub mod delay;
pub mod keys;
pub mod proto;
pub mod report;
pub mod session;

pub use report::{LinkReport, TopicCounts};
pub use session::{LinkError, SessionSpec};
