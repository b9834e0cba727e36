//! [`World`]: the deterministic arena, stepped one control period at a time.
//!
//! # Time line of a step from tick `n`
//! The commands of tick `n` are clamped and stored. Then, for each of the `period · lidar_hz`
//! lidar periods: `physics_hz / lidar_hz` substeps (each sets every body's velocity from the
//! unicycle model and what the firmware drives, steps rapier, integrates odometry, records
//! contact onsets and the inter-robot distance), then a lidar instant (every robot scans —
//! frontal rays only between ticks, all rays at the tick — and its firmware runs on that scan).
//! The last lidar instant is tick `n + 1`: its scans, the firmware state after them and a freshly
//! shuffled pose list are the observation of tick `n + 1`.
//!
//! # Randomness
//! One `ChaCha8Rng` seeded from [`SimConfig::seed`] draws, in this order: spawn poses; then at
//! every lidar instant the lidar noise of robot 0, 1, …; then at every tick the pose-list shuffle
//! and the pose noise.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::{SimConfig, Timing};
use crate::distance;
use crate::error::SimError;
use crate::events::{Body, Contact, ReflexTrigger, StepEvents};
use crate::lidar::{Circle, Frontal, Lidar, SensorPose};
use crate::odometry::Odometry;
use crate::physics::{BodyState, Physics, SubstepCounts};
use crate::pose::Pose2;
use crate::reflex::{Firmware, ReflexParams, ReflexState};
use crate::spawn::spawn_poses;
use crate::velocity::{Command, Twist2};

/// Ground truth of one robot at the current tick (never shown to agents).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotTruth {
    /// Arena pose.
    pub pose: Pose2,
    /// The agent's last command, clamped to the speed limits (what `Drive` obeys).
    pub commanded: Command,
    /// Measured body twist over the last substep (what the odometry reports).
    pub measured: Twist2,
    /// Shortest reading of the frontal zone in the current scan (the firmware's input).
    pub frontal_min_m: f64,
    /// Firmware state after processing the current scan.
    pub reflex: ReflexState,
}

/// Everything the world tracks per robot besides its rapier body.
struct Robot {
    firmware: Firmware,
    odometry: Odometry,
    truth: RobotTruth,
    scan_m: Vec<f32>,
    scan_bodies: Vec<Option<Body>>,
}

/// The simulated arena: walls, robots, their lidars and firmware, one seeded RNG.
///
/// Pure: the same config (seed included) and the same commands give a bit-identical state
/// ([`World::state_fingerprint`]) on the same build; no I/O, clock or threads.
///
/// # Example
/// ```
/// use arena_sim::{Command, SimConfig, World};
/// let mut world = World::new(SimConfig { seed: 7, ..SimConfig::default() }).unwrap();
/// let events = world.step(&[Command::new(0.25, 0.0), Command::new(0.25, 0.15)]).unwrap();
/// assert_eq!((events.tick, world.tick()), (0, 1));
/// assert_eq!(world.scan(0).len(), 360);
/// ```
pub struct World {
    config: SimConfig,
    timing: Timing,
    reflex: ReflexParams,
    lidar: Lidar,
    physics: Physics,
    rng: ChaCha8Rng,
    tick: u64,
    robots: Vec<Robot>,
    shuffled: Vec<Pose2>,
    /// `shuffled_ids[i]` is the robot whose pose is `shuffled[i]` (ground truth, never sent).
    shuffled_ids: Vec<usize>,
    /// Body states after the last substep (scratch, refreshed every substep).
    states: Vec<BodyState>,
    /// Robot discs as the lidar sees them (scratch).
    circles: Vec<Circle>,
    /// Row `r` of `robot_count + 1` flags: touching robot `j` (only `j > r` used), then a wall.
    touching: Vec<bool>,
    touching_now: Vec<bool>,
    /// Triggers at tick 0 (spawn), reported with the first step.
    pub(crate) pending_triggers: Vec<ReflexTrigger>,
}

impl World {
    /// Validates `config`, spawns the robots and computes the tick-0 observation.
    pub fn new(config: SimConfig) -> Result<World, SimError> {
        config.validate()?;
        let timing = config.timing();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let spawn = spawn_poses(&config, &mut rng)?;
        let physics = Physics::new(&config, &spawn);
        let n = config.robot_count;
        let robots = spawn
            .iter()
            .map(|&pose| Robot {
                firmware: Firmware::new(),
                odometry: Odometry::default(),
                truth: RobotTruth {
                    pose,
                    commanded: Command::default(),
                    measured: Twist2::default(),
                    frontal_min_m: config.lidar_range_max_m,
                    reflex: ReflexState::Drive,
                },
                scan_m: vec![config.lidar_range_max_m as f32; config.lidar_rays],
                scan_bodies: vec![None; config.lidar_rays],
            })
            .collect();
        let reflex = ReflexParams {
            threshold_m: config.reflex_threshold_m,
            stop_lidar_periods: timing.stop_lidar_periods,
            turn_rate_radps: config
                .reflex_turn_rate_radps
                .clamp(-config.max_angular_radps, config.max_angular_radps),
            lidar_hz: config.lidar_hz,
        };
        let mut world = World {
            lidar: Lidar::new(&config),
            timing,
            reflex,
            physics,
            rng,
            tick: 0,
            robots,
            shuffled: Vec::with_capacity(n),
            shuffled_ids: Vec::with_capacity(n),
            states: Vec::with_capacity(n),
            circles: Vec::with_capacity(n),
            touching: vec![false; n * (n + 1)],
            touching_now: vec![false; n * (n + 1)],
            pending_triggers: Vec::new(),
            config,
        };
        world.refresh_states();
        let mut triggers = Vec::new();
        world.lidar_instant(true, true, &mut triggers);
        world.pending_triggers = triggers;
        world.finish_tick();
        Ok(world)
    }

    /// The configuration this world was built with.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Current tick `n`; simulated time is `n · period_secs`.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time of the current tick.
    pub fn time_secs(&self) -> f64 {
        self.tick as f64 * self.config.period_secs
    }

    /// Number of robots.
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }

    /// Applies one command per robot (`commands.len()` must equal [`robot_count`](Self::robot_count);
    /// values are clamped to the speed limits, non-finite ones rejected), simulates one period,
    /// then computes the observation of tick `n + 1`. On error nothing changes.
    pub fn step(&mut self, commands: &[Command]) -> Result<StepEvents, SimError> {
        if commands.len() != self.robots.len() {
            return Err(SimError::CommandCount {
                expected: self.robots.len(),
                got: commands.len(),
            });
        }
        if let Some(robot) = commands.iter().position(|c| !c.is_finite()) {
            return Err(SimError::NonFiniteCommand {
                robot,
                command: commands[robot],
            });
        }
        for (robot, command) in self.robots.iter_mut().zip(commands) {
            robot.truth.commanded =
                command.clamped(self.config.max_linear_mps, self.config.max_angular_radps);
        }

        let mut events = StepEvents {
            tick: self.tick,
            reflex_triggers: std::mem::take(&mut self.pending_triggers),
            contacts: Vec::new(),
            min_robot_distance_m: f64::INFINITY,
        };
        let lidar_per_tick = self.timing.lidar_per_tick;
        for lidar_period in 0..lidar_per_tick {
            for _ in 0..self.timing.substeps_per_lidar {
                self.substep(&mut events);
            }
            let at_tick = lidar_period + 1 == lidar_per_tick;
            self.lidar_instant(at_tick, true, &mut events.reflex_triggers);
        }
        self.tick += 1;
        self.finish_tick();
        Ok(events)
    }

    /// Ends tick `n` with a respawn instead of a step (an episode boundary, docs/design.md
    /// §4.9): the world becomes exactly what [`World::new`] builds from this world's
    /// configuration with `seed` (spawn poses, odometry frames, firmware, scans, the RNG
    /// stream, rapier's state), except that it is at tick `n + 1`. Nothing is simulated in
    /// `[n, n+1)`: the events returned have no contact and no distance (`f64::INFINITY`), and
    /// only the triggers still pending from this world's own spawn (a world respawned before
    /// its first step). On error (a spawn that fails) nothing changes.
    pub fn respawn(&mut self, seed: u64) -> Result<StepEvents, SimError> {
        let mut fresh = World::new(SimConfig {
            seed,
            ..self.config.clone()
        })?;
        fresh.tick = self.tick + 1;
        let events = StepEvents {
            tick: self.tick,
            reflex_triggers: std::mem::take(&mut self.pending_triggers),
            contacts: Vec::new(),
            min_robot_distance_m: f64::INFINITY,
        };
        *self = fresh;
        Ok(events)
    }

    /// Physics substeps so far, by who took them: rapier, or the contact-free shortcut
    /// (`SimConfig::contact_free_shortcut`). For benches and tests.
    pub fn substep_counts(&self) -> SubstepCounts {
        self.physics.counts()
    }

    /// Ground truth of `robot` at the current tick. Panics if `robot >= robot_count()`.
    pub fn truth(&self, robot: usize) -> &RobotTruth {
        &self.robots[robot].truth
    }

    /// Lidar ranges of `robot` at the current tick: `lidar_rays` values in
    /// `[lidar_range_min_m, lidar_range_max_m]`, ray 0 ahead, CCW. Panics on a bad index.
    pub fn scan(&self, robot: usize) -> &[f32] {
        &self.robots[robot].scan_m
    }

    /// What each ray of [`scan`](Self::scan) hit (`None`: no return within range).
    pub fn scan_bodies(&self, robot: usize) -> &[Option<Body>] {
        &self.robots[robot].scan_bodies
    }

    /// Odometry of `robot` in its own odom frame (its spawn pose). Panics on a bad index.
    pub fn odometry(&self, robot: usize) -> Odometry {
        self.robots[robot].odometry
    }

    /// The anonymous pose list of the current tick: every robot's arena pose, shuffled, with
    /// the optional position noise. The same list for every robot.
    pub fn shuffled_poses(&self) -> &[Pose2] {
        &self.shuffled
    }

    /// Ground truth of the anonymous list: entry `i` is the robot whose pose is
    /// `shuffled_poses()[i]`. For recorders that score self-identification; never for agents.
    pub fn shuffled_ids(&self) -> &[usize] {
        &self.shuffled_ids
    }

    /// The bits of every number of the state, for bitwise comparisons between runs: tick, RNG
    /// position, rapier poses and velocities, and per robot command, odometry, truth, firmware
    /// and scan, then the pose list and the contact flags.
    pub fn state_fingerprint(&self) -> Vec<u64> {
        let mut out = Vec::with_capacity(16 + self.robots.len() * (self.config.lidar_rays + 32));
        out.push(self.tick);
        let word_pos = self.rng.get_word_pos();
        out.push(word_pos as u64);
        out.push((word_pos >> 64) as u64);
        self.physics.fingerprint(&mut out);
        for robot in &self.robots {
            let t = &robot.truth;
            let o = &robot.odometry;
            out.extend(
                [
                    t.commanded.linear_mps,
                    t.commanded.angular_radps,
                    t.pose.x_m,
                    t.pose.y_m,
                    t.pose.heading_rad,
                    t.measured.linear_mps,
                    t.measured.angular_radps,
                    t.frontal_min_m,
                    o.pose.x_m,
                    o.pose.y_m,
                    o.pose.heading_rad,
                    o.twist.linear_mps,
                    o.twist.angular_radps,
                ]
                .map(f64::to_bits),
            );
            out.extend(robot.firmware.fingerprint());
            out.extend(robot.scan_m.iter().map(|r| u64::from(r.to_bits())));
        }
        for pose in &self.shuffled {
            out.extend([pose.x_m, pose.y_m, pose.heading_rad].map(f64::to_bits));
        }
        out.extend(self.touching.iter().map(|&t| u64::from(t)));
        out
    }

    /// For tests and benches: teleports `robot` to `pose` (in the arena frame), stops its body
    /// and recomputes the observation (every scan and the pose list; this draws from the RNG).
    /// The firmware does not run (it runs at lidar instants only) and the odometry does not see
    /// the jump. Panics on a bad index.
    pub fn set_robot_pose(&mut self, robot: usize, pose: Pose2) {
        self.physics.teleport(robot, &pose);
        self.refresh_states();
        let truth = &mut self.robots[robot].truth;
        truth.measured = Twist2::default();
        self.lidar_instant(true, false, &mut Vec::new());
        self.finish_tick();
    }

    /// Reads every body's state from rapier into `states` and `circles`.
    fn refresh_states(&mut self) {
        self.states.clear();
        self.circles.clear();
        for robot in 0..self.robots.len() {
            let state = self.physics.body_state(robot);
            self.states.push(state);
            self.circles.push(Circle {
                x_m: state.x_m,
                y_m: state.y_m,
                radius_m: self.config.robot_radius_m,
            });
        }
    }

    /// One physics substep with its bookkeeping.
    fn substep(&mut self, events: &mut StepEvents) {
        for (index, robot) in self.robots.iter().enumerate() {
            let state = &self.states[index];
            let twist = robot
                .firmware
                .driven_twist(robot.truth.commanded, &self.reflex);
            self.physics.set_velocity(
                index,
                [twist.linear_mps * state.cos, twist.linear_mps * state.sin],
                twist.angular_radps,
            );
        }
        let rapier_stepped = self.physics.step();
        let dt_secs = self.timing.substep_secs;
        for (index, robot) in self.robots.iter_mut().enumerate() {
            let before = self.states[index];
            let after = self.physics.body_state(index);
            // The wheels measure speed along the heading they drove at.
            let measured = Twist2 {
                linear_mps: after.linvel_mps[0] * before.cos + after.linvel_mps[1] * before.sin,
                angular_radps: after.angvel_radps,
            };
            robot.odometry.integrate(measured, dt_secs);
            robot.truth.measured = measured;
            self.states[index] = after;
            self.circles[index].x_m = after.x_m;
            self.circles[index].y_m = after.y_m;
        }
        self.record_contacts(rapier_stepped, &mut events.contacts);
        let states = &self.states;
        let pairs = states.iter().enumerate().flat_map(|(i, a)| {
            states[i + 1..]
                .iter()
                .map(move |b| [a.x_m - b.x_m, a.y_m - b.y_m])
        });
        events.min_robot_distance_m = events.min_robot_distance_m.min(distance::min_hypot(pairs));
    }

    /// Contact onsets of the last substep; with `rapier_stepped = false` it was contact-free.
    fn record_contacts(&mut self, rapier_stepped: bool, contacts: &mut Vec<Contact>) {
        let n = self.robots.len();
        let row = n + 1;
        let now = &mut self.touching_now;
        now.fill(false);
        if !rapier_stepped {
            self.touching.fill(false);
            return;
        }
        self.physics.for_each_contact(|robot, other| {
            let column = match other {
                Body::Robot(j) => j,
                Body::Wall => n,
            };
            now[robot * row + column] = true;
        });
        for (index, (&is, was)) in now.iter().zip(self.touching.iter_mut()).enumerate() {
            if is && !*was {
                let (robot, column) = (index / row, index % row);
                let other = if column == n {
                    Body::Wall
                } else {
                    Body::Robot(column)
                };
                contacts.push(Contact { robot, other });
            }
            *was = is;
        }
    }

    /// Every robot scans (all rays if `full`, else the frontal ones); if `run_firmware`, each
    /// firmware then advances one lidar period and its onsets go to `triggers`.
    fn lidar_instant(&mut self, full: bool, run_firmware: bool, triggers: &mut Vec<ReflexTrigger>) {
        for (index, robot) in self.robots.iter_mut().enumerate() {
            let state = &self.states[index];
            let sensor = SensorPose {
                x_m: state.x_m,
                y_m: state.y_m,
                cos: state.cos,
                sin: state.sin,
            };
            let frontal: Frontal = if full {
                self.lidar.full_scan(
                    &sensor,
                    &self.circles,
                    index,
                    &mut self.rng,
                    &mut robot.scan_m,
                    &mut robot.scan_bodies,
                )
            } else {
                self.lidar
                    .frontal_scan(&sensor, &self.circles, index, &mut self.rng)
            };
            robot.truth.frontal_min_m = frontal.min_m;
            if run_firmware && robot.firmware.on_scan(frontal.min_m, &self.reflex) {
                triggers.push(ReflexTrigger {
                    robot: index,
                    // A reading below the threshold (< range max) always comes from a return.
                    cause: frontal.cause.unwrap_or(Body::Wall),
                });
            }
            robot.truth.reflex = robot.firmware.state(&self.reflex);
        }
    }

    /// Truth poses from the last body states, then the shuffled, noisy pose list.
    fn finish_tick(&mut self) {
        self.shuffled.clear();
        self.shuffled_ids.clear();
        for (id, (robot, state)) in self.robots.iter_mut().zip(&self.states).enumerate() {
            robot.truth.pose = state.pose();
            self.shuffled.push(robot.truth.pose);
            self.shuffled_ids.push(id);
        }
        // Fisher–Yates, written out so the draw sequence is ours, not a library detail.
        for i in (1..self.shuffled.len()).rev() {
            let j = self.rng.random_range(0..=i);
            self.shuffled.swap(i, j);
            self.shuffled_ids.swap(i, j);
        }
        let sigma_m = self.config.pose_noise_std_m;
        if sigma_m > 0.0 {
            for pose in &mut self.shuffled {
                let (zx, zy): (f64, f64) = (
                    self.rng.sample(StandardNormal),
                    self.rng.sample(StandardNormal),
                );
                pose.x_m += sigma_m * zx;
                pose.y_m += sigma_m * zy;
            }
        }
    }
}
