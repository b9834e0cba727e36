//! Where the server's publications go: straight to Zenoh in lockstep, through a conflating
//! outbox drained by one thread in real time (docs/design.md §4.7 "A lost link").
//!
//! Sessions use Zenoh's low-latency transport, whose `put` writes to the TCP socket itself:
//! once a dead link has filled the socket's buffer, a `put` blocks until the link is back, and
//! a real-time loop that published itself would stop ticking with it. In real time the loop
//! therefore only hands each payload to the [`Outbox`], which keeps **one payload per key**
//! (each robot's observation, each truth copy, the truth, the status): a newer payload replaces
//! one the thread has not sent yet, and the replaced one is counted as superseded — a stale
//! observation is worth nothing to a real-time agent, and the box stays bounded however long
//! the link is down. The thread sends what the box holds in the order it was handed over
//! (oldest first), so the final status still comes after the last observation. The replies to
//! control queries go the same way (a reply writes to the querier's link, which may be the
//! dead one): each is a [`Job`] the thread runs in its turn, never replaced, at most
//! [`MAX_PENDING_REPLIES`] at once — past that the loop answers itself, as it would without
//! the box. Lockstep keeps publishing and replying directly: its loop waits for the agents
//! anyway, and a hand-over to a thread would add to every tick's latency.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use arena_ros2::{Ros2Node, Ros2Topic};
use arena_transport::put_logged;
use zenoh::pubsub::Publisher;

use super::link::Topic;

/// Work for the outbox's thread other than a publication: answering a control query (the
/// reply, and dropping the query, which sends Zenoh's final response, both write to the
/// querier's link).
pub(super) type Job = Box<dyn FnOnce() + Send + 'static>;

/// Replies the thread may hold at once; the loop runs a further one itself. Queries come from
/// operators' tools, a handful per run: the bound only matters under a flood of them.
pub(super) const MAX_PENDING_REPLIES: usize = 256;

/// Every publisher of the server, one per [`Topic`].
pub(super) struct Publishers {
    /// One observation publisher per robot, indexed by robot.
    pub(super) obs: Vec<Publisher<'static>>,
    /// `<arena>/truth/robot_<k>/obs`, indexed by robot; empty without `run.publish_truth`.
    pub(super) truth_obs: Vec<Publisher<'static>>,
    /// `<arena>/truth`.
    pub(super) truth: Publisher<'static>,
    /// `<arena>/status`.
    pub(super) status: Publisher<'static>,
    /// The ROS 2 node's publishers (`--ros2`; `None` without).
    pub(super) ros2: Option<Ros2Node>,
    /// The Foxglove server's channels (`--foxglove`; `None` without).
    pub(super) foxglove: Option<arena_foxglove::FoxgloveLive>,
}

impl Publishers {
    fn put(&self, topic: Topic, payload: Vec<u8>) {
        let publisher = match topic {
            Topic::Obs(k) => &self.obs[k],
            Topic::TruthObs(k) => &self.truth_obs[k],
            Topic::Truth => &self.truth,
            Topic::Status => &self.status,
            Topic::Ros2(topic) => {
                if let Some(live) = &self.foxglove {
                    live.log(topic, &payload);
                }
                if let Some(node) = &self.ros2 {
                    node.put(topic, self.obs.len(), payload);
                }
                return;
            }
        };
        put_logged(publisher, payload);
    }
}

/// What the outbox's thread sends to: the publishers (and, in the unit tests, a recorder).
trait Sink: Send + 'static {
    fn send(&self, topic: Topic, payload: Vec<u8>);
}

impl Sink for Publishers {
    fn send(&self, topic: Topic, payload: Vec<u8>) {
        self.put(topic, payload);
    }
}

/// Slots in the box for `robot_count` robots: observations, truth copies, truth, status, then
/// the ROS 2 topics (unused without `--ros2`).
fn slot_count(robot_count: usize) -> usize {
    2 * robot_count + 2 + Ros2Topic::count(robot_count)
}

/// The slot of each topic in the box: observations, truth copies, truth, status, ROS 2 topics.
fn slot_of(topic: Topic, robot_count: usize) -> usize {
    match topic {
        Topic::Obs(k) => k,
        Topic::TruthObs(k) => robot_count + k,
        Topic::Truth => 2 * robot_count,
        Topic::Status => 2 * robot_count + 1,
        Topic::Ros2(topic) => 2 * robot_count + 2 + topic.slot(robot_count),
    }
}

fn topic_of(slot: usize, robot_count: usize) -> Topic {
    match slot {
        k if k < robot_count => Topic::Obs(k),
        k if k < 2 * robot_count => Topic::TruthObs(k - robot_count),
        k if k == 2 * robot_count => Topic::Truth,
        k if k == 2 * robot_count + 1 => Topic::Status,
        k => Topic::Ros2(Ros2Topic::from_slot(k - 2 * robot_count - 2, robot_count)),
    }
}

/// How the server publishes: directly, or through the box and its thread.
pub(super) enum Outbox {
    /// Every `put` on the caller's thread (lockstep).
    Direct(Box<Publishers>),
    /// Handed to a thread, one pending payload per key (real time).
    Conflating(Conflating),
}

impl Outbox {
    /// Publishes directly (`conflate = false`) or through a conflating box and its thread.
    pub(super) fn new(publishers: Publishers, conflate: bool) -> Outbox {
        if conflate {
            let robot_count = publishers.obs.len();
            Outbox::Conflating(Conflating::start(publishers, robot_count))
        } else {
            Outbox::Direct(Box::new(publishers))
        }
    }

    /// Publishes `payload` on `topic`: now, or once the thread gets to it unless a newer one
    /// replaces it first.
    pub(super) fn put(&self, topic: Topic, payload: Vec<u8>) {
        match self {
            Outbox::Direct(publishers) => publishers.put(topic, payload),
            Outbox::Conflating(conflating) => conflating.put(topic, payload),
        }
    }

    /// Runs `job` (a control query's reply): now, or in its turn on the thread — there unless
    /// [`MAX_PENDING_REPLIES`] are already waiting, when it runs now after all.
    pub(super) fn reply(&self, job: Job) {
        match self {
            Outbox::Direct(_) => job(),
            Outbox::Conflating(conflating) => {
                if let Err(job) = conflating.reply(job) {
                    tracing::warn!(
                        "{MAX_PENDING_REPLIES} control replies wait for a slow or lost link; \
                         answering this one on the loop"
                    );
                    job();
                }
            }
        }
    }

    /// Payloads replaced before the thread sent them (`None` when publishing directly).
    pub(super) fn superseded(&self) -> Option<u64> {
        match self {
            Outbox::Direct(_) => None,
            Outbox::Conflating(conflating) => Some(conflating.lock().superseded),
        }
    }

    /// Sends what is pending (for at most `drain_timeout`) and undeclares the publishers. A
    /// thread still blocked on a dead link past the timeout is left behind: closing the
    /// session ends it, and what it held is lost, as it would be on the link.
    pub(super) fn close(self, drain_timeout: Duration) {
        match self {
            Outbox::Direct(publishers) => drop(publishers),
            Outbox::Conflating(conflating) => conflating.close(drain_timeout),
        }
    }
}

/// The box's state, behind one mutex.
struct State {
    /// Per slot ([`slot_of`]), the payload not sent yet and the order it was handed over in.
    pending: Vec<Option<(u64, Vec<u8>)>>,
    /// Replies not run yet, oldest first, with their hand-over order.
    replies: VecDeque<(u64, Job)>,
    /// The next hand-over's order.
    next_order: u64,
    /// Whether the thread is in a `put` (or a reply) right now.
    sending: bool,
    /// Set by [`Conflating::close`]: the thread leaves once the box is empty.
    closing: bool,
    /// Payloads replaced before they were sent.
    superseded: u64,
}

impl State {
    fn is_empty(&self) -> bool {
        self.replies.is_empty() && self.pending.iter().all(Option::is_none)
    }
}

struct Shared {
    state: Mutex<State>,
    /// Signalled when a payload is handed over or the box is closing.
    handed_over: Condvar,
    /// Signalled when the thread finishes a `put` or a reply.
    sent: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic in a put is Zenoh's bug; the counters stay meaningful.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// The box and its thread.
pub(super) struct Conflating {
    shared: Arc<Shared>,
    robot_count: usize,
    thread: JoinHandle<()>,
}

impl Conflating {
    fn start(sink: impl Sink, robot_count: usize) -> Conflating {
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                pending: vec![None; slot_count(robot_count)],
                replies: VecDeque::new(),
                next_order: 0,
                sending: false,
                closing: false,
                superseded: 0,
            }),
            handed_over: Condvar::new(),
            sent: Condvar::new(),
        });
        let thread_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("arena-outbox".into())
            .spawn(move || drain(&thread_shared, &sink, robot_count))
            .expect("cannot start the server's publishing thread");
        Conflating {
            shared,
            robot_count,
            thread,
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.shared.lock()
    }

    fn put(&self, topic: Topic, payload: Vec<u8>) {
        let mut state = self.lock();
        let order = state.next_order;
        state.next_order += 1;
        let slot = slot_of(topic, self.robot_count);
        if state.pending[slot].replace((order, payload)).is_some() {
            state.superseded += 1;
            // The first few and then every thousandth, so a long outage cannot flood the log.
            let superseded = state.superseded;
            if superseded <= 5 || superseded.is_multiple_of(1000) {
                tracing::warn!(
                    "publication on {topic:?} replaced before the link carried the previous one \
                     ({superseded} so far): a slow or lost link"
                );
            }
        }
        drop(state);
        self.shared.handed_over.notify_one();
    }

    /// Queues `job` behind what was handed over before it, or gives it back when
    /// [`MAX_PENDING_REPLIES`] wait already.
    fn reply(&self, job: Job) -> Result<(), Job> {
        let mut state = self.lock();
        if state.replies.len() >= MAX_PENDING_REPLIES {
            return Err(job);
        }
        let order = state.next_order;
        state.next_order += 1;
        state.replies.push_back((order, job));
        drop(state);
        self.shared.handed_over.notify_one();
        Ok(())
    }

    fn close(self, drain_timeout: Duration) {
        let deadline = Instant::now() + drain_timeout;
        let mut state = self.lock();
        state.closing = true;
        self.shared.handed_over.notify_one();
        // Bounded by `drain_timeout`.
        while state.sending || !state.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                tracing::warn!(
                    "the link did not carry the last publications or replies within {:.1} s; \
                     closing anyway",
                    drain_timeout.as_secs_f64()
                );
                return;
            }
            state = self
                .shared
                .sent
                .wait_timeout(state, left)
                .unwrap_or_else(|p| p.into_inner())
                .0;
        }
        drop(state);
        let _ = self.thread.join();
    }
}

/// The thread: sends the oldest pending payload or runs the oldest reply, one at a time,
/// until the box is closing and empty.
fn drain(shared: &Shared, sink: &impl Sink, robot_count: usize) {
    let mut state = shared.lock();
    loop {
        let oldest = (0..state.pending.len())
            .filter_map(|slot| {
                state.pending[slot]
                    .as_ref()
                    .map(|(order, _)| (*order, slot))
            })
            .min();
        let reply_first = match (state.replies.front(), oldest) {
            (Some((reply_order, _)), Some((order, _))) => *reply_order < order,
            (Some(_), None) => true,
            (None, _) => false,
        };
        if reply_first {
            let (_, job) = state.replies.pop_front().expect("a reply was just found");
            state.sending = true;
            drop(state);
            job();
        } else {
            let Some((_, slot)) = oldest else {
                if state.closing {
                    return;
                }
                state = shared
                    .handed_over
                    .wait(state)
                    .unwrap_or_else(|p| p.into_inner());
                continue;
            };
            let (_, payload) = state.pending[slot].take().expect("the slot was just found");
            state.sending = true;
            drop(state);
            sink.send(topic_of(slot, robot_count), payload);
        }
        state = shared.lock();
        state.sending = false;
        shared.sent.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use std::sync::mpsc;

    use super::*;

    /// What the thread sent, in order.
    type Sent = Arc<Mutex<Vec<(Topic, Vec<u8>)>>>;

    /// Records what the thread sends; each send first says it began, then waits for a go
    /// (one per send) — a link that carries nothing until the test lets it.
    struct Gate {
        began: mpsc::Sender<()>,
        go: Mutex<mpsc::Receiver<()>>,
        sent: Sent,
    }

    impl Sink for Gate {
        fn send(&self, topic: Topic, payload: Vec<u8>) {
            let _ = self.began.send(());
            // Bounded: the test sends a go for every send it waits for, or drops the sender.
            let _ = self.go.lock().unwrap().recv();
            self.sent.lock().unwrap().push((topic, payload));
        }
    }

    /// An outbox over a [`Gate`], and the test's ends of the gate.
    struct Gated {
        outbox: Conflating,
        /// One message per send begun.
        began: mpsc::Receiver<()>,
        /// One message lets one send finish.
        go: mpsc::Sender<()>,
        sent: Sent,
    }

    fn gated(robot_count: usize) -> Gated {
        let (began, began_rx) = mpsc::channel();
        let (go, go_rx) = mpsc::channel();
        let sent = Sent::default();
        let gate = Gate {
            began,
            go: Mutex::new(go_rx),
            sent: Arc::clone(&sent),
        };
        Gated {
            outbox: Conflating::start(gate, robot_count),
            began: began_rx,
            go,
            sent,
        }
    }

    const BOUND: Duration = Duration::from_secs(10);

    /// An outbox of `robot_count` robots whose thread is blocked sending robot 0's `first`
    /// payload; the go sender lets it on, one send per go.
    fn blocked_on(robot_count: usize, first: &[u8]) -> (Outbox, mpsc::Sender<()>, Sent) {
        let Gated {
            outbox,
            began,
            go,
            sent,
        } = gated(robot_count);
        let outbox = Outbox::Conflating(outbox);
        outbox.put(Topic::Obs(0), first.to_vec());
        began
            .recv_timeout(BOUND)
            .expect("the thread took the first payload");
        (outbox, go, sent)
    }

    #[test]
    fn a_blocked_link_keeps_only_the_newest_payload_of_each_key_in_hand_over_order() {
        let (outbox, go, sent) = blocked_on(2, b"tick 0, robot 0");
        // The link is blocked in that send; the loop goes on handing over.
        outbox.put(Topic::Obs(0), b"tick 1, robot 0".to_vec());
        outbox.put(Topic::Obs(1), b"tick 1, robot 1".to_vec());
        outbox.put(Topic::Status, b"running".to_vec());
        outbox.put(Topic::Obs(0), b"tick 2, robot 0".to_vec());
        outbox.put(Topic::Status, b"completed".to_vec());
        assert_eq!(
            outbox.superseded(),
            Some(2),
            "tick 1 of robot 0 and `running`"
        );
        for _ in 0..4 {
            go.send(()).unwrap();
        }
        outbox.close(BOUND);
        let sent = sent.lock().unwrap().clone();
        let expected: Vec<(Topic, Vec<u8>)> = vec![
            (Topic::Obs(0), b"tick 0, robot 0".to_vec()),
            (Topic::Obs(1), b"tick 1, robot 1".to_vec()),
            (Topic::Obs(0), b"tick 2, robot 0".to_vec()),
            (Topic::Status, b"completed".to_vec()),
        ];
        assert_eq!(sent, expected);
    }

    #[test]
    fn nothing_is_superseded_when_the_link_keeps_up() {
        let Gated {
            outbox,
            began,
            go,
            sent,
        } = gated(1);
        for tick in 0..50u8 {
            outbox.put(Topic::Obs(0), vec![tick]);
            began
                .recv_timeout(BOUND)
                .expect("the thread took the payload");
            go.send(()).unwrap();
        }
        outbox.close(BOUND);
        assert_eq!(sent.lock().unwrap().len(), 50);
    }

    #[test]
    fn closing_gives_up_on_a_link_that_never_carries_anything() {
        let (outbox, _go, sent) = blocked_on(1, b"stuck");
        outbox.put(Topic::Status, b"completed".to_vec());
        let started = Instant::now();
        outbox.close(Duration::from_millis(200));
        let waited = started.elapsed();
        assert!(waited >= Duration::from_millis(200), "{waited:?}");
        assert!(waited < BOUND, "{waited:?}");
        assert!(sent.lock().unwrap().is_empty());
    }

    /// A reply job that records, in `sent`, that it ran and on which thread.
    fn recording_reply(sent: &Sent, what: &'static str) -> Job {
        let sent = Arc::clone(sent);
        Box::new(move || {
            let thread = std::thread::current().name().unwrap_or("?").to_string();
            sent.lock()
                .unwrap()
                .push((Topic::Status, format!("{what} on {thread}").into_bytes()));
        })
    }

    #[test]
    fn a_reply_waits_its_turn_on_the_thread_and_is_never_replaced() {
        let (outbox, go, sent) = blocked_on(1, b"tick 0");
        // The link is blocked; the loop answers a query and goes on publishing.
        outbox.put(Topic::Obs(0), b"tick 1".to_vec());
        outbox.reply(recording_reply(&sent, "info reply"));
        outbox.reply(recording_reply(&sent, "stop reply"));
        outbox.put(Topic::Obs(0), b"tick 2".to_vec());
        assert!(
            sent.lock().unwrap().is_empty(),
            "the replies wait for the link, not run on the loop's thread"
        );
        assert_eq!(outbox.superseded(), Some(1), "tick 1, not the replies");
        for _ in 0..2 {
            go.send(()).unwrap();
        }
        outbox.close(BOUND);
        let sent = sent.lock().unwrap().clone();
        let expected: Vec<(Topic, Vec<u8>)> = vec![
            (Topic::Obs(0), b"tick 0".to_vec()),
            (Topic::Status, b"info reply on arena-outbox".to_vec()),
            (Topic::Status, b"stop reply on arena-outbox".to_vec()),
            (Topic::Obs(0), b"tick 2".to_vec()),
        ];
        assert_eq!(sent, expected);
    }

    #[test]
    fn past_the_bound_the_loop_answers_a_reply_itself() {
        let (outbox, go, sent) = blocked_on(1, b"stuck");
        for _ in 0..MAX_PENDING_REPLIES {
            outbox.reply(recording_reply(&sent, "queued"));
        }
        assert!(sent.lock().unwrap().is_empty());
        let loop_thread = std::thread::current().name().unwrap_or("?").to_string();
        outbox.reply(recording_reply(&sent, "one too many"));
        assert_eq!(
            sent.lock().unwrap().clone(),
            vec![(
                Topic::Status,
                format!("one too many on {loop_thread}").into_bytes()
            )],
            "ran at once, on the caller's thread"
        );
        go.send(()).unwrap();
        outbox.close(BOUND);
        let sent = sent.lock().unwrap().clone();
        assert_eq!(sent.len(), 2 + MAX_PENDING_REPLIES);
        assert!(sent[2..]
            .iter()
            .all(|(_, what)| what.as_slice() == b"queued on arena-outbox"));
    }

    #[test]
    fn a_closing_box_still_runs_its_replies() {
        let Gated {
            outbox,
            began: _began,
            go: _go,
            sent,
        } = gated(1);
        let outbox = Outbox::Conflating(outbox);
        outbox.reply(recording_reply(&sent, "last reply"));
        outbox.close(BOUND);
        assert_eq!(
            sent.lock().unwrap().clone(),
            vec![(Topic::Status, b"last reply on arena-outbox".to_vec())]
        );
    }

    #[test]
    fn every_topic_has_its_own_slot() {
        for robot_count in [1, 2, 5] {
            let mut topics = Vec::new();
            for k in 0..robot_count {
                topics.push(Topic::Obs(k));
                topics.push(Topic::TruthObs(k));
            }
            topics.push(Topic::Truth);
            topics.push(Topic::Status);
            topics.extend(arena_ros2::Ros2Topic::all(robot_count).map(Topic::Ros2));
            let mut slots: Vec<usize> = topics.iter().map(|&t| slot_of(t, robot_count)).collect();
            for (&topic, &slot) in topics.iter().zip(&slots) {
                assert_eq!(topic_of(slot, robot_count), topic);
            }
            slots.sort_unstable();
            assert_eq!(slots, (0..slot_count(robot_count)).collect::<Vec<_>>());
        }
    }
}
