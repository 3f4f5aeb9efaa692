//! The live stream: a Foxglove WebSocket server in the logger process, off
//! the loop's path (docs/live.md). Foxglove, PlotJuggler or any client of
//! the protocol connects to `ws://ADDR/` (offering the subprotocol
//! `foxglove.websocket.v1` or `foxglove.sdk.v1`), receives the channels
//! advertised with their `ros2msg` schemas, and subscribes; the messages it
//! gets are the very CDR bytes written to `run.mcap`. `ws://ADDR/?every=N`
//! asks for every N-th message of each sample channel.

pub mod protocol;
mod server;

pub use server::{ClientReport, ListenError, LiveReport, LiveServer, ServedChannel, MAX_CLIENTS};

use nbeam_shared::abi::SampleDesc;

use crate::mcap_log::cdr;

/// The advertisement of the channel of `desc`'s samples, with id `id`.
pub fn channel_of(desc: &SampleDesc, id: u32) -> protocol::Advertised {
    protocol::Advertised {
        id,
        topic: desc.topic.to_string(),
        encoding: cdr::MESSAGE_ENCODING,
        schema_name: cdr::type_name(desc),
        schema: cdr::definition(desc),
        schema_encoding: cdr::SCHEMA_ENCODING,
    }
}
