//! The server's network side: one Zenoh session, the tick clock (lockstep or real-time), agent
//! presence through liveliness tokens, command validation and the control queryables.
//!
//! Everything Zenoh hands us arrives through callbacks that only forward an [`Event`] into one
//! channel, so the tick loop is a plain single-threaded `recv_timeout` loop: no async runtime of
//! our own, no locks around the world.

mod command;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys::{self, ControlOp};
use arena_protocol::telemetry::Telemetry;
use arena_sim::{Command, RobotTruth, StepEvents, World};
use arena_transport::{declare_publisher, put_logged, ConnectArgs, Role};
use zenoh::pubsub::Publisher;
use zenoh::query::Query;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

pub use command::{check_command, Reject};

use crate::config::{ClockMode, ServerConfig};
use crate::observe;
use crate::records::{Records, Summary};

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
    pub summary: Summary,
    /// The run directory.
    pub dir: PathBuf,
}

enum Event {
    Cmd { robot: usize, payload: Vec<u8> },
    Telemetry { robot: usize, payload: Vec<u8> },
    UnknownRobot,
    Token { robot: usize, alive: bool },
    Control(ControlOp, Query),
}

/// The session and every entity declared on it. Dropping it undeclares them (the server's
/// liveliness token last disappears, which tells agents the run is over).
struct Link {
    obs: Vec<Publisher<'static>>,
    truth: Publisher<'static>,
    status: Publisher<'static>,
    events: Receiver<Event>,
    _declared: Vec<Box<dyn std::any::Any + Send>>,
    session: Session,
}

impl Link {
    fn open(config: &ServerConfig, connect: &ConnectArgs) -> Result<Link> {
        let prefix = connect.prefix.as_str();
        let robot_count = config.sim.robot_count;
        let session = connect.open(Role::Server)?;
        let (tx, events) = mpsc::channel();
        let mut declared: Vec<Box<dyn std::any::Any + Send>> = Vec::new();

        let obs = (0..robot_count)
            .map(|k| declare_publisher(&session, keys::obs(prefix, k)))
            .collect::<Result<Vec<_>>>()?;
        let truth = declare_publisher(&session, keys::truth(prefix))?;
        let status = declare_publisher(&session, keys::status(prefix))?;

        let cmd_tx = tx.clone();
        let owned_prefix = prefix.to_string();
        let sub = session
            .declare_subscriber(keys::cmd_vel_all(prefix))
            .callback(move |sample| {
                let event = match keys::robot_of(&owned_prefix, sample.key_expr().as_str()) {
                    Some(robot) if robot < robot_count => Event::Cmd {
                        robot,
                        payload: sample.payload().to_bytes().into_owned(),
                    },
                    _ => Event::UnknownRobot,
                };
                let _ = cmd_tx.send(event);
            })
            .wait()
            .map_err(|e| anyhow!("cannot subscribe to commands: {e}"))?;
        declared.push(Box::new(sub));

        let telemetry_tx = tx.clone();
        let owned_prefix = prefix.to_string();
        let sub = session
            .declare_subscriber(keys::telemetry_all(prefix))
            .callback(move |sample| {
                if let Some(robot) = keys::robot_of(&owned_prefix, sample.key_expr().as_str()) {
                    if robot < robot_count {
                        let payload = sample.payload().to_bytes().into_owned();
                        let _ = telemetry_tx.send(Event::Telemetry { robot, payload });
                    }
                }
            })
            .wait()
            .map_err(|e| anyhow!("cannot subscribe to telemetry: {e}"))?;
        declared.push(Box::new(sub));

        let token_tx = tx.clone();
        let owned_prefix = prefix.to_string();
        let tokens = session
            .liveliness()
            .declare_subscriber(keys::agent_token_all(prefix))
            .history(true)
            .callback(move |sample| {
                if let Some(robot) = keys::robot_of(&owned_prefix, sample.key_expr().as_str()) {
                    let alive = sample.kind() == SampleKind::Put;
                    let _ = token_tx.send(Event::Token { robot, alive });
                }
            })
            .wait()
            .map_err(|e| anyhow!("cannot watch agent tokens: {e}"))?;
        declared.push(Box::new(tokens));

        for op in ControlOp::ALL {
            let control_tx: Sender<Event> = tx.clone();
            let queryable = session
                .declare_queryable(keys::control(prefix, op))
                .callback(move |query| {
                    let _ = control_tx.send(Event::Control(op, query));
                })
                .wait()
                .map_err(|e| anyhow!("cannot declare control queryable: {e}"))?;
            declared.push(Box::new(queryable));
        }
        let token = session
            .liveliness()
            .declare_token(keys::server_token(prefix))
            .wait()
            .map_err(|e| anyhow!("cannot declare the server's liveliness token: {e}"))?;
        declared.push(Box::new(token));
        Ok(Link {
            obs,
            truth,
            status,
            events,
            _declared: declared,
            session,
        })
    }
}

/// The running state of one run.
struct Server {
    config: ServerConfig,
    world: World,
    records: Records,
    link: Link,
    prefix: String,
    attached: Vec<bool>,
    /// Encoded observations of the current tick, kept for re-sending to a (re)joining agent.
    obs_bytes: Vec<Vec<u8>>,
    commands: Vec<Option<Command>>,
    /// Telemetry of the current tick per robot, with its self-identification score.
    telemetry: Vec<Option<(Telemetry, Option<bool>)>>,
    paused: bool,
    stop_requested: bool,
    started: Instant,
    last_status: Instant,
    ticks_at_last_status: u64,
    ticks_per_sec: f64,
    opts_progress: Arc<AtomicU64>,
    cancel: Arc<AtomicBool>,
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
    let records = Records::create(&opts.out_dir, &opts.config)?;
    let link = Link::open(&opts.config, &opts.connect)?;
    let robot_count = opts.config.sim.robot_count;
    let now = Instant::now();
    let listening = Listening {
        server: Server {
            prefix: opts.connect.prefix.clone(),
            config: opts.config,
            world,
            records,
            link,
            attached: vec![false; robot_count],
            obs_bytes: vec![Vec::new(); robot_count],
            commands: vec![None; robot_count],
            telemetry: vec![None; robot_count],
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
            ..
        } = self;
        let robot_count = server.robot_count();
        tracing::info!(
            "serving {} robots, {} ticks, {} clock, records in {}",
            robot_count,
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
            Ok(()) if server.stop_requested => ("stopped", None),
            Ok(()) => ("completed", None),
            Err(e) => ("failed", Some(format!("{e:#}"))),
        };
        server.records.finish(status, error, wall_secs)?;
        server.publish_status(status);
        let summary = server.records.summary.clone();
        let dir = server.records.dir().to_path_buf();
        let Server { link, .. } = server;
        drop(link.obs);
        let _ = link.session.close().wait();
        result.map(|()| Outcome { summary, dir })
    }
}

impl Server {
    fn robot_count(&self) -> usize {
        self.attached.len()
    }

    fn publish_observations(&mut self) {
        for robot in 0..self.robot_count() {
            let buf = &mut self.obs_bytes[robot];
            buf.clear();
            observe::observation(&self.world, robot).encode_into(buf);
            put_logged(&self.link.obs[robot], buf.clone());
        }
    }

    fn done(&self) -> bool {
        self.world.tick() >= self.config.run.ticks
            || self.stop_requested
            || self.cancel.load(Ordering::Relaxed)
    }

    fn run_lockstep(&mut self) -> Result<()> {
        self.publish_observations();
        while !self.done() {
            let mut wait_started = Instant::now();
            while self.commands.iter().any(Option::is_none) || self.paused {
                if self.stop_requested || self.cancel.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let was_paused = self.paused;
                self.next_event(Duration::from_millis(50));
                if self.paused || was_paused {
                    wait_started = Instant::now();
                }
                let waited = wait_started.elapsed();
                if self.last_status.elapsed().as_secs_f64() >= self.config.run.status_period_secs {
                    self.publish_status(if self.paused { "paused" } else { "waiting" });
                }
                if waited.as_secs_f64() > self.config.run.agent_timeout_secs {
                    let missing = self.missing();
                    return Err(anyhow!(
                        "no command from robot(s) {missing:?} for tick {} within {} s \
                         (attached agents: {:?}); is an agent running for each robot?",
                        self.world.tick(),
                        self.config.run.agent_timeout_secs,
                        self.attached_list()
                    ));
                }
            }
            let commands: Vec<Command> = self
                .commands
                .iter()
                .map(|c| c.unwrap_or_default())
                .collect();
            self.advance(&commands)?;
        }
        Ok(())
    }

    fn run_realtime(&mut self) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / self.config.run.rate_hz);
        let mut held = vec![Command::default(); self.robot_count()];
        let mut deadline = Instant::now() + period;
        self.publish_observations();
        while !self.done() {
            loop {
                let now = Instant::now();
                if now >= deadline && !self.paused {
                    break;
                }
                if self.stop_requested || self.cancel.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let wait = if self.paused {
                    Duration::from_millis(50)
                } else {
                    deadline - now
                };
                let was_paused = self.paused;
                self.next_event(wait.min(Duration::from_millis(50)));
                if was_paused && !self.paused {
                    deadline = Instant::now() + period;
                }
                if self.last_status.elapsed().as_secs_f64() >= self.config.run.status_period_secs {
                    self.publish_status(if self.paused { "paused" } else { "running" });
                }
            }
            for (robot, command) in self.commands.iter().enumerate() {
                match command {
                    Some(c) => held[robot] = *c,
                    None => self.records.summary.robots[robot].missed_deadlines += 1,
                }
            }
            let commands = held.clone();
            self.advance(&commands)?;
            deadline += period;
            let now = Instant::now();
            if deadline < now {
                // Too slow to keep up: start the next period now rather than bursting.
                deadline = now + period;
            }
        }
        Ok(())
    }

    fn missing(&self) -> Vec<usize> {
        (0..self.robot_count())
            .filter(|&r| self.commands[r].is_none())
            .collect()
    }

    fn attached_list(&self) -> Vec<usize> {
        (0..self.robot_count())
            .filter(|&r| self.attached[r])
            .collect()
    }

    /// Steps the world with `commands`, publishes the next tick's observations, then records
    /// the tick: recording and ground truth happen while the agents compute their next answer,
    /// off the lockstep critical path.
    fn advance(&mut self, commands: &[Command]) -> Result<()> {
        let tick = self.world.tick();
        let before: Vec<RobotTruth> = (0..self.robot_count())
            .map(|r| *self.world.truth(r))
            .collect();
        let events = self
            .world
            .step(commands)
            .context("simulation step failed")?;
        self.commands.iter_mut().for_each(|c| *c = None);
        if !self.done() {
            self.publish_observations();
        }
        if self.config.run.publish_truth {
            put_logged(
                &self.link.truth,
                truth_json(tick, &before, &events).into_bytes(),
            );
        }
        // The same reward function the agents use, on the noiseless ground truth.
        let reward = arena_core::RewardConfig {
            collision_threshold_m: self.config.run.reward_collision_m,
            near_threshold_m: self.config.run.reward_near_m,
            ..arena_core::RewardConfig::default()
        };
        let truth_rewards: Vec<f64> = (0..self.robot_count())
            .map(|r| reward.reward(self.world.truth(r).frontal_min_m))
            .collect();
        let telemetry: Vec<_> = self.telemetry.iter_mut().map(Option::take).collect();
        self.records
            .record_tick(tick, &before, commands, &events, &truth_rewards, &telemetry)?;
        let completed = tick + 1;
        if completed == 1 {
            self.records
                .set_startup_secs(self.started.elapsed().as_secs_f64());
        }
        self.opts_progress.store(completed, Ordering::Relaxed);
        if completed % self.config.run.flush_every_ticks == 0 {
            self.records.flush(self.started.elapsed().as_secs_f64())?;
        }
        Ok(())
    }

    /// Waits up to `timeout` for one event and handles it.
    fn next_event(&mut self, timeout: Duration) {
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

    fn on_command(&mut self, robot: usize, payload: &[u8]) {
        let stamp = observe::tick_stamp(self.world.tick(), self.config.sim.period_secs);
        let counters = &mut self.records.summary.robots[robot];
        match check_command(payload, stamp, &self.config.sim) {
            Ok(command) => {
                if self.commands[robot].is_some() {
                    counters.duplicates += 1;
                } else {
                    self.commands[robot] = Some(command);
                }
            }
            Err(reject) => {
                match reject {
                    Reject::Undecodable(_) => counters.rejected_undecodable += 1,
                    Reject::NonFinite(_) => counters.rejected_non_finite += 1,
                    Reject::OutOfRange { .. } => counters.rejected_out_of_range += 1,
                    Reject::WrongStamp { .. } => counters.rejected_wrong_stamp += 1,
                }
                let rejected = counters.rejected();
                // Log the first few and then every thousandth, so garbage cannot flood the log.
                if rejected <= 5 || rejected % 1000 == 0 {
                    tracing::warn!("robot {robot}: command rejected ({reject}); {rejected} so far");
                }
            }
        }
    }

    fn on_telemetry(&mut self, robot: usize, payload: &[u8]) {
        match Telemetry::decode(payload) {
            Ok(t) if t.tick == self.world.tick() => {
                let ids = self.world.shuffled_ids();
                let correct = t.self_index.map(|i| ids.get(i) == Some(&robot));
                self.telemetry[robot] = Some((t, correct));
            }
            Ok(_) | Err(_) => self.records.summary.telemetry_rejected += 1,
        }
    }

    fn on_token(&mut self, robot: usize, alive: bool) {
        if robot >= self.robot_count() {
            tracing::warn!("an agent attached to robot {robot}, which does not exist");
            return;
        }
        let counters = &mut self.records.summary.robots[robot];
        if alive {
            counters.joins += 1;
            self.attached[robot] = true;
            tracing::info!(
                "agent of robot {robot} attached at tick {}",
                self.world.tick()
            );
            if self.commands[robot].is_none() && !self.obs_bytes[robot].is_empty() {
                // A subscriber that joins late misses earlier puts: send it the current tick.
                put_logged(&self.link.obs[robot], self.obs_bytes[robot].clone());
            }
        } else {
            counters.leaves += 1;
            self.attached[robot] = false;
            tracing::warn!("agent of robot {robot} left at tick {}", self.world.tick());
        }
        self.publish_status("waiting");
    }

    fn on_control(&mut self, op: ControlOp, query: Query) {
        let reply = match op {
            ControlOp::Info => self.info_json(),
            ControlOp::Pause => {
                self.paused = true;
                r#"{"ok":true,"paused":true}"#.to_string()
            }
            ControlOp::Resume => {
                self.paused = false;
                r#"{"ok":true,"paused":false}"#.to_string()
            }
            ControlOp::Stop => {
                self.stop_requested = true;
                r#"{"ok":true,"stopping":true}"#.to_string()
            }
            ControlOp::Reset => {
                let _ = query.reply_err("reset is not supported yet").wait();
                return;
            }
        };
        if let Err(e) = query.reply(query.key_expr().clone(), reply).wait() {
            tracing::warn!("cannot answer control/{}: {e}", op.as_str());
        }
    }

    fn info_json(&self) -> String {
        serde_json::json!({
            "protocol_version": arena_protocol::PROTOCOL_VERSION,
            "arena_version": env!("CARGO_PKG_VERSION"),
            "prefix": self.prefix,
            "robot_count": self.robot_count(),
            "period_secs": self.config.sim.period_secs,
            "arena_side_m": self.config.sim.arena_side_m,
            "seed": self.config.sim.seed,
            "clock": self.config.run.clock.as_str(),
            "tick": self.world.tick(),
            "ticks_requested": self.config.run.ticks,
            "paused": self.paused,
            "attached": self.attached_list(),
            "out_dir": self.records.dir().display().to_string(),
        })
        .to_string()
    }

    fn publish_status(&mut self, state: &str) {
        let now = Instant::now();
        let ticks = self.world.tick();
        let secs = now.duration_since(self.last_status).as_secs_f64();
        if secs > 0.0 {
            self.ticks_per_sec = (ticks - self.ticks_at_last_status) as f64 / secs;
        }
        self.last_status = now;
        self.ticks_at_last_status = ticks;
        let status = serde_json::json!({
            "tick": ticks,
            "state": state,
            "clock": self.config.run.clock.as_str(),
            "ticks_per_sec": self.ticks_per_sec,
            "waiting_for": self.missing(),
            "attached": self.attached_list(),
        });
        put_logged(&self.link.status, status.to_string().into_bytes());
    }
}

/// Ground truth of one tick, with robot ids: for viewers and recorders, never for agents.
fn truth_json(tick: u64, before: &[RobotTruth], events: &StepEvents) -> String {
    use std::fmt::Write;
    let mut out = String::with_capacity(128 + 96 * before.len());
    let _ = write!(out, "{{\"tick\":{tick},\"robots\":[");
    for (r, t) in before.iter().enumerate() {
        if r > 0 {
            out.push(',');
        }
        let _ = write!(
            out,
            "{{\"x_m\":{},\"y_m\":{},\"heading_rad\":{},\"reflex\":\"{}\"}}",
            t.pose.x_m,
            t.pose.y_m,
            t.pose.heading_rad,
            t.reflex.as_str()
        );
    }
    let _ = write!(
        out,
        "],\"reflex_triggers\":{},\"contacts\":{},\"min_robot_distance_m\":{}}}",
        events.reflex_triggers.len(),
        events.contacts.len(),
        if events.min_robot_distance_m.is_finite() {
            events.min_robot_distance_m
        } else {
            -1.0
        }
    );
    out
}
