//! The run as ROS 2 messages, in one place: [`observe`] maps the world's state to the wire's
//! messages (the `sim` → `protocol` boundary, used by the tick loop for every observation),
//! [`write`] records a run as a ROS 2 bag (`run.mcap`, docs/design.md §7.7) and [`read`] is
//! its reader (the viewer's replay, docs/design.md §7.8). The writer and the reader of the
//! format live side by side, and the reader's tests read what the writer wrote.
//!
//! **Rule:** no Zenoh, no threads of the loop, no knowledge of the server: it is given worlds,
//! messages and bytes. The writer owns one thread (compression) and its file.

#![warn(missing_docs)]

pub mod observe;
pub mod read;
pub mod write;

pub use write::{McapRecorder, TickRecord, ARENA_FRAME, ARENA_METADATA, FILE_NAME};
