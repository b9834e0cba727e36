//! A live viewer: a Zenoh node like any other, subscribed to what a watcher may read — the
//! ground truth (`<arena>/truth`, which carries each agent's rolling reward and Cr: telemetry
//! goes from agent to server, and a peer does not forward it to another), the selected robot's
//! observation copy (`<arena>/truth/robot_<k>/obs`, for its scan) and the server's status.
//! Callbacks only update one shared state under a mutex; the page asks for it at its
//! own rate, so the run never waits for the viewer (and the truth's publishers drop, rather
//! than block, when a viewer is slow).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use anyhow::{anyhow, Result};
use arena_protocol::keys;
use arena_protocol::msg::{LaserScan, Observation};
use arena_protocol::truth::Truth;
use arena_protocol::CdrMessage;
use arena_transport::{ConnectArgs, Role};
use zenoh::pubsub::Subscriber;
use zenoh::{Session, Wait};

use super::frame::{Frame, RobotTrack, ScanFrame};

/// Truths and scans kept to pair a scan with the pose of its tick.
const RECENT_TICKS: usize = 4;
/// Wall-clock span over which ticks/s is measured.
const RATE_WINDOW_SECS: f64 = 2.0;

#[derive(Default)]
struct State {
    arena_side_m: Option<f64>,
    robot_radius_m: Option<f64>,
    tick: Option<u64>,
    robots: Vec<RobotTrack>,
    status: Option<String>,
    arrivals: VecDeque<(Instant, u64)>,
    /// The last few truths, to place a scan at the pose of its own tick.
    recent: VecDeque<Truth>,
    /// The selected robot's latest observations: (robot, tick, scan), newest last. The
    /// observation of tick n+1 arrives before the truth of tick n+1.
    scans: VecDeque<(usize, u64, LaserScan)>,
    /// Undecodable messages, counted and dropped.
    rejected: u64,
}

impl State {
    fn on_scan(&mut self, robot: usize, tick: u64, scan: LaserScan) {
        if self.scans.len() == RECENT_TICKS {
            self.scans.pop_front();
        }
        self.scans.push_back((robot, tick, scan));
    }

    /// The newest scan of `robot` whose tick's truth is known, placed at that tick's pose.
    fn scan(&self, robot: usize) -> Option<ScanFrame> {
        self.scans.iter().rev().find_map(|(r, tick, scan)| {
            let truth = self.recent.iter().find(|t| t.tick == *tick)?;
            let pose = truth.robots.get(robot)?;
            (*r == robot).then(|| {
                ScanFrame::from_scan(robot, *tick, (pose.x_m, pose.y_m, pose.heading_rad), scan)
            })
        })
    }

    fn on_truth(&mut self, truth: Truth) {
        self.arena_side_m = Some(truth.arena_side_m);
        self.robot_radius_m = Some(truth.robot_radius_m);
        if self.robots.len() != truth.robots.len() {
            self.robots
                .resize_with(truth.robots.len(), RobotTrack::default);
        }
        for (id, (track, robot)) in self.robots.iter_mut().zip(&truth.robots).enumerate() {
            track.on_truth(id, truth.tick, robot);
        }
        self.tick = Some(truth.tick);
        let now = Instant::now();
        self.arrivals.push_back((now, truth.tick));
        while self
            .arrivals
            .front()
            .is_some_and(|(t, _)| now.duration_since(*t).as_secs_f64() > RATE_WINDOW_SECS)
        {
            self.arrivals.pop_front();
        }
        if self.recent.len() == RECENT_TICKS {
            self.recent.pop_front();
        }
        self.recent.push_back(truth);
    }

    fn ticks_per_sec(&self) -> Option<f64> {
        let (t0, k0) = self.arrivals.front()?;
        let (t1, k1) = self.arrivals.back()?;
        let secs = t1.duration_since(*t0).as_secs_f64();
        (secs > 0.1).then(|| k1.saturating_sub(*k0) as f64 / secs)
    }
}

/// A live viewer's session and state.
pub struct Live {
    state: Arc<Mutex<State>>,
    session: Session,
    prefix: String,
    /// The observation subscriber of the selected robot.
    selected: Mutex<Option<(usize, Subscriber<()>)>>,
    _subscribers: Vec<Subscriber<()>>,
}

impl Live {
    /// Opens a session with `connect` (it connects to the server unless told otherwise) and
    /// subscribes to the truth and the status.
    pub fn open(connect: &ConnectArgs) -> Result<Live> {
        let session = connect.open(Role::Agent)?;
        let prefix = connect.prefix.clone();
        let state = Arc::new(Mutex::new(State::default()));
        let mut subscribers = Vec::new();

        let s = state.clone();
        subscribers.push(subscribe(&session, keys::truth(&prefix), move |bytes| {
            let mut state = lock(&s);
            match Truth::decode(bytes) {
                Ok(truth) => state.on_truth(truth),
                Err(_) => state.rejected += 1,
            }
        })?);
        let s = state.clone();
        subscribers.push(subscribe(&session, keys::status(&prefix), move |bytes| {
            let status = serde_json::from_slice::<serde_json::Value>(bytes)
                .ok()
                .and_then(|v| v.get("state")?.as_str().map(str::to_string));
            let mut state = lock(&s);
            match status {
                Some(status) => state.status = Some(status),
                None => state.rejected += 1,
            }
        })?);
        Ok(Live {
            state,
            session,
            prefix,
            selected: Mutex::new(None),
            _subscribers: subscribers,
        })
    }

    /// The latest state, with robot `robot`'s scan (selecting it for the next frames).
    pub fn frame(&self, robot: Option<usize>) -> Frame {
        if let Some(robot) = robot {
            self.select(robot);
        }
        let state = lock(&self.state);
        let status = match (&state.status, state.tick) {
            (Some(status), _) => status.clone(),
            (None, Some(_)) => "running".to_string(),
            (None, None) => "waiting for the server".to_string(),
        };
        Frame {
            mode: "live",
            arena_side_m: state.arena_side_m,
            robot_radius_m: state.robot_radius_m,
            tick: state.tick,
            first_tick: None,
            last_tick: None,
            ticks_per_sec: state.ticks_per_sec(),
            status,
            robots: state.robots.iter().filter_map(RobotTrack::frame).collect(),
            scan: robot.and_then(|robot| state.scan(robot)),
        }
    }

    /// Messages that did not decode, counted and dropped.
    pub fn rejected(&self) -> u64 {
        lock(&self.state).rejected
    }

    fn select(&self, robot: usize) {
        let mut selected = self
            .selected
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if selected.as_ref().is_some_and(|(r, _)| *r == robot) {
            return;
        }
        *selected = None;
        lock(&self.state).scans.clear();
        let s = self.state.clone();
        let key = keys::truth_obs(&self.prefix, robot);
        match subscribe(&self.session, key, move |bytes| {
            let mut state = lock(&s);
            match Observation::decode(bytes) {
                Ok(obs) => state.on_scan(robot, obs.tick, obs.scan),
                Err(_) => state.rejected += 1,
            }
        }) {
            Ok(sub) => *selected = Some((robot, sub)),
            Err(e) => tracing::warn!("viewer: {e}"),
        }
    }

    /// Closes the session.
    pub fn close(self) {
        drop(self.selected);
        drop(self._subscribers);
        let _ = self.session.close().wait();
    }
}

fn subscribe(
    session: &Session,
    key: String,
    on_payload: impl Fn(&[u8]) + Send + Sync + 'static,
) -> Result<Subscriber<()>> {
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| on_payload(&sample.payload().to_bytes()))
        .wait()
        .map_err(|e| anyhow!("cannot subscribe to {key}: {e}"))
}

fn lock(state: &Mutex<State>) -> MutexGuard<'_, State> {
    state
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}
