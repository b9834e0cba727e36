//! One run: [`serve`] builds the world, the records and the link, runs the loop of the configured
//! clock, and writes the final summary however the run ended. [`Server`] is the state the loop
//! owns; its methods are spread over the sibling modules by concern. It is built on a [`Link`]
//! and a [`TimeSource`] it is given ([`Server::new`]): [`listen`] gives it the Zenoh link and the
//! system clock, the unit tests an in-memory link and a manual clock.

use arena_protocol::control::RunState;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use arena_protocol::msg::Observation;
use arena_protocol::telemetry::Telemetry;
use arena_ros2::Ros2Config;
use arena_sim::{Command, World};
use arena_transport::ConnectArgs;

use super::clock::{SystemClock, TickClock, TimeSource};
use super::link::{Event, Link};
use super::profile::{Profile, TickBreakdown};
use super::ros2::Ros2Mirror;
use super::truth::Watch;
use super::zenoh_link::ZenohLink;
use crate::config::{ClockMode, ServerConfig};
use crate::records::{Records, RunSummary};
use arena_bag::write::McapRecorder;
use arena_records::RunStatus;
use arena_step::Episodes;

/// What a caller of [`serve`] gives it.
pub struct ServeOptions {
    /// The resolved configuration.
    pub config: ServerConfig,
    /// Zenoh connection flags.
    pub connect: ConnectArgs,
    /// Run directory to create.
    pub out_dir: PathBuf,
    /// Updated with the number of completed ticks, for progress bars.
    pub progress: Arc<AtomicU64>,
    /// Set by the caller to end the run early (Ctrl-C, a dead agent): records are kept.
    pub cancel: Arc<AtomicBool>,
    /// Also be a node on the ROS 2 graph (`--ros2`); `None`: nothing is published there.
    pub ros2: Option<Ros2Config>,
    /// Also serve the mirror's topics to Foxglove on this address (`--foxglove`).
    pub foxglove: Option<std::net::SocketAddr>,
}

/// How a run ended.
#[derive(Debug)]
pub struct Outcome {
    /// The final summary, as written to `summary.json`.
    pub summary: RunSummary,
    /// The run directory.
    pub dir: PathBuf,
    /// Where the lockstep ticks' time went ([`Listening::profile_ticks`]; `None` without).
    pub breakdown: Option<TickBreakdown>,
}

/// Where the loop reads the time: [`SystemClock`], or a manual clock in tests.
pub(super) type Time = Box<dyn TimeSource + Send>;

/// The running state of one run.
pub(super) struct Server {
    pub(super) config: ServerConfig,
    pub(super) world: World,
    pub(super) records: Records,
    /// The writer of `run.mcap` (`run.mcap = false`: none).
    pub(super) mcap: Option<McapRecorder>,
    /// The ROS 2 mirror (`--ros2`: none without).
    pub(super) ros2: Option<Ros2Mirror>,
    /// Where publications go and events come from ([`ZenohLink`] outside the unit tests).
    pub(super) link: Box<dyn Link>,
    /// When real-time ticks are due (lockstep: never late), and the time every other wait and
    /// measurement of the loop reads ([`TickClock::now`]).
    pub(super) clock: TickClock<Time>,
    pub(super) prefix: String,
    pub(super) attached: Vec<bool>,
    /// Encoded observations of the current tick, kept for re-sending to a (re)joining agent.
    pub(super) obs_bytes: Vec<Vec<u8>>,
    /// The current tick's observations, indexed by robot (for `run.mcap` and the ROS 2
    /// mirror), written over the buffers of two ticks before ([`Server::advance`]).
    pub(super) observations: Vec<Observation>,
    /// The observations of the tick being recorded (the previous one, once the current one is
    /// published).
    pub(super) recorded_observations: Vec<Observation>,
    pub(super) commands: Vec<Option<Command>>,
    /// Whether each robot's command for the previous tick was accepted: a command stamped with
    /// that tick arriving now is then a late repeat (an answer to a re-sent observation), counted
    /// as a duplicate, not as a wrong stamp.
    pub(super) answered_previous: Vec<bool>,
    /// The lockstep tick's commands, one per robot (a buffer reused every tick).
    pub(super) tick_commands: Vec<Command>,
    /// The bytes of each robot's valid command for the current tick, as received, kept for
    /// `run.mcap` (always `None` without it).
    pub(super) command_bytes: Vec<Option<Vec<u8>>>,
    /// The command bytes of the tick being recorded.
    pub(super) recorded_commands: Vec<Option<Vec<u8>>>,
    /// Buffers of recorded commands, for the next ones received.
    pub(super) spare_command_bytes: Vec<Vec<u8>>,
    /// Telemetry of the current tick per robot, with its self-identification score.
    pub(super) telemetry: Vec<Option<(Telemetry, Option<bool>)>>,
    /// The telemetry of the tick being recorded.
    pub(super) recorded_telemetry: Vec<Option<(Telemetry, Option<bool>)>>,
    /// Each robot's ground truth at the tick being recorded (before its step).
    pub(super) before: Vec<arena_sim::RobotTruth>,
    /// The server's reward of each robot's command at the tick being recorded.
    pub(super) truth_rewards: Vec<f64>,
    /// What watchers are sent, and when.
    pub(super) watch: Watch,
    /// The current episode, the time limit and any reset asked for.
    pub(super) episodes: Episodes,
    pub(super) paused: bool,
    pub(super) stop_requested: bool,
    /// When the server was built, on [`Server::clock`].
    pub(super) started: Instant,
    pub(super) last_status: Instant,
    pub(super) ticks_at_last_status: u64,
    pub(super) ticks_per_sec: f64,
    pub(super) opts_progress: Arc<AtomicU64>,
    pub(super) cancel: Arc<AtomicBool>,
    /// Where each lockstep tick's time goes (off unless [`Listening::profile_ticks`]).
    pub(super) profile: Profile,
}

/// Runs one experiment: creates the records, serves ticks until the configured count, a stop
/// request or a fatal error, and returns the final summary. A fatal error (an agent that never
/// comes back) still writes `summary.json` with `status = "failed"` before it is returned.
/// [`listen`] then [`Listening::run`].
pub fn serve(opts: ServeOptions) -> Result<Outcome> {
    listen(opts)?.run()
}

/// A server whose session is open and listening, with every entity declared (agents may
/// attach from now on), and whose first tick is not served yet.
pub struct Listening {
    /// A handle on the link's session, for [`Listening::endpoint`]; the link owns and closes it
    /// (declared first, so dropped first: an unrun `Listening` closes the session with the link).
    session: zenoh::Session,
    server: Server,
    out_dir: PathBuf,
}

/// Creates the records and opens the server's session: after it returns, the listen
/// endpoints are bound (a port 0 has become a real port, see [`Listening::endpoint`]).
pub fn listen(opts: ServeOptions) -> Result<Listening> {
    let out_dir = opts.out_dir.clone();
    let mut session = None;
    let server = Server::new(opts, Box::new(SystemClock), |opts| {
        let link = ZenohLink::open(
            &opts.config,
            &opts.connect,
            opts.ros2.as_ref(),
            opts.foxglove,
        )?;
        session = Some(link.session.clone());
        Ok(Box::new(link))
    })?;
    let session = session.expect("Server::new opens the link or fails");
    let locators = arena_transport::listening_locators(&session);
    if !locators.is_empty() {
        tracing::info!("listening on {}", locators.join(", "));
    }
    Ok(Listening {
        session,
        server,
        out_dir,
    })
}

impl Listening {
    /// The endpoint that the listen endpoint `requested` became: itself when it names a port,
    /// else the one Zenoh bound (`tcp/127.0.0.1:0` → `tcp/127.0.0.1:41234`).
    pub fn endpoint(&self, requested: &str) -> Result<String> {
        arena_transport::bound_endpoint(&self.session, requested)
    }

    /// Times each phase of every lockstep tick (the lockstep bench's breakdown, in
    /// [`Outcome::breakdown`]): a clock read per phase and tick, nothing else changes.
    pub fn profile_ticks(&mut self) {
        self.server.profile.enable(self.server.config.run.ticks);
    }

    /// Serves the run to its end (see [`serve`]).
    pub fn run(self) -> Result<Outcome> {
        let Listening {
            session,
            server,
            out_dir,
        } = self;
        drop(session);
        tracing::info!(
            "serving {} robots, {} ticks, {} clock, records in {}",
            server.robot_count(),
            server.config.run.ticks,
            server.config.run.clock.as_str(),
            out_dir.display()
        );
        server.run()
    }
}

impl Server {
    /// Validates the configuration, builds the world, the clock on `time` and the records in
    /// `opts.out_dir`, then opens the link with `open_link` — last, so that a bad configuration
    /// or records directory fails before any session is opened. Apart from its prefix,
    /// `opts.connect` is only for `open_link`.
    pub(super) fn new(
        opts: ServeOptions,
        time: Time,
        open_link: impl FnOnce(&ServeOptions) -> Result<Box<dyn Link>>,
    ) -> Result<Server> {
        opts.config.validate()?;
        let world = World::new(opts.config.sim.clone()).context("cannot build the world")?;
        let clock = TickClock::for_run(&opts.config.run, time)?;
        // The link first: an endpoint that cannot be bound (all interfaces, a port in use, a
        // bad Zenoh configuration) is refused before any record is written.
        let link = open_link(&opts)?;
        let records = Records::create(&opts.out_dir, &opts.config)?;
        let mcap = if opts.config.run.mcap {
            Some(McapRecorder::create(&opts.out_dir, &opts.config.sim)?)
        } else {
            None
        };
        let robot_count = opts.config.sim.robot_count;
        if let Some(ros2) = &opts.ros2 {
            if let Some(&k) = ros2.agents.iter().find(|&&k| k >= robot_count) {
                anyhow::bail!("--ros2-agent {k}: there is no robot {k} ({robot_count} robots)");
            }
        }
        // Foxglove shows the mirror's messages: with --foxglove alone, no robot is driven.
        let mirrored = opts.ros2.clone().or_else(|| {
            opts.foxglove.map(|_| Ros2Config {
                domain_id: 0,
                agents: Vec::new(),
            })
        });
        let ros2 = mirrored.as_ref().map(|c| Ros2Mirror::new(c, robot_count));
        let truth_rate_hz = opts.config.run.truth_rate_hz;
        let episodes = Episodes::new(
            opts.config.sim.seed,
            opts.config.run.episode_ticks,
            opts.config.run.ticks,
        );
        let now = clock.now();
        Ok(Server {
            prefix: opts.connect.prefix.clone(),
            config: opts.config,
            world,
            records,
            mcap,
            ros2,
            link,
            clock,
            attached: vec![false; robot_count],
            obs_bytes: vec![Vec::new(); robot_count],
            observations: vec![Observation::default(); robot_count],
            recorded_observations: vec![Observation::default(); robot_count],
            commands: vec![None; robot_count],
            answered_previous: vec![false; robot_count],
            tick_commands: Vec::with_capacity(robot_count),
            command_bytes: vec![None; robot_count],
            recorded_commands: vec![None; robot_count],
            spare_command_bytes: Vec::with_capacity(2 * robot_count),
            telemetry: vec![None; robot_count],
            recorded_telemetry: vec![None; robot_count],
            before: Vec::with_capacity(robot_count),
            truth_rewards: Vec::with_capacity(robot_count),
            watch: Watch::new(robot_count, truth_rate_hz),
            episodes,
            paused: false,
            stop_requested: false,
            started: now,
            last_status: now,
            ticks_at_last_status: 0,
            ticks_per_sec: 0.0,
            opts_progress: opts.progress,
            cancel: opts.cancel,
            profile: Profile::default(),
        })
    }

    /// Runs the loop of the configured clock to its end, then records the final episode row,
    /// finishes the records (`run.mcap` first), publishes the final status and closes the link.
    pub(super) fn run(mut self) -> Result<Outcome> {
        let result = match self.config.run.clock {
            ClockMode::Lockstep => self.run_lockstep(),
            ClockMode::Realtime => self.run_realtime(),
        };
        let wall_secs = self.elapsed_secs();
        let (status, error) = match &result {
            Ok(()) if self.stop_requested => (RunStatus::Stopped, None),
            Ok(()) => (RunStatus::Completed, None),
            Err(e) => (RunStatus::Failed, Some(format!("{e:#}"))),
        };
        // run.mcap first: a summary.json that says the run ended means run.mcap is complete.
        let mcap = self.mcap.take().map(McapRecorder::finish).transpose();
        if let Some(row) = self
            .episodes
            .final_row(self.records.summary.ticks_completed)
        {
            if self.episodes.fixed_length() || row.episode > 0 {
                self.records.record_episode(&row)?;
            }
        }
        self.records.summary.superseded_publications = self.link.superseded();
        self.records.finish(status, error, wall_secs)?;
        mcap?;
        self.publish_status(match status {
            RunStatus::Completed => RunState::Completed,
            RunStatus::Stopped => RunState::Stopped,
            RunStatus::Failed => RunState::Failed,
            RunStatus::Running => RunState::Running,
        });
        let summary = self.records.summary.clone();
        let dir = self.records.dir().to_path_buf();
        let breakdown = self.profile.breakdown();
        let Server { link, .. } = self;
        link.close();
        result.map(|()| Outcome {
            summary,
            dir,
            breakdown,
        })
    }

    /// Seconds since the server was built, on its clock.
    pub(super) fn elapsed_secs(&self) -> f64 {
        self.clock
            .now()
            .saturating_duration_since(self.started)
            .as_secs_f64()
    }

    pub(super) fn robot_count(&self) -> usize {
        self.attached.len()
    }

    /// Whether the run is over: every tick served, a stop asked for, or the caller cancelled.
    pub(super) fn done(&self) -> bool {
        self.world.tick() >= self.config.run.ticks
            || self.stop_requested
            || self.cancel.load(Ordering::Relaxed)
    }

    /// Whether `run.status_period_secs` have passed since the last status, on the clock.
    pub(super) fn status_due(&self) -> bool {
        let since = self.clock.now().saturating_duration_since(self.last_status);
        since.as_secs_f64() >= self.config.run.status_period_secs
    }

    /// Robots without a command for the current tick.
    pub(super) fn missing(&self) -> Vec<usize> {
        (0..self.robot_count())
            .filter(|&r| self.commands[r].is_none())
            .collect()
    }

    /// Robots whose agent's liveliness token is present.
    pub(super) fn attached_list(&self) -> Vec<usize> {
        (0..self.robot_count())
            .filter(|&r| self.attached[r])
            .collect()
    }

    /// Waits up to `timeout` for one event and handles it.
    pub(super) fn next_event(&mut self, timeout: Duration) {
        let Some(event) = self.link.next_event(timeout) else {
            return;
        };
        match event {
            Event::Cmd { robot, payload } => self.on_command(robot, &payload),
            Event::Telemetry { robot, payload } => self.on_telemetry(robot, &payload),
            Event::UnknownRobot => self.records.summary.rejected_unknown_robot += 1,
            Event::Token { robot, alive } => self.on_token(robot, alive),
            Event::Control(op, query) => self.on_control(op, query),
            Event::Ros2Cmd { robot, ty, payload } => self.on_ros2_command(robot, ty, &payload),
            Event::Ros2Agent { robot, alive } => self.on_ros2_agent(robot, alive),
        }
    }
}
