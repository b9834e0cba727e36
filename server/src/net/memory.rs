//! Tests only: an in-memory [`Link`] with scripted agents, on a [`ManualClock`] — the loop's
//! unit tests serve ticks through it without a Zenoh session, a thread or real waiting.
//!
//! Each agent answers the first observation of each tick once, after a delay of its script's
//! (manual time), with its script's command stamped like the observation; the link delivers the
//! answers in the order they fall due. Waiting moves the manual clock: to the next answer when
//! one falls due within the timeout, else by the whole timeout. Publishing the first observation
//! of a tick given to [`MemoryLink::stall`] moves it too (a tick whose work overruns); control
//! queries arrive when [`MemoryLink::query`] says. Every publication, command delivered and
//! control answer is logged with its manual time.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys::ControlOp;
use arena_protocol::msg::{Header, Observation, Twist, TwistStamped};
use arena_sim::Command;
use arena_transport::ConnectArgs;

use super::clock::ManualClock;
use super::link::{ControlQuery, Event, Link, Reply, Topic};
use super::serve::{ServeOptions, Server};
use crate::config::ServerConfig;

/// What robot `robot`'s agent answers to the observation of `tick`: after how long, with which
/// command; `None`: it never answers it.
pub(super) type Script = Box<dyn Fn(usize, u64) -> Option<(Duration, Command)> + Send>;

/// One thing that went through the link, at its manual time (since the clock's origin).
#[derive(Clone, Debug)]
pub(super) enum Entry {
    /// A publication.
    Put {
        at: Duration,
        topic: Topic,
        payload: Vec<u8>,
    },
    /// A command handed to the loop: robot, and the tick whose observation it answers.
    Cmd {
        at: Duration,
        robot: usize,
        tick: u64,
    },
    /// A control query answered.
    Answer { at: Duration, reply: Reply },
}

/// The link's log, shared with the test.
pub(super) type Log = Arc<Mutex<Vec<Entry>>>;

/// The in-memory link: scripted agents, a manual clock, a log.
pub(super) struct MemoryLink {
    time: ManualClock,
    script: Script,
    /// Per robot, the last tick its agent answered.
    answered: Vec<Option<u64>>,
    /// Events not delivered yet: when they fall due, the event, and for a command the tick it
    /// answers. Delivered by due time, then in the order they were scheduled.
    due: Vec<(Duration, Event, Option<u64>)>,
    /// Ticks whose first observation to robot 0 takes that much manual time to publish.
    stall: Vec<(u64, Duration)>,
    /// Robots driven from the ROS 2 graph, with the tick period their agent reads stamps in:
    /// their agent answers `/robot_<k>/odom` with a `Twist` instead of the observation.
    ros2_agents: Vec<(usize, f64)>,
    log: Log,
}

impl MemoryLink {
    /// A link of `robot_count` robots answering by `script`, on `time`.
    pub(super) fn new(robot_count: usize, time: &ManualClock, script: Script) -> MemoryLink {
        MemoryLink {
            time: time.clone(),
            script,
            answered: vec![None; robot_count],
            due: Vec::new(),
            stall: Vec::new(),
            ros2_agents: Vec::new(),
            log: Log::default(),
        }
    }

    /// Publishing tick `tick`'s first observation to robot 0 takes `work` (manual time).
    pub(super) fn stall(mut self, tick: u64, work: Duration) -> MemoryLink {
        self.stall.push((tick, work));
        self
    }

    /// Robot `robot` is driven from the ROS 2 graph: its agent's publisher appears at `at`, and
    /// it answers each `/robot_<robot>/odom` (stamps in ticks of `period_secs`) with its
    /// script's command as a `Twist`, never the Arena observation.
    pub(super) fn ros2_agent(mut self, robot: usize, at: Duration, period_secs: f64) -> MemoryLink {
        self.ros2_agents.push((robot, period_secs));
        self.schedule(at, Event::Ros2Agent { robot, alive: true }, None);
        self
    }

    /// A sample of `payload` on robot `robot`'s ROS 2 `cmd_vel` (as a `Twist`) arrives at `at`.
    pub(super) fn ros2_sample(
        mut self,
        robot: usize,
        at: Duration,
        payload: Vec<u8>,
    ) -> MemoryLink {
        let ty = arena_ros2::CommandType::Twist;
        self.schedule(at, Event::Ros2Cmd { robot, ty, payload }, None);
        self
    }

    /// A ROS 2 agent sees `/robot_<robot>/odom`: it answers its tick once.
    fn observe_odom(&mut self, robot: usize, period_secs: f64, payload: &[u8]) {
        let odom = arena_protocol::msg::Odometry::decode(payload).expect("valid odometry");
        let tick = (odom.header.stamp.as_secs_f64() / period_secs).round() as u64;
        if self.answered[robot].is_some_and(|t| t >= tick) {
            return;
        }
        self.answered[robot] = Some(tick);
        if let Some((delay, command)) = (self.script)(robot, tick) {
            let twist = Twist::planar(command.linear_mps, command.angular_radps);
            let at = self.time.elapsed() + delay;
            let event = Event::Ros2Cmd {
                robot,
                ty: arena_ros2::CommandType::Twist,
                payload: twist.encode(),
            };
            self.schedule(at, event, Some(tick));
        }
    }

    /// The log, to read once the run is over.
    pub(super) fn log(&self) -> Log {
        Arc::clone(&self.log)
    }

    fn record(&self, entry: Entry) {
        self.log.lock().unwrap().push(entry);
    }

    /// An agent sees an observation: the first of its tick gets its script's answer.
    fn observe(&mut self, robot: usize, payload: &[u8]) {
        if self.ros2_agents.iter().any(|&(r, _)| r == robot) {
            return;
        }
        let obs = Observation::decode(payload).expect("the server publishes valid observations");
        if self.answered[robot].is_some_and(|t| t >= obs.tick) {
            return;
        }
        self.answered[robot] = Some(obs.tick);
        if let Some((delay, command)) = (self.script)(robot, obs.tick) {
            let payload = command_bytes(&obs, robot, command);
            let at = self.time.elapsed() + delay;
            self.schedule(at, Event::Cmd { robot, payload }, Some(obs.tick));
        }
    }

    fn schedule(&mut self, at: Duration, event: Event, tick: Option<u64>) {
        let index = self.due.partition_point(|(t, _, _)| *t <= at);
        self.due.insert(index, (at, event, tick));
    }

    /// A query on `control/<op>` carrying `payload` arrives at `at` (manual time); its answer
    /// is logged.
    pub(super) fn query(mut self, at: Duration, op: ControlOp, payload: &[u8]) -> MemoryLink {
        let query = ControlQuery::new(payload.to_vec(), |_| {});
        self.schedule(at, Event::Control(op, query), None);
        self
    }
}

/// The bytes an agent sends for `command`, answering `obs`.
fn command_bytes(obs: &Observation, robot: usize, command: Command) -> Vec<u8> {
    TwistStamped {
        header: Header {
            stamp: obs.header.stamp,
            frame_id: format!("robot_{robot}"),
        },
        twist: Twist::planar(command.linear_mps, command.angular_radps),
    }
    .encode()
}

impl Link for MemoryLink {
    fn put(&mut self, topic: Topic, payload: Vec<u8>) {
        let at = self.time.elapsed();
        let mut work = Duration::ZERO;
        if let Topic::Ros2(arena_ros2::Ros2Topic::Odom(robot)) = topic {
            if let Some(&(_, period)) = self.ros2_agents.iter().find(|(r, _)| *r == robot) {
                self.observe_odom(robot, period, &payload);
            }
        }
        if let Topic::Obs(robot) = topic {
            self.observe(robot, &payload);
            if robot == 0 {
                let tick = Observation::decode(&payload).expect("valid").tick;
                if let Some(i) = self.stall.iter().position(|(t, _)| *t == tick) {
                    work = self.stall.remove(i).1;
                }
            }
        }
        self.record(Entry::Put { at, topic, payload });
        self.time.advance(work);
    }

    fn next_event(&mut self, timeout: Duration) -> Option<Event> {
        let now = self.time.elapsed();
        match self.due.first() {
            Some((at, _, _)) if *at <= now + timeout => {
                let (at, event, tick) = self.due.remove(0);
                self.time.advance(at.saturating_sub(now));
                if let (Event::Cmd { robot, .. } | Event::Ros2Cmd { robot, .. }, Some(tick)) =
                    (&event, tick)
                {
                    self.record(Entry::Cmd {
                        at: self.time.elapsed(),
                        robot: *robot,
                        tick,
                    });
                }
                Some(event)
            }
            _ => {
                self.time.advance(timeout);
                None
            }
        }
    }

    fn answer(&mut self, query: ControlQuery, reply: Reply) {
        self.record(Entry::Answer {
            at: self.time.elapsed(),
            reply: reply.clone(),
        });
        query.answer(reply);
    }

    fn superseded(&self) -> Option<u64> {
        None
    }

    fn close(self: Box<Self>) {}
}

/// A server of `config` recording into `dir`, on `link` and `time`: what [`super::listen`]
/// builds, without Zenoh.
pub(super) fn server(
    config: ServerConfig,
    dir: &Path,
    link: MemoryLink,
    time: &ManualClock,
) -> Server {
    server_with(config, dir, link, time, None)
}

/// [`server`] with `--ros2` as `ros2` says.
pub(super) fn server_with(
    config: ServerConfig,
    dir: &Path,
    link: MemoryLink,
    time: &ManualClock,
    ros2: Option<arena_ros2::Ros2Config>,
) -> Server {
    let opts = ServeOptions {
        config,
        connect: ConnectArgs {
            prefix: arena_protocol::keys::DEFAULT_PREFIX.to_string(),
            ..ConnectArgs::default()
        },
        out_dir: dir.join("run"),
        progress: Arc::new(AtomicU64::new(0)),
        cancel: Arc::new(AtomicBool::new(false)),
        ros2,
        foxglove: None,
    };
    Server::new(opts, Box::new(time.clone()), |_| Ok(Box::new(link))).expect("a valid test run")
}

/// The observations in `log`, in publication order: manual time, robot, observation.
pub(super) fn observations(log: &[Entry]) -> Vec<(Duration, usize, Observation)> {
    log.iter()
        .filter_map(|e| match e {
            Entry::Put {
                at,
                topic: Topic::Obs(robot),
                payload,
            } => Some((*at, *robot, Observation::decode(payload).expect("valid"))),
            _ => None,
        })
        .collect()
}

/// The status messages in `log`: manual time and the message.
pub(super) fn statuses(log: &[Entry]) -> Vec<(Duration, serde_json::Value)> {
    log.iter()
        .filter_map(|e| match e {
            Entry::Put {
                at,
                topic: Topic::Status,
                payload,
            } => Some((
                *at,
                serde_json::from_slice(payload).expect("status is JSON"),
            )),
            _ => None,
        })
        .collect()
}

/// A command that differs by robot and tick, within the robots' limits.
pub(super) fn scripted_command(robot: usize, tick: u64) -> Command {
    Command {
        linear_mps: 0.02 * (tick % 10) as f64 + 0.01 * robot as f64,
        angular_radps: 0.25 * (tick % 7) as f64 - 0.5 * robot as f64,
    }
}

/// A two-robot lockstep run of `ticks` ticks, seed 7, otherwise the defaults.
pub(super) fn config(ticks: u64) -> ServerConfig {
    let mut config = ServerConfig::default();
    config.sim.seed = 7;
    config.sim.robot_count = 2;
    config.run.ticks = ticks;
    config
}
