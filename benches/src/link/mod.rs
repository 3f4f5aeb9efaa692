//! `link_bench`'s parts: the rows it runs across two hosts, and the plain
//! Zenoh ping-pong it measures on the same link beside the bridge.

pub mod figure;
pub mod ping;
pub mod rows;
