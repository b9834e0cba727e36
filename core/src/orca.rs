//! ORCA — optimal reciprocal collision avoidance (van den Berg, Guy, Lin and Manocha 2011, as
//! implemented in RVO2) — as a scripted baseline over the DQN's three actions.
//!
//! # What an agent knows, and what it estimates
//! Nothing is communicated. Each tick an [`OrcaPolicy`] gets what every Arena agent gets
//! ([`OrcaInput`]): its lidar scan, its odometry pose, and the anonymous, shuffled list of every
//! robot's arena pose. It
//! 1. **identifies itself** in the list with the same [`SelfIdentifier`] as the learner;
//! 2. **estimates velocities** ([`estimate_velocities`]): each other pose of this tick is matched
//!    to the nearest pose of the previous tick's list, its own previous pose excluded, and its
//!    velocity is that displacement over the period; its own velocity is its own displacement
//!    (the same estimator for every robot, so that two agents see opposite relative velocities,
//!    which reciprocity relies on). A velocity is zero on the first tick, after a tick gap, after
//!    an episode change, and for a pose whose nearest match is farther than
//!    [`OrcaConfig::max_match_speed_mps`] × period (no match: a respawn, a robot that came in);
//! 3. **solves ORCA** ([`orca_velocity`]): the velocity closest to the preferred one — straight
//!    ahead along its heading at its linear speed, since the arena's robots have no goal — among
//!    those of at most that speed permitted by one half-plane per wall and one per other robot,
//!    RVO2's two- then three-dimensional linear program;
//! 4. **maps it to an action** ([`action_for_velocity`]), by default from the full-speed
//!    velocity ORCA's lines permit (below, "Steering at full speed").
//!
//! # Walls
//! The agents are not told the arena's side (neither the observation nor the protocol carries
//! it); like the self-identification, which already matches scans against the four walls, ORCA
//! takes it as a setting, [`OrcaConfig::arena_side_m`] (default 2.5 m, the server's default).
//! The walls are RVO2's obstacle lines of the square `[0, side]²` seen from inside: a polygon
//! whose four corners are all non-convex. For such a room RVO2's (and dodgy_2d's) obstacle
//! construction reduces to one half-plane per wall whose side of the agent is inside the room,
//! independent of the agent's velocity: with `d` the distance from the agent's centre to the wall
//! and `n` the unit normal towards it, `v·n ≤ (d − margin) / τ_obst`, or `v·n ≤ 0` once
//! `d ≤ margin` (a collision with the wall: only velocities that do not go deeper). They are the
//! linear program's rigid lines (never relaxed), ahead of the robots'. The unit tests check them,
//! and the whole ORCA velocity, against dodgy_2d (a port of RVO2) given the square as a closed
//! clockwise obstacle.
//!
//! # Radii
//! The firmware's reflex stops a robot for 5 s when its frontal lidar minimum falls below
//! 0.225 m, measured from its centre. ORCA keeps robot centres `2·robot_radius + safety_margin`
//! apart (each robot is a disc of radius `robot_radius + safety_margin / 2`) and a centre
//! `robot_radius + safety_margin` from a wall. A margin of 0.12 m would make both distances that
//! reflex distance; the default, 0.2 m (0.41 m between centres, 0.305 m to a wall), is what a
//! robot needs that cannot slow down and turns at most `turn·period` per tick: with 0.12 m it
//! ends up driving along a wall at the reflex distance, where lidar noise re-triggers the reflex
//! tick after tick.
//!
//! # Steering at full speed
//! RVO2's velocity ([`orca_velocity`], the one checked against the reference) is the permitted
//! velocity of *at most* the robot's speed nearest the preferred one; near a wall or a robot it
//! is mostly slower, not turned — an answer a robot that always drives at its linear speed cannot
//! follow, and that maps to "straight" (measured at 0.5 rad/s, seeds 1–3 × 5 000 ticks: 2 614
//! wall triggers against the `avoid` baseline's 70). With [`OrcaConfig::full_speed`] (the default) the policy steers instead by
//! [`full_speed_velocity`]: the permitted velocity *of* that speed nearest the heading (or the
//! least-violating one, as linear program 3 does, if none is permitted). In it a wall the robot
//! is already within the margin of asks to get out (`v·n ≤ (d − margin)/τ_obst < 0`) rather
//! than RVO2's "no deeper" (`v·n ≤ 0`), which lets it drive along the wall inside the margin.
//!
//! # Reciprocity
//! As in RVO2 and the paper, each robot takes half of the change `u` that takes the relative
//! velocity out of the truncated velocity obstacle (`line.point = v + ½u`). dodgy_2d does that
//! only when the relative velocity is inside the obstacle and takes all of `u` when it is
//! outside; the reference test switches that one share to compare everything else.
//!
//! # Actions
//! The robot cannot stop or slow down: it drives at its linear speed and turns at `+turn`, 0 or
//! `−turn` rad/s ([`crate::action_angular_radps_with`], indices 0 = `−turn` (right), 1 =
//! straight, 2 = `+turn` (left)). [`action_for_velocity`] picks the action whose heading after
//! one tick, `heading + ω·period`, is nearest in angle to the steering velocity's direction (the
//! full-speed one above, or RVO2's). With a fixed speed that is also the action whose velocity
//! after the tick is nearest that velocity as a vector. Ties go to straight, then left, then
//! right; a (near-)zero velocity has no direction and maps to straight.
//!
//! # Determinism
//! No randomness: the same inputs give the same output bit for bit, in both agents (the Python
//! agent calls this code through its native module). The other robots are ordered by distance,
//! then position, so the order of the shuffled list does not matter either. Where RVO2 divides
//! by a zero length (two robots whose relative velocity would put them at the same point after
//! one period, inside a collision) and dodgy_2d draws a random direction, this module pushes
//! directly away from the other robot, or along +x for coincident centres.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::identify::{IdentifyConfig, IdentifyError, SelfIdentifier};
use crate::policy::{action_angular_radps_with, LINEAR_MPS, N_ACTIONS, TURN_RADPS};
use crate::pose::{wrap_angle_rad, Pose2};

/// RVO2's `RVO_EPSILON`: below it two unit directions count as parallel.
const RVO_EPSILON: f64 = 1e-5;

/// Index of the straight action.
const STRAIGHT: usize = 1;

/// Settings of an [`OrcaPolicy`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OrcaConfig {
    /// Forward speed of every action, also ORCA's preferred and maximum speed (m/s).
    pub linear_mps: f64,
    /// Magnitude of the two turning actions (rad/s).
    pub turn_radps: f64,
    /// Side of the `[0, side]²` arena whose walls are the obstacles (m).
    pub arena_side_m: f64,
    /// Radius of every robot (m).
    pub robot_radius_m: f64,
    /// Clearance kept beyond the hulls: between two robots' hulls and between a hull and a wall
    /// (m). 0.12 m would put both at the reflex distance (0.225 m from the centre); the default,
    /// 0.2 m, leaves the room a robot that cannot slow down needs to turn away (module docs).
    pub safety_margin_m: f64,
    /// ORCA's time horizon for the other robots (s): velocities that would collide with one
    /// within it are excluded.
    pub time_horizon_s: f64,
    /// ORCA's time horizon for the walls (s). Above `(side/2 − wall margin)/speed` (3.8 s with
    /// the defaults) the walls constrain the robot even at the centre of the arena.
    pub obstacle_time_horizon_s: f64,
    /// Robots farther than this are ignored (m); the default covers the whole arena.
    pub neighbor_dist_m: f64,
    /// A pose matched to a previous one farther than this speed × period away has no match:
    /// velocity zero (m/s).
    pub max_match_speed_mps: f64,
    /// The period used when the observation cannot tell it (tick 0): s.
    pub default_period_s: f64,
    /// Steer by the permitted velocity of full speed ([`full_speed_velocity`]) rather than by
    /// RVO2's velocity of at most that speed, which the robot, unable to slow down, cannot
    /// follow: near a wall RVO2's answer is mostly to slow down, which maps to going straight.
    pub full_speed: bool,
}

impl Default for OrcaConfig {
    fn default() -> Self {
        Self {
            linear_mps: LINEAR_MPS,
            turn_radps: TURN_RADPS,
            arena_side_m: 2.5,
            robot_radius_m: 0.105,
            safety_margin_m: 0.2,
            time_horizon_s: 5.0,
            obstacle_time_horizon_s: 4.0,
            neighbor_dist_m: 10.0,
            max_match_speed_mps: 0.5,
            default_period_s: 1.0,
            full_speed: true,
        }
    }
}

/// A setting of [`OrcaConfig`] out of its range.
#[derive(Clone, Debug, Error, PartialEq)]
#[error("ORCA setting {name} = {value} {requirement}")]
pub struct OrcaConfigError {
    /// The setting's field name.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub requirement: &'static str,
}

impl OrcaConfig {
    /// Checks every setting: speeds, turn rate, radius and margin finite and `≥ 0`; side, time
    /// horizons, neighbour distance, match speed and default period finite and `> 0`.
    pub fn validate(&self) -> Result<(), OrcaConfigError> {
        let non_negative = [
            ("linear_mps", self.linear_mps),
            ("turn_radps", self.turn_radps),
            ("robot_radius_m", self.robot_radius_m),
            ("safety_margin_m", self.safety_margin_m),
        ];
        let positive = [
            ("arena_side_m", self.arena_side_m),
            ("time_horizon_s", self.time_horizon_s),
            ("obstacle_time_horizon_s", self.obstacle_time_horizon_s),
            ("neighbor_dist_m", self.neighbor_dist_m),
            ("max_match_speed_mps", self.max_match_speed_mps),
            ("default_period_s", self.default_period_s),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(OrcaConfigError {
                    name,
                    value,
                    requirement: "must be finite and >= 0",
                });
            }
        }
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(OrcaConfigError {
                    name,
                    value,
                    requirement: "must be finite and > 0",
                });
            }
        }
        Ok(())
    }

    /// The geometry ORCA solves with for a tick of `period_s` seconds.
    pub fn geometry(&self, period_s: f64) -> OrcaGeometry {
        OrcaGeometry {
            combined_radius_m: 2.0 * self.robot_radius_m + self.safety_margin_m,
            wall_margin_m: self.robot_radius_m + self.safety_margin_m,
            time_horizon_s: self.time_horizon_s,
            obstacle_time_horizon_s: self.obstacle_time_horizon_s,
            time_step_s: period_s,
            max_speed_mps: self.linear_mps,
            arena_side_m: self.arena_side_m,
        }
    }
}

/// What one ORCA solve needs besides the robots: distances, horizons, speed, the room.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrcaGeometry {
    /// Two robot centres closer than this collide (RVO2's `radius_ + other->radius_`), m.
    pub combined_radius_m: f64,
    /// A centre closer than this to a wall collides with it (RVO2's agent radius against
    /// obstacles), m.
    pub wall_margin_m: f64,
    /// Time horizon for robots (s).
    pub time_horizon_s: f64,
    /// Time horizon for walls (s).
    pub obstacle_time_horizon_s: f64,
    /// RVO2's simulation time step: the horizon of an existing collision (s).
    pub time_step_s: f64,
    /// The largest speed allowed (the linear program's circle), m/s.
    pub max_speed_mps: f64,
    /// Side of the `[0, side]²` room (m).
    pub arena_side_m: f64,
}

/// A half-plane of velocities: those on the left of `direction` (a unit vector) through
/// `point`, boundary included (RVO2's `Line`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrcaLine {
    /// A point of the boundary (m/s).
    pub point: [f64; 2],
    /// The boundary's unit direction; permitted velocities lie on its left.
    pub direction: [f64; 2],
}

/// A robot as ORCA sees it: where it is, how fast it goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrcaAgent {
    /// Arena position (m).
    pub position: [f64; 2],
    /// Velocity (m/s).
    pub velocity: [f64; 2],
}

// ----------------------------------------------------------------------------- 2-D vectors

#[derive(Clone, Copy, Debug, PartialEq)]
struct V2 {
    x: f64,
    y: f64,
}

impl V2 {
    const ZERO: V2 = V2 { x: 0.0, y: 0.0 };

    fn new(x: f64, y: f64) -> Self {
        V2 { x, y }
    }

    fn of(a: [f64; 2]) -> Self {
        V2 { x: a[0], y: a[1] }
    }

    fn arr(self) -> [f64; 2] {
        [self.x, self.y]
    }

    fn dot(self, o: V2) -> f64 {
        self.x * o.x + self.y * o.y
    }

    fn abs_sq(self) -> f64 {
        self.dot(self)
    }

    fn abs(self) -> f64 {
        self.abs_sq().sqrt()
    }

    /// RVO2's `det`: the z of the cross product.
    fn det(self, o: V2) -> f64 {
        self.x * o.y - self.y * o.x
    }

    fn normalize(self) -> V2 {
        self * (1.0 / self.abs())
    }

    /// Rotated a quarter turn counter-clockwise.
    fn perp(self) -> V2 {
        V2::new(-self.y, self.x)
    }
}

impl std::ops::Add for V2 {
    type Output = V2;
    fn add(self, o: V2) -> V2 {
        V2::new(self.x + o.x, self.y + o.y)
    }
}

impl std::ops::Sub for V2 {
    type Output = V2;
    fn sub(self, o: V2) -> V2 {
        V2::new(self.x - o.x, self.y - o.y)
    }
}

impl std::ops::Neg for V2 {
    type Output = V2;
    fn neg(self) -> V2 {
        V2::new(-self.x, -self.y)
    }
}

impl std::ops::Mul<f64> for V2 {
    type Output = V2;
    fn mul(self, s: f64) -> V2 {
        V2::new(self.x * s, self.y * s)
    }
}

#[derive(Clone, Copy, Debug)]
struct Line {
    point: V2,
    direction: V2,
}

impl From<Line> for OrcaLine {
    fn from(l: Line) -> Self {
        OrcaLine {
            point: l.point.arr(),
            direction: l.direction.arr(),
        }
    }
}

// ------------------------------------------------------------------------ the ORCA lines

/// The walls' lines for an agent at `position` moving at `velocity`: RVO2's obstacle lines of the
/// room `[0, side]²` (the polygon (0,0) → (0,side) → (side,side) → (side,0), clockwise: the
/// outside is solid, every corner non-convex), one per wall the agent is inside of, in that
/// edge order.
pub fn wall_lines(position: [f64; 2], geometry: &OrcaGeometry) -> Vec<OrcaLine> {
    room_lines(V2::of(position), geometry, false)
        .into_iter()
        .map(OrcaLine::from)
        .collect()
}

/// With `escape`, a wall the agent is within the margin of gives the line of the general case
/// too, `v·n ≤ (d − margin)/τ < 0` (get out), instead of RVO2's `v·n ≤ 0` (go no deeper).
fn room_lines(position: V2, g: &OrcaGeometry, escape: bool) -> Vec<Line> {
    let s = g.arena_side_m;
    let corners = [
        V2::new(0.0, 0.0),
        V2::new(0.0, s),
        V2::new(s, s),
        V2::new(s, 0.0),
    ];
    let margin = g.wall_margin_m;
    let inv_tau = 1.0 / g.obstacle_time_horizon_s;
    let mut lines: Vec<Line> = Vec::with_capacity(4);
    for i in 0..corners.len() {
        let (left, right) = (corners[i], corners[(i + 1) % corners.len()]);
        let edge = right - left;
        let from_left = position - left;
        // Behind the edge (outside the room through this wall): no constraint (RVO2 only
        // considers obstacle edges the agent is on the free side of).
        if from_left.det(edge) < 0.0 {
            continue;
        }
        let relative_left = left - position;
        let relative_right = right - position;
        // RVO2's "already covered by an earlier obstacle line" test.
        let covered = lines.iter().any(|line| {
            (relative_left * inv_tau - line.point).det(line.direction) >= margin * inv_tau - 1e-5
                && (relative_right * inv_tau - line.point).det(line.direction)
                    >= margin * inv_tau - 1e-5
        });
        if covered {
            continue;
        }
        let unit = edge.normalize();
        let s_along = from_left.dot(edge) / edge.abs_sq();
        let dist_line_sq = (edge * s_along - from_left).abs_sq();
        let margin_sq = margin * margin;
        let direction = -unit;
        if (0.0..=1.0).contains(&s_along) && dist_line_sq <= margin_sq && !escape {
            // In collision with the wall: forbid only going deeper.
            lines.push(Line {
                point: V2::ZERO,
                direction,
            });
            continue;
        }
        if !(0.0..=1.0).contains(&s_along) && dist_line_sq <= margin_sq {
            // Past the wall's end, within the margin of its line (outside the room through the
            // adjacent wall): RVO2 leaves a non-convex corner's collision and shadow to the
            // other wall.
            continue;
        }
        // Both legs of a non-convex edge extend the cut-off segment: the boundary is the wall
        // shifted towards the agent by the margin, scaled by 1/τ.
        lines.push(Line {
            point: relative_left * inv_tau + direction.perp() * (margin * inv_tau),
            direction,
        });
    }
    lines
}

/// RVO2's ORCA line of `me` for `other`, with share `share_outside` of `u` when the relative
/// velocity is outside the truncated velocity obstacle (RVO2: ½; dodgy_2d: 1) and ½ inside.
fn agent_line(me: &OrcaAgent, other: &OrcaAgent, g: &OrcaGeometry, share_outside: f64) -> Line {
    let position = V2::of(me.position);
    let velocity = V2::of(me.velocity);
    let relative_position = V2::of(other.position) - position;
    let relative_velocity = velocity - V2::of(other.velocity);
    let dist_sq = relative_position.abs_sq();
    let combined_radius = g.combined_radius_m;
    let combined_radius_sq = combined_radius * combined_radius;
    let inv_tau = 1.0 / g.time_horizon_s;
    let (direction, u, inside) = if dist_sq > combined_radius_sq {
        // No collision. w: from the cut-off circle's centre to the relative velocity.
        let w = relative_velocity - relative_position * inv_tau;
        let w_length_sq = w.abs_sq();
        let dot1 = w.dot(relative_position);
        if dot1 < 0.0 && dot1 * dot1 > combined_radius_sq * w_length_sq {
            // Project on the cut-off circle.
            let w_length = w_length_sq.sqrt();
            let unit_w = w * (1.0 / w_length);
            (
                V2::new(unit_w.y, -unit_w.x),
                unit_w * (combined_radius * inv_tau - w_length),
                w_length < combined_radius * inv_tau,
            )
        } else {
            // Project on the nearer leg.
            let leg = (dist_sq - combined_radius_sq).sqrt();
            let direction = if relative_position.det(w) > 0.0 {
                // Left leg.
                V2::new(
                    relative_position.x * leg - relative_position.y * combined_radius,
                    relative_position.x * combined_radius + relative_position.y * leg,
                ) * (1.0 / dist_sq)
            } else {
                // Right leg.
                -V2::new(
                    relative_position.x * leg + relative_position.y * combined_radius,
                    -relative_position.x * combined_radius + relative_position.y * leg,
                ) * (1.0 / dist_sq)
            };
            let dot2 = relative_velocity.dot(direction);
            let u = direction * dot2 - relative_velocity;
            // Inside the cone: on the right of the left leg, on the left of the right leg,
            // i.e. on the right of the line's direction, as dodgy_2d decides it.
            (direction, u, relative_velocity.det(direction) >= 0.0)
        }
    } else {
        // Collision: project on the cut-off circle of one time step.
        let inv_step = 1.0 / g.time_step_s;
        let w = relative_velocity - relative_position * inv_step;
        let w_length = w.abs();
        let unit_w = if w_length > 0.0 {
            w * (1.0 / w_length)
        } else if dist_sq > 0.0 {
            // RVO2 divides by zero here: push straight away from the other robot.
            -relative_position.normalize()
        } else {
            V2::new(1.0, 0.0)
        };
        (
            V2::new(unit_w.y, -unit_w.x),
            unit_w * (combined_radius * inv_step - w_length),
            true,
        )
    };
    let share = if inside { 0.5 } else { share_outside };
    Line {
        point: velocity + u * share,
        direction,
    }
}

// ------------------------------------------------------------------ RVO2's linear programs

/// RVO2's `linearProgram1`: the best point on line `line_no` within `radius` and the lines
/// before it; `None` if there is none.
fn linear_program1(
    lines: &[Line],
    line_no: usize,
    radius: f64,
    opt: V2,
    direction_opt: bool,
) -> Option<V2> {
    let line = lines[line_no];
    let dot = line.point.dot(line.direction);
    let discriminant = dot * dot + radius * radius - line.point.abs_sq();
    if discriminant < 0.0 {
        // The max-speed circle fully invalidates the line.
        return None;
    }
    let sqrt_discriminant = discriminant.sqrt();
    let mut t_left = -dot - sqrt_discriminant;
    let mut t_right = -dot + sqrt_discriminant;
    for other in &lines[..line_no] {
        let denominator = line.direction.det(other.direction);
        let numerator = other.direction.det(line.point - other.point);
        if denominator.abs() <= RVO_EPSILON {
            // Parallel lines.
            if numerator < 0.0 {
                return None;
            }
            continue;
        }
        let t = numerator / denominator;
        if denominator >= 0.0 {
            t_right = t_right.min(t);
        } else {
            t_left = t_left.max(t);
        }
        if t_left > t_right {
            return None;
        }
    }
    let t = if direction_opt {
        if opt.dot(line.direction) > 0.0 {
            t_right
        } else {
            t_left
        }
    } else {
        let t = line.direction.dot(opt - line.point);
        if t < t_left {
            t_left
        } else if t > t_right {
            t_right
        } else {
            t
        }
    };
    Some(line.point + line.direction * t)
}

/// RVO2's `linearProgram2`: the point nearest `opt` (or farthest along the unit `opt` with
/// `direction_opt`) within `radius` and every line. Returns the result and the number of lines
/// satisfied: `lines.len()` if feasible, else the index of the line that failed (the result then
/// satisfies the lines before it).
fn linear_program2(lines: &[Line], radius: f64, opt: V2, direction_opt: bool) -> (V2, usize) {
    let mut result = if direction_opt {
        opt * radius
    } else if opt.abs_sq() > radius * radius {
        opt.normalize() * radius
    } else {
        opt
    };
    for i in 0..lines.len() {
        if lines[i].direction.det(lines[i].point - result) > 0.0 {
            // The result violates line i.
            match linear_program1(lines, i, radius, opt, direction_opt) {
                Some(r) => result = r,
                None => return (result, i),
            }
        }
    }
    (result, lines.len())
}

/// RVO2's `linearProgram3`: when the lines from `begin` on cannot all hold, the velocity that
/// violates the worst of the non-rigid ones (those from `rigid` on) least, keeping the first
/// `rigid` (the walls) satisfied.
fn linear_program3(lines: &[Line], rigid: usize, begin: usize, radius: f64, mut result: V2) -> V2 {
    let mut distance = 0.0;
    for i in begin..lines.len() {
        if lines[i].direction.det(lines[i].point - result) > distance {
            // The result violates line i more than the current penetration.
            let mut projected: Vec<Line> = lines[..rigid].to_vec();
            for j in rigid..i {
                let determinant = lines[i].direction.det(lines[j].direction);
                let point = if determinant.abs() <= RVO_EPSILON {
                    if lines[i].direction.dot(lines[j].direction) > 0.0 {
                        // Same direction.
                        continue;
                    }
                    (lines[i].point + lines[j].point) * 0.5
                } else {
                    lines[i].point
                        + lines[i].direction
                            * (lines[j].direction.det(lines[i].point - lines[j].point)
                                / determinant)
                };
                projected.push(Line {
                    point,
                    direction: (lines[j].direction - lines[i].direction).normalize(),
                });
            }
            let previous = result;
            let (r, satisfied) = linear_program2(
                &projected,
                radius,
                V2::new(-lines[i].direction.y, lines[i].direction.x),
                true,
            );
            // Fails only by rounding: the result is by definition feasible; keep the old one.
            result = if satisfied < projected.len() {
                previous
            } else {
                r
            };
            distance = lines[i].direction.det(lines[i].point - result);
        }
    }
    result
}

// ---------------------------------------------------------------------- the ORCA velocity

/// ORCA's new velocity for `me`: RVO2's `computeNewVelocity` with the room's walls
/// ([`wall_lines`], rigid) then one line per robot of `others` in the given order, solved for the
/// velocity of at most `geometry.max_speed_mps` nearest `preferred` (linear program 2, then 3 if
/// the robots' lines cannot all hold).
pub fn orca_velocity(
    me: &OrcaAgent,
    others: &[OrcaAgent],
    preferred: [f64; 2],
    geometry: &OrcaGeometry,
) -> [f64; 2] {
    orca_velocity_with_share(me, others, preferred, geometry, 0.5)
}

/// [`orca_velocity`] with the share of `u` taken when the relative velocity is outside the
/// truncated velocity obstacle (RVO2: ½; 1 reproduces dodgy_2d).
pub(crate) fn orca_velocity_with_share(
    me: &OrcaAgent,
    others: &[OrcaAgent],
    preferred: [f64; 2],
    geometry: &OrcaGeometry,
    share_outside: f64,
) -> [f64; 2] {
    let mut lines = room_lines(V2::of(me.position), geometry, false);
    let rigid = lines.len();
    lines.extend(
        others
            .iter()
            .map(|o| agent_line(me, o, geometry, share_outside)),
    );
    let radius = geometry.max_speed_mps;
    let (result, satisfied) = linear_program2(&lines, radius, V2::of(preferred), false);
    let result = if satisfied < lines.len() {
        linear_program3(&lines, rigid, satisfied, radius, result)
    } else {
        result
    };
    result.arr()
}

/// Directions tried, evenly spaced, when no full-speed velocity satisfies every line.
const FALLBACK_DIRECTIONS: usize = 720;

/// The velocity of exactly `geometry.max_speed_mps` for `me` that the ORCA lines (the walls' and
/// the robots' of [`orca_velocity`]) permit, nearest in direction to `preferred_rad`; if no
/// velocity of that speed satisfies every line, the one that violates the worst line least.
/// `None` only for a maximum speed of 0.
///
/// A robot that cannot slow down has only the circle of that speed to choose from: each line
/// `s·cos(θ − φ) ≥ c` (`φ` its inward normal's angle, `c` its offset along it) permits an arc
/// of it — all of it, none of it, or the directions within `acos(c / s)` of `φ`. The answer is
/// the preferred direction if every arc holds it, else the nearest arc end that every arc holds
/// (ties: the first line's, its counter-clockwise end first). With no such direction (an empty
/// intersection), the least violation — linear program 3's criterion, on the circle — is
/// searched among 720 directions, `preferred_rad + k·0.5°` for k = 0, 1, −1, 2, −2, … (ties: the
/// first, the nearest the preferred direction).
pub fn full_speed_velocity(
    me: &OrcaAgent,
    others: &[OrcaAgent],
    preferred_rad: f64,
    geometry: &OrcaGeometry,
) -> Option<[f64; 2]> {
    let speed = geometry.max_speed_mps;
    if speed.is_nan() || speed <= 0.0 {
        return None;
    }
    let mut lines = room_lines(V2::of(me.position), geometry, true);
    lines.extend(others.iter().map(|o| agent_line(me, o, geometry, 0.5)));
    let at = |theta: f64| {
        let (sin, cos) = theta.sin_cos();
        V2::new(speed * cos, speed * sin)
    };
    // How far velocity v is on the forbidden side of the worst line (≤ 0: permitted).
    let violation = |v: V2| {
        lines
            .iter()
            .map(|l| l.direction.det(l.point - v))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mut candidates = vec![preferred_rad];
    for l in &lines {
        let n = l.direction.perp();
        let ratio = l.point.dot(n) / speed;
        if (-1.0..=1.0).contains(&ratio) {
            let (phi, half_arc) = (n.y.atan2(n.x), ratio.acos());
            candidates.push(wrap_angle_rad(phi + half_arc));
            candidates.push(wrap_angle_rad(phi - half_arc));
        }
    }
    let mut best: Option<(f64, f64)> = None;
    for theta in candidates {
        let gap = wrap_angle_rad(theta - preferred_rad).abs();
        if best.is_none_or(|(_, g)| gap < g) && violation(at(theta)) <= 1e-12 {
            best = Some((theta, gap));
        }
    }
    let theta = match best {
        Some((theta, _)) => theta,
        None => {
            let step = std::f64::consts::TAU / FALLBACK_DIRECTIONS as f64;
            let mut least = (preferred_rad, f64::INFINITY);
            for k in 0..FALLBACK_DIRECTIONS {
                let offset = k.div_ceil(2) as f64 * if k % 2 == 1 { step } else { -step };
                let theta = preferred_rad + offset;
                let v = violation(at(theta));
                if v < least.1 {
                    least = (theta, v);
                }
            }
            least.0
        }
    };
    Some(at(theta).arr())
}

/// Every ORCA line of `me` (the walls', then one per robot of `others`), for inspection.
pub fn orca_lines(me: &OrcaAgent, others: &[OrcaAgent], geometry: &OrcaGeometry) -> Vec<OrcaLine> {
    let mut lines = room_lines(V2::of(me.position), geometry, false);
    lines.extend(others.iter().map(|o| agent_line(me, o, geometry, 0.5)));
    lines.into_iter().map(OrcaLine::from).collect()
}

// ------------------------------------------------------------ estimation and the action map

/// The tick period an observation implies: its stamp is `tick · period`, so `stamp / tick`;
/// `None` at tick 0 or for a stamp that is not finite and positive.
pub fn period_from_stamp(tick: u64, stamp_s: f64) -> Option<f64> {
    (tick > 0 && stamp_s.is_finite() && stamp_s > 0.0).then(|| stamp_s / tick as f64)
}

/// Velocities of the robots of `poses` (self at `self_index`), by matching them with `previous`
/// — the previous tick's list with its own self index — or every one zero without it.
///
/// Each other pose is matched to the nearest previous pose but the previous self (the first of
/// equally near ones); the own pose to the previous self. A velocity is the displacement over
/// `period_s`, or zero when the displacement exceeds `max_speed_mps · period_s` (no match).
pub fn estimate_velocities(
    previous: Option<(&[Pose2], usize)>,
    poses: &[Pose2],
    self_index: usize,
    period_s: f64,
    max_speed_mps: f64,
) -> Vec<[f64; 2]> {
    let Some((previous, previous_self)) = previous else {
        return vec![[0.0; 2]; poses.len()];
    };
    let gate = max_speed_mps * period_s;
    let velocity = |now: &Pose2, then: &Pose2| {
        let (dx, dy) = (now.x_m - then.x_m, now.y_m - then.y_m);
        if dx.hypot(dy) <= gate {
            [dx / period_s, dy / period_s]
        } else {
            [0.0; 2]
        }
    };
    poses
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            if i == self_index {
                return previous
                    .get(previous_self)
                    .map_or([0.0; 2], |then| velocity(pose, then));
            }
            previous
                .iter()
                .enumerate()
                .filter(|&(k, _)| k != previous_self)
                .map(|(_, then)| (pose.distance_m(then), then))
                .fold(None, |best: Option<(f64, &Pose2)>, (d, then)| match best {
                    Some((bd, _)) if bd <= d => best,
                    _ => Some((d, then)),
                })
                .map_or([0.0; 2], |(_, then)| velocity(pose, then))
        })
        .collect()
}

/// The action (index into `[−turn, 0, +turn]`) whose heading after one tick,
/// `heading + ω·period`, is nearest in angle to `velocity`'s direction; ties go to straight,
/// then left (`+turn`), then right. A velocity shorter than 1e-9 m/s has no direction: straight.
pub fn action_for_velocity(
    heading_rad: f64,
    velocity: [f64; 2],
    turn_radps: f64,
    period_s: f64,
) -> usize {
    let [vx, vy] = velocity;
    let speed = vx.hypot(vy);
    if speed.is_nan() || speed <= 1e-9 {
        return STRAIGHT;
    }
    let target = vy.atan2(vx);
    let mut best = (STRAIGHT, f64::INFINITY);
    for index in [STRAIGHT, 2, 0] {
        let omega = action_angular_radps_with(index, turn_radps).unwrap_or(0.0);
        let gap = wrap_angle_rad(heading_rad + omega * period_s - target).abs();
        if gap < best.1 {
            best = (index, gap);
        }
    }
    best.0
}

// ----------------------------------------------------------------------------- the policy

/// One tick's observation, as the ORCA policy uses it.
#[derive(Clone, Copy, Debug)]
pub struct OrcaInput<'a> {
    /// The observation's tick.
    pub tick: u64,
    /// Its episode (a change resets the policy: the odometry restarted, the robots respawned).
    pub episode: u32,
    /// Its stamp in seconds (`tick · period`): the period is read from it.
    pub stamp_s: f64,
    /// Odometry pose (the robot's odom frame).
    pub odom: Pose2,
    /// Lidar ranges (m), ray `i` at `i`° from the heading.
    pub scan: &'a [f32],
    /// Every robot's arena pose, anonymous and shuffled.
    pub poses: &'a [Pose2],
}

/// What an [`OrcaPolicy`] decided, and from what.
#[derive(Clone, Debug, PartialEq)]
pub struct OrcaDecision {
    /// The action index (0: `−turn`, 1: straight, 2: `+turn`).
    pub action: usize,
    /// Its angular speed (rad/s).
    pub angular_radps: f64,
    /// The linear speed commanded (m/s).
    pub linear_mps: f64,
    /// Index of the own pose in the received list.
    pub self_index: usize,
    /// The period used (s).
    pub period_s: f64,
    /// The preferred velocity: straight ahead at the linear speed (m/s).
    pub preferred_velocity: [f64; 2],
    /// The own velocity estimated (m/s).
    pub own_velocity: [f64; 2],
    /// RVO2's ORCA velocity, of at most the linear speed (m/s).
    pub orca_velocity: [f64; 2],
    /// The velocity the action approximates (m/s): with [`OrcaConfig::full_speed`] the permitted
    /// one of full speed nearest the heading, if any; else [`Self::orca_velocity`].
    pub steering_velocity: [f64; 2],
    /// Other robots within the neighbour distance (one ORCA line each).
    pub neighbours: usize,
}

#[derive(Clone, Debug)]
struct Previous {
    tick: u64,
    poses: Vec<Pose2>,
    self_index: usize,
}

/// The ORCA baseline: self-identification, velocity estimation from consecutive pose lists,
/// ORCA against the walls and the other robots, and the nearest of the three actions. See the
/// module docs.
#[derive(Clone, Debug)]
pub struct OrcaPolicy {
    config: OrcaConfig,
    identifier: SelfIdentifier,
    previous: Option<Previous>,
    episode: Option<u32>,
}

impl OrcaPolicy {
    /// A policy with `config` (checked).
    pub fn new(config: OrcaConfig) -> Result<Self, OrcaConfigError> {
        config.validate()?;
        let identify = IdentifyConfig {
            arena_side_m: config.arena_side_m,
            robot_radius_m: config.robot_radius_m,
            ..IdentifyConfig::default()
        };
        Ok(Self {
            config,
            identifier: SelfIdentifier::new(identify),
            previous: None,
            episode: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &OrcaConfig {
        &self.config
    }

    /// Forgets the past: the next call bootstraps its self-identification and estimates every
    /// velocity as zero.
    pub fn reset(&mut self) {
        self.identifier.reset();
        self.previous = None;
    }

    /// The decision for one tick's observation. An identification error leaves the policy as it
    /// was before the call.
    pub fn decide(&mut self, input: &OrcaInput<'_>) -> Result<OrcaDecision, IdentifyError> {
        if self.episode.is_some_and(|e| e != input.episode) {
            self.reset();
        }
        let me = self
            .identifier
            .identify(input.odom, input.scan, input.poses)?;
        self.episode = Some(input.episode);
        let config = &self.config;
        let period_s =
            period_from_stamp(input.tick, input.stamp_s).unwrap_or(config.default_period_s);
        let previous = self
            .previous
            .as_ref()
            .filter(|p| p.tick.checked_add(1) == Some(input.tick))
            .map(|p| (p.poses.as_slice(), p.self_index));
        let velocities = estimate_velocities(
            previous,
            input.poses,
            me.self_index,
            period_s,
            config.max_match_speed_mps,
        );
        let own = me.self_pose;
        let distance_sq = |p: &Pose2| (p.x_m - own.x_m).powi(2) + (p.y_m - own.y_m).powi(2);
        let mut others: Vec<(f64, OrcaAgent)> = input
            .poses
            .iter()
            .zip(&velocities)
            .enumerate()
            .filter(|&(i, _)| i != me.self_index)
            .map(|(_, (p, v))| {
                (
                    distance_sq(p),
                    OrcaAgent {
                        position: [p.x_m, p.y_m],
                        velocity: *v,
                    },
                )
            })
            .filter(|(d2, _)| d2.sqrt() < config.neighbor_dist_m)
            .collect();
        // Nearest first (as RVO2 orders its neighbours), then by position: independent of the
        // list's shuffled order.
        others.sort_by(|(da, a), (db, b)| {
            da.total_cmp(db)
                .then(a.position[0].total_cmp(&b.position[0]))
                .then(a.position[1].total_cmp(&b.position[1]))
        });
        let others: Vec<OrcaAgent> = others.into_iter().map(|(_, a)| a).collect();
        let me_agent = OrcaAgent {
            position: [own.x_m, own.y_m],
            velocity: velocities[me.self_index],
        };
        let (sin, cos) = own.heading_rad.sin_cos();
        let preferred = [config.linear_mps * cos, config.linear_mps * sin];
        let geometry = config.geometry(period_s);
        let orca = orca_velocity(&me_agent, &others, preferred, &geometry);
        let steering = if config.full_speed {
            full_speed_velocity(&me_agent, &others, own.heading_rad, &geometry).unwrap_or(orca)
        } else {
            orca
        };
        let action = action_for_velocity(own.heading_rad, steering, config.turn_radps, period_s);
        debug_assert!(action < N_ACTIONS);
        self.previous = Some(Previous {
            tick: input.tick,
            poses: input.poses.to_vec(),
            self_index: me.self_index,
        });
        Ok(OrcaDecision {
            action,
            angular_radps: action_angular_radps_with(action, config.turn_radps).unwrap_or(0.0),
            linear_mps: config.linear_mps,
            self_index: me.self_index,
            period_s,
            preferred_velocity: preferred,
            own_velocity: me_agent.velocity,
            orca_velocity: orca,
            steering_velocity: steering,
            neighbours: others.len(),
        })
    }
}

#[cfg(test)]
mod tests;
