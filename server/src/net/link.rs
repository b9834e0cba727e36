//! What the loop needs of the outside world, and nothing more: a [`Link`] it publishes on
//! ([`Topic`]), receives [`Event`]s from (with a timeout) and answers control queries through
//! ([`ControlQuery`]).
//!
//! The production link is [`super::zenoh_link::ZenohLink`], which [`super::listen`] opens; the
//! loop's unit tests drive it through the in-memory `memory::MemoryLink` instead, with a
//! [`super::clock::ManualClock`] — no session, no thread, no real time. The loop owns its link
//! as a `Box<dyn Link>`: one indirect call per publication or event, nothing else on the hot
//! path.

use std::time::Duration;

use arena_protocol::keys::ControlOp;
use arena_ros2::{CommandType, Ros2Topic};

/// A key the server publishes on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Topic {
    /// `robot_<k>/obs`.
    Obs(usize),
    /// `<arena>/truth/robot_<k>/obs`.
    TruthObs(usize),
    /// `<arena>/truth`.
    Truth,
    /// `<arena>/status`.
    Status,
    /// A topic of the ROS 2 graph (`--ros2`).
    Ros2(Ros2Topic),
}

/// What the link hands the tick loop, in arrival order.
pub(super) enum Event {
    /// A sample on `robot_<k>/cmd_vel` of an existing robot, not yet decoded.
    Cmd { robot: usize, payload: Vec<u8> },
    /// A sample on `robot_<k>/telemetry` of an existing robot, not yet decoded.
    Telemetry { robot: usize, payload: Vec<u8> },
    /// A sample on the command key of a robot that does not exist.
    UnknownRobot,
    /// An agent's liveliness token appeared (`alive`) or disappeared.
    Token { robot: usize, alive: bool },
    /// A query on `control/<op>`, to be answered by the loop.
    Control(ControlOp, ControlQuery),
    /// A sample on `/robot_<k>/cmd_vel` of the ROS 2 graph, for a robot driven from it
    /// (`--ros2-agent`), not yet decoded.
    Ros2Cmd {
        robot: usize,
        ty: CommandType,
        payload: Vec<u8>,
    },
    /// A publisher on `/robot_<k>/cmd_vel` of the ROS 2 graph appeared (`alive`) or went.
    Ros2Agent { robot: usize, alive: bool },
}

/// The answer to a control query: a JSON reply, or the message of an error reply.
pub(super) type Reply = Result<String, String>;

/// A control query as the loop sees it: its payload, and where its answer goes. The link that
/// received it says how the answer is sent ([`Link::answer`] runs [`ControlQuery::answer`] now or
/// later, on its own terms).
pub(super) struct ControlQuery {
    payload: Vec<u8>,
    respond: Box<dyn FnOnce(Reply) + Send>,
}

impl ControlQuery {
    /// A query carrying `payload` (empty without one), answered by `respond`.
    pub(super) fn new(payload: Vec<u8>, respond: impl FnOnce(Reply) + Send + 'static) -> Self {
        ControlQuery {
            payload,
            respond: Box::new(respond),
        }
    }

    /// What the query carries (empty when it carries nothing).
    pub(super) fn payload(&self) -> &[u8] {
        &self.payload
    }

    /// Sends `reply` to the querier, on the calling thread.
    pub(super) fn answer(self, reply: Reply) {
        (self.respond)(reply)
    }
}

/// Where the loop's publications go and its events come from. The loop is single-threaded and
/// calls every method from its own thread; an implementation may hand work to a thread of its
/// own (the Zenoh link does in real time: [`super::outbox`]).
pub(super) trait Link: Send {
    /// Publishes `payload` on `topic`: now, or later (a conflating link may replace a payload
    /// not sent yet by a newer one of the same topic, see [`Link::superseded`]).
    fn put(&mut self, topic: Topic, payload: Vec<u8>);

    /// Waits up to `timeout` for the next event; `None` when none came in time. The wait is
    /// the link's: the Zenoh link blocks on its channel, an in-memory one moves its manual clock.
    fn next_event(&mut self, timeout: Duration) -> Option<Event>;

    /// Sends `reply` to `query`, in order with the publications handed over before it.
    fn answer(&mut self, query: ControlQuery, reply: Reply);

    /// Payloads replaced before they were sent (`None` when the link publishes directly).
    fn superseded(&self) -> Option<u64>;

    /// Sends what is still pending (bounded in time) and closes the link; after it, agents
    /// see the server gone.
    fn close(self: Box<Self>);
}
