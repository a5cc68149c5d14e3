//! binpick's cell service: what a robot controller and the cell say to each other
//! (`protocol`: fixed-size big-endian int32 frames with fixed-point poses, and JSON lines).
//! The TCP server, the pick cycles behind it and the simulated robot client are to come
//! (see the issue that plans the cell); the message table is docs/protocol.md.

#![deny(missing_docs)]

pub mod protocol;

pub use protocol::{Frame, FrameError, FrameReader, JsonRequest, MessageType, Request, Status};
