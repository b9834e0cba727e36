//! The server's network side: one Zenoh session, the tick loop (lockstep or real-time), agent
//! presence through liveliness tokens, command validation and the control queryables.
//!
//! Everything Zenoh hands us arrives through callbacks that only forward an event into one
//! channel, so the tick loop is a plain single-threaded `recv_timeout` loop: no async runtime of
//! our own, no locks around the world.
//!
//! | module | concern |
//! |---|---|
//! | `serve` | [`serve`]: one run from set-up to final summary; the loop's state |
//! | `link` | the Zenoh session, every declaration, the events its callbacks forward |
//! | `lockstep`, `realtime` | the two tick loops |
//! | `outbox` | publishing: directly in lockstep, through a conflating outbox and its thread in real time |
//! | [`clock`] | when real-time ticks are due, late ticks; time source injectable for tests |
//! | `tick` | one tick's work: step, publish the next observations and the truth, record |
//! | `agents` | commands, telemetry and liveliness tokens from agents |
//! | `command` | [`check_command`]: validation of a command's bytes |
//! | `control` | the control queryables and `<arena>/status` |
//! | `episodes` | the current episode, its time limit, the reset asked for (docs/design.md §4.9) |
//! | `truth` | the ground-truth JSON of `<arena>/truth` |

mod agents;
pub mod clock;
mod command;
mod control;
mod episodes;
mod link;
mod lockstep;
mod outbox;
mod realtime;
mod serve;
mod tick;
mod truth;

pub use command::{check_command, Reject};
pub use serve::{listen, serve, Listening, Outcome, ServeOptions};
