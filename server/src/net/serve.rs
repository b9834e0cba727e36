//! One run: [`serve`] builds the world, the records and the link, runs the loop of the configured
//! clock, and writes the final summary however the run ended. [`Server`] is the state the loop
//! owns; its methods are spread over the sibling modules by concern.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use arena_protocol::msg::Observation;
use arena_protocol::telemetry::Telemetry;
use arena_sim::{Command, World};
use arena_transport::ConnectArgs;

use super::clock::{SystemClock, TickClock};
use super::episodes::Episodes;
use super::link::{Event, Link};
use super::truth::Watch;
use crate::config::{ClockMode, ServerConfig};
use crate::records::{Records, RunSummary};
use arena_bag::write::McapRecorder;
use arena_records::RunStatus;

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
}

/// How a run ended.
#[derive(Debug)]
pub struct Outcome {
    /// The final summary, as written to `summary.json`.
    pub summary: RunSummary,
    /// The run directory.
    pub dir: PathBuf,
}

/// The running state of one run.
pub(super) struct Server {
    pub(super) config: ServerConfig,
    pub(super) world: World,
    pub(super) records: Records,
    /// The writer of `run.mcap` (`run.mcap = false`: none).
    pub(super) mcap: Option<McapRecorder>,
    pub(super) link: Link,
    /// When real-time ticks are due (lockstep: never consulted, never late).
    pub(super) clock: TickClock<SystemClock>,
    pub(super) prefix: String,
    pub(super) attached: Vec<bool>,
    /// Encoded observations of the current tick, kept for re-sending to a (re)joining agent.
    pub(super) obs_bytes: Vec<Vec<u8>>,
    /// The current tick's observations, kept for `run.mcap` (empty without it).
    pub(super) observations: Vec<Observation>,
    pub(super) commands: Vec<Option<Command>>,
    /// The bytes of each robot's valid command for the current tick, as received, kept for
    /// `run.mcap` (always `None` without it).
    pub(super) command_bytes: Vec<Option<Vec<u8>>>,
    /// Telemetry of the current tick per robot, with its self-identification score.
    pub(super) telemetry: Vec<Option<(Telemetry, Option<bool>)>>,
    /// What watchers are sent, and when.
    pub(super) watch: Watch,
    /// The current episode, the time limit and any reset asked for.
    pub(super) episodes: Episodes,
    pub(super) paused: bool,
    pub(super) stop_requested: bool,
    pub(super) started: Instant,
    pub(super) last_status: Instant,
    pub(super) ticks_at_last_status: u64,
    pub(super) ticks_per_sec: f64,
    pub(super) opts_progress: Arc<AtomicU64>,
    pub(super) cancel: Arc<AtomicBool>,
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
    server: Server,
    out_dir: PathBuf,
}

/// Creates the records and opens the server's session: after it returns, the listen
/// endpoints are bound (a port 0 has become a real port, see [`Listening::endpoint`]).
pub fn listen(opts: ServeOptions) -> Result<Listening> {
    opts.config.validate()?;
    let world = World::new(opts.config.sim.clone()).context("cannot build the world")?;
    let clock = TickClock::for_run(&opts.config.run, SystemClock)?;
    let records = Records::create(&opts.out_dir, &opts.config)?;
    let mcap = if opts.config.run.mcap {
        Some(McapRecorder::create(&opts.out_dir, &opts.config.sim)?)
    } else {
        None
    };
    let link = Link::open(&opts.config, &opts.connect)?;
    let robot_count = opts.config.sim.robot_count;
    let truth_rate_hz = opts.config.run.truth_rate_hz;
    let episodes = Episodes::new(
        opts.config.sim.seed,
        opts.config.run.episode_ticks,
        opts.config.run.ticks,
    );
    let now = Instant::now();
    let listening = Listening {
        server: Server {
            prefix: opts.connect.prefix.clone(),
            config: opts.config,
            world,
            records,
            mcap,
            link,
            clock,
            attached: vec![false; robot_count],
            obs_bytes: vec![Vec::new(); robot_count],
            observations: Vec::with_capacity(robot_count),
            commands: vec![None; robot_count],
            command_bytes: vec![None; robot_count],
            telemetry: vec![None; robot_count],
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
        },
        out_dir: opts.out_dir,
    };
    let locators = arena_transport::listening_locators(&listening.server.link.session);
    if !locators.is_empty() {
        tracing::info!("listening on {}", locators.join(", "));
    }
    Ok(listening)
}

impl Listening {
    /// The endpoint that the listen endpoint `requested` became: itself when it names a port,
    /// else the one Zenoh bound (`tcp/127.0.0.1:0` → `tcp/127.0.0.1:41234`).
    pub fn endpoint(&self, requested: &str) -> Result<String> {
        arena_transport::bound_endpoint(&self.server.link.session, requested)
    }

    /// Serves the run to its end (see [`serve`]).
    pub fn run(self) -> Result<Outcome> {
        let Listening {
            mut server,
            out_dir,
        } = self;
        tracing::info!(
            "serving {} robots, {} ticks, {} clock, records in {}",
            server.robot_count(),
            server.config.run.ticks,
            server.config.run.clock.as_str(),
            out_dir.display()
        );
        let result = match server.config.run.clock {
            ClockMode::Lockstep => server.run_lockstep(),
            ClockMode::Realtime => server.run_realtime(),
        };
        let wall_secs = server.started.elapsed().as_secs_f64();
        let (status, error) = match &result {
            Ok(()) if server.stop_requested => (RunStatus::Stopped, None),
            Ok(()) => (RunStatus::Completed, None),
            Err(e) => (RunStatus::Failed, Some(format!("{e:#}"))),
        };
        // run.mcap first: a summary.json that says the run ended means run.mcap is complete.
        let mcap = server.mcap.take().map(McapRecorder::finish).transpose();
        if let Some(row) = server
            .episodes
            .final_row(server.records.summary.ticks_completed)
        {
            if server.episodes.fixed_length() || row.episode > 0 {
                server.records.record_episode(&row)?;
            }
        }
        server.records.summary.superseded_publications = server.link.outbox.superseded();
        server.records.finish(status, error, wall_secs)?;
        mcap?;
        server.publish_status(status.as_str());
        let summary = server.records.summary.clone();
        let dir = server.records.dir().to_path_buf();
        let Server { link, .. } = server;
        link.close();
        result.map(|()| Outcome { summary, dir })
    }
}

impl Server {
    pub(super) fn robot_count(&self) -> usize {
        self.attached.len()
    }

    /// Whether the run is over: every tick served, a stop asked for, or the caller cancelled.
    pub(super) fn done(&self) -> bool {
        self.world.tick() >= self.config.run.ticks
            || self.stop_requested
            || self.cancel.load(Ordering::Relaxed)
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
        let event = match self.link.events.recv_timeout(timeout) {
            Ok(event) => event,
            Err(RecvTimeoutError::Timeout) => return,
            Err(RecvTimeoutError::Disconnected) => {
                std::thread::sleep(timeout);
                return;
            }
        };
        match event {
            Event::Cmd { robot, payload } => self.on_command(robot, &payload),
            Event::Telemetry { robot, payload } => self.on_telemetry(robot, &payload),
            Event::UnknownRobot => self.records.summary.rejected_unknown_robot += 1,
            Event::Token { robot, alive } => self.on_token(robot, alive),
            Event::Control(op, query) => self.on_control(op, query),
        }
    }
}
