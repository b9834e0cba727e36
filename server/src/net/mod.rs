//! The server's tick loop (lockstep or real-time) and what it serves over: one Zenoh session,
//! agent presence through liveliness tokens, command validation and the control queryables.
//!
//! The loop reaches the outside world only through the link it is given (the `Link` trait of
//! `link`: publish, receive the next event with a timeout, answer a control query) and reads the
//! time only from the [`clock::TimeSource`] it is given. [`listen`] and [`serve()`] give it the
//! Zenoh link and the system clock; its unit tests give it an in-memory link, in-memory agents
//! and a [`clock::ManualClock`], so they run ticks without a network or real waiting.
//!
//! Everything Zenoh hands us arrives through callbacks that only forward an event into one
//! channel, which the Zenoh link's `next_event` drains with `recv_timeout`: the tick loop is a
//! plain single-threaded loop, no async runtime of our own, no locks around the world.
//!
//! | module | concern |
//! |---|---|
//! | `serve` | [`serve()`], [`listen`]: one run from set-up to final summary; the loop's state, built on a link and a time source |
//! | `link` | the `Link` trait: what the loop needs of the outside world (topics, events, control queries) |
//! | `zenoh_link` | the production link: the Zenoh session, every declaration, the events its callbacks forward |
//! | `lockstep`, `realtime` | the two tick loops |
//! | `outbox` | the Zenoh link's publishing: directly in lockstep, through a conflating outbox and its thread in real time |
//! | [`clock`] | when real-time ticks are due, late ticks; the time source every wait of the loop reads |
//! | `profile` | (the lockstep bench) where each tick's time goes, phase by phase: [`TickBreakdown`] |
//! | `tick` | one tick's work: step, publish the next observations and the truth, record |
//! | `agents` | commands, telemetry and liveliness tokens from agents |
//! | `command` | [`check_command`]: validation of a command's bytes |
//! | `control` | the control queryables and `<arena>/status` |
//! | `arena_step::Episodes` | the current episode, its time limit, the reset asked for (docs/design.md §4.9), in arena-step with the world's part of a tick (`advance_world`), shared with the batched mode |
//! | `truth` | the ground-truth JSON of `<arena>/truth` |
//! | `ros2` | `--ros2`: the tick's messages on the ROS 2 graph, commands of robots driven from it |
//! | `memory` | (tests only) an in-memory link and scripted agents on a manual clock; the loop's unit tests |

mod agents;
pub mod clock;
mod command;
mod control;
mod link;
mod lockstep;
#[cfg(test)]
mod memory;
mod outbox;
mod profile;
mod realtime;
mod ros2;
mod serve;
mod tick;
mod truth;
mod zenoh_link;

pub use arena_ros2::Ros2Config;
pub use command::{check_command, check_ros2_command, Reject};
pub use profile::TickBreakdown;
pub use serve::{listen, serve, Listening, Outcome, ServeOptions};
