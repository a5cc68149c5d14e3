//! binpick's cell service: the robot protocol ([`protocol`]: fixed-size big-endian int32
//! frames with fixed-point poses, and JSON lines), the TCP server and the cell behind it
//! ([`server`]), its configuration ([`config`]), scan sources ([`source`]: a watched folder or
//! the simulator), perception and planning per capture ([`pipeline`]), the state that
//! survives restarts ([`state`]), a client ([`client`]) and the simulated robot that runs
//! pick cycles through it ([`robot`]), the demo that shows it all ([`demo`]), and the operator's web view ([`web`]) with the overlays it shares with the demo ([`overlay`]). The message table is docs/protocol.md.

#![deny(missing_docs)]

pub mod client;
pub mod config;
pub mod demo;
pub mod error;
pub mod overlay;
pub mod pipeline;
pub mod piston;
pub mod piston_cycle;
pub mod protocol;
pub mod recording;
pub mod robot;
pub mod server;
pub mod source;
pub mod state;
pub mod web;

pub use error::{CellError, Result};
pub use protocol::{Frame, FrameError, FrameReader, JsonRequest, JsonResponse, MessageType, Reply, Request, Status};
