//! Zenoh session set-up shared by every Arena process (server, Rust agent, tests).
//!
//! One set of connection flags ([`ConnectArgs`]) becomes a [`zenoh::Config`] in layers, as the
//! zenoh examples do: an optional JSON5 file, then the flags, then `--cfg KEY:VALUE` overrides.
//! Whatever the layers say, two safety rules hold for every session this crate opens:
//!
//! * multicast scouting is **off** (`scouting/multicast/enabled = false`);
//! * the session never listens on all interfaces (`0.0.0.0`, `[::]`): such an endpoint is an error.
//!
//! Transport settings measured to matter for lockstep latency are applied by default:
//! `transport/unicast/lowlatency = true` with `transport/unicast/qos/enabled = false`. Gossip
//! scouting is off by default too (`scouting/gossip/enabled = false`): every session here has
//! explicit endpoints, so it discovers nothing, and with the low-latency transport zenoh 1.10's
//! gossip can deadlock a session when many peers join at once (its link-state handler sends on
//! a low-latency link while it holds the routing tables' locks: seen with 8 agents attaching on
//! a loaded machine, the server stuck in `route_data`).
//!
//! A session whose link breaks (a dropped connection, a lease expired during an outage) is
//! re-connected by Zenoh itself: zenoh 1.10 retries a closed session's `connect` endpoints with
//! `connect/retry` for as long as the session is open, whatever the mode, and
//! `connect/timeout_ms`/`connect/exit_on_failure` only govern the first `open` (a client's fails
//! at once; the agent retries it, `agent-rs/src/link.rs`). So the only setting applied for it is
//! the agents' `connect/retry` below; the lease stays Zenoh's (10 s: an outage shorter than that
//! closes nothing).

#![warn(missing_docs)]

mod args;
#[cfg(feature = "zenoh")]
mod session;

pub use args::*;
#[cfg(feature = "zenoh")]
pub use session::*;
