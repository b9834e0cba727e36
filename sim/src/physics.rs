//! The rapier2d side of the world: static walls, one dynamic ball per robot, contact queries.
//!
//! Rapier works in `f32` with glam types; everything leaving this file is `f64`. Robots are
//! dynamic bodies whose velocity is overwritten before every substep (kinematic bodies would
//! tunnel through the walls), with zero friction and restitution so that only the wheels, never
//! a rubbing wall, turn a robot.

use rapier2d::math::{Pose, Rotation};
use rapier2d::prelude::{ColliderBuilder, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle, Vector};

use crate::config::SimConfig;
use crate::distance;
use crate::events::Body;
use crate::pose::Pose2;

/// Thickness of the wall cuboids, laid outside the square so their inner faces are at 0 and side.
const WALL_THICKNESS_M: f64 = 1.0;

/// `Collider::user_data` of a wall; a robot's is its index.
const WALL_USER_DATA: u128 = u128::MAX;

/// Two colliders touch when a contact point is at most this far apart (negative = penetrating).
/// Rapier also keeps speculative points up to its prediction distance (2 cm), which are not
/// contacts.
pub(crate) const CONTACT_TOLERANCE_M: f32 = 1e-3;

/// Rapier solver substeps per physics substep.
const SOLVER_ITERATIONS: usize = 1;

/// Mass of a Burger (about 1 kg), spread over its disc.
const ROBOT_MASS_KG: f64 = 1.0;

/// Pose and velocity of a robot's body, in the arena frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BodyState {
    pub x_m: f64,
    pub y_m: f64,
    /// Unit heading vector.
    pub cos: f64,
    pub sin: f64,
    pub linvel_mps: [f64; 2],
    pub angvel_radps: f64,
}

impl BodyState {
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.x_m, self.y_m, self.sin.atan2(self.cos))
    }
}

/// The rapier world and the handle of each robot's body.
pub(crate) struct Physics {
    world: PhysicsWorld,
    robots: Vec<RigidBodyHandle>,
    /// Length of one rapier solver substep, over which it integrates a rotation.
    solver_step_secs: f64,
    /// See [`Physics::step`]; `None`: rapier steps every substep.
    shortcut: Option<Shortcut>,
    /// Substeps taken by rapier and by the shortcut.
    counts: SubstepCounts,
}

/// How many physics substeps rapier took, and how many the contact-free shortcut took.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SubstepCounts {
    /// Substeps stepped by rapier.
    pub rapier: u64,
    /// Contact-free substeps integrated without a rapier step.
    pub shortcut: u64,
}

/// What [`Physics::step`] needs to know that a substep is free of contacts.
#[derive(Clone, Copy, Debug)]
struct Shortcut {
    side_m: f64,
    radius_m: f64,
    /// Two colliders farther apart than this plus what they can travel in the substep
    /// cannot produce a contact point in it: twice rapier's prediction distance.
    gap_m: f64,
    substep_secs: f64,
}

/// The body yaw rate that makes rapier turn a body by exactly `angvel_radps · h` per solver
/// substep of length `h`.
///
/// Rapier integrates a rotation linearised: `(cos, sin) += ω·h·(−sin, cos)`, renormalised,
/// which turns by `atan(ω·h)` instead of `ω·h` (−1.5·10⁻⁶ rad per 1/30 s substep at
/// 0.5 rad/s, a drift the odometry would see). Asking for `tan(ω·h)/h` cancels it; a contact
/// cannot change it (frictionless discs take no torque).
fn rapier_angvel(angvel_radps: f64, h_secs: f64) -> f64 {
    (angvel_radps * h_secs).tan() / h_secs
}

/// Inverse of [`rapier_angvel`]: the yaw rate a body of rapier angular velocity `angvel` turns at.
fn turned_angvel(angvel: f64, h_secs: f64) -> f64 {
    (angvel * h_secs).atan() / h_secs
}

fn rapier_pose(pose: &Pose2) -> Pose {
    Pose::from_parts(
        Vector::new(pose.x_m as f32, pose.y_m as f32),
        Rotation::new(pose.heading_rad as f32),
    )
}

impl Physics {
    pub fn new(config: &SimConfig, spawn: &[Pose2]) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = (1.0 / f64::from(config.physics_hz)) as f32;
        // Recycling keeps a pair's manifold (and its distances) from an earlier substep while the
        // pair moved less than a few cm, which would make contact onsets late or missed.
        world.integration_parameters.contact_recycling = false;
        // One solver substep per physics substep: the robots' velocities are imposed, so the
        // extra substeps only refine contact impulses (a disc against a wall or a disc needs no
        // more), and each costs a solver pass (see the `sim_step` bench).
        world.integration_parameters.num_solver_iterations = SOLVER_ITERATIONS;

        let side = config.arena_side_m;
        let half_t = 0.5 * WALL_THICKNESS_M;
        let long = 0.5 * side + WALL_THICKNESS_M;
        for (cx, cy, hx, hy) in [
            (-half_t, 0.5 * side, half_t, long),
            (side + half_t, 0.5 * side, half_t, long),
            (0.5 * side, -half_t, long, half_t),
            (0.5 * side, side + half_t, long, half_t),
        ] {
            world.insert_collider(
                ColliderBuilder::cuboid(hx as f32, hy as f32)
                    .translation(Vector::new(cx as f32, cy as f32))
                    .friction(0.0)
                    .restitution(0.0)
                    .user_data(WALL_USER_DATA),
                None,
            );
        }

        let radius = config.robot_radius_m;
        let density = ROBOT_MASS_KG / (std::f64::consts::PI * radius * radius);
        let robots = spawn
            .iter()
            .enumerate()
            .map(|(index, pose)| {
                let (body, _) = world.insert(
                    RigidBodyBuilder::dynamic()
                        .pose(rapier_pose(pose))
                        .can_sleep(false),
                    ColliderBuilder::ball(radius as f32)
                        .density(density as f32)
                        .friction(0.0)
                        .restitution(0.0)
                        .user_data(index as u128),
                );
                body
            })
            .collect();
        let solver_step_secs =
            f64::from(world.integration_parameters.dt) / SOLVER_ITERATIONS as f64;
        let shortcut = config.contact_free_shortcut.then(|| Shortcut {
            side_m: side,
            radius_m: radius,
            gap_m: 2.0 * f64::from(world.integration_parameters.prediction_distance()),
            substep_secs: f64::from(world.integration_parameters.dt),
        });
        Self {
            world,
            robots,
            solver_step_secs,
            shortcut,
            counts: SubstepCounts::default(),
        }
    }

    pub fn body_state(&self, robot: usize) -> BodyState {
        let body = &self.world.bodies[self.robots[robot]];
        let translation = body.translation();
        let rotation = body.rotation();
        let (cos, sin) = (f64::from(rotation.cos()), f64::from(rotation.sin()));
        // Rapier renormalises its rotations in f32; renormalise in f64 for clean trigonometry.
        let norm = cos.hypot(sin);
        let linvel = body.linvel();
        BodyState {
            x_m: f64::from(translation.x),
            y_m: f64::from(translation.y),
            cos: cos / norm,
            sin: sin / norm,
            linvel_mps: [f64::from(linvel.x), f64::from(linvel.y)],
            angvel_radps: turned_angvel(f64::from(body.angvel()), self.solver_step_secs),
        }
    }

    /// Sets the velocity a robot moves with during the next substep.
    pub fn set_velocity(&mut self, robot: usize, linvel_mps: [f64; 2], angvel_radps: f64) {
        // `+ 0.0` turns a −0.0 into +0.0, as rapier's solver does when it writes velocities
        // back; rapier's setters ignore a value equal to the stored one, and −0.0 == +0.0, so
        // a −0.0 given here would survive a shortcut substep but not a rapier step.
        let f32_of = |v: f64| v as f32 + 0.0;
        let body = &mut self.world.bodies[self.robots[robot]];
        body.set_linvel(
            Vector::new(f32_of(linvel_mps[0]), f32_of(linvel_mps[1])),
            true,
        );
        body.set_angvel(
            f32_of(rapier_angvel(angvel_radps, self.solver_step_secs)),
            true,
        );
    }

    /// Moves a robot instantly and stops it.
    pub fn teleport(&mut self, robot: usize, pose: &Pose2) {
        let body = &mut self.world.bodies[self.robots[robot]];
        body.set_position(rapier_pose(pose), true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(0.0, true);
    }

    /// One physics substep. Returns `false` if it was taken without rapier: the narrow phase
    /// is then stale and [`for_each_contact`](Self::for_each_contact) must not be asked.
    ///
    /// When, at the start of the substep, every gap between a robot and a wall or between two
    /// robots exceeds twice rapier's prediction distance plus what the bodies can travel in
    /// the substep, rapier would find no contact point and build no constraint: its step would
    /// only integrate the imposed velocities. The bodies are then moved here with the very
    /// arithmetic of rapier's solver (`integrate_linearized`: f32, the same operations in the
    /// same order), which `contact_free_shortcut_is_bit_identical_to_rapier_every_substep` checks
    /// (4 robots, 3 000 ticks with contacts). Rapier sees the moves as user changes at its next
    /// step.
    ///
    /// # Performance
    /// A rapier step is most of the cost of a tick and the robots are rarely near contact
    /// (the reflex keeps them ≥ 0.12 m from what they face), so most substeps take the
    /// shortcut (see the `sim_step` bench).
    pub fn step(&mut self) -> bool {
        if self.shortcut.is_some_and(|s| self.contact_free(&s)) {
            self.integrate_free();
            self.counts.shortcut += 1;
            false
        } else {
            self.world.step();
            self.counts.rapier += 1;
            true
        }
    }

    /// Substeps so far, by who took them.
    pub fn counts(&self) -> SubstepCounts {
        self.counts
    }

    fn contact_free(&self, s: &Shortcut) -> bool {
        let body = |handle: RigidBodyHandle| {
            let body = &self.world.bodies[handle];
            let t = body.translation();
            let travel_m = f64::from(body.linvel().length()) * s.substep_secs;
            ([f64::from(t.x), f64::from(t.y)], travel_m)
        };
        let walls_clear = self.robots.iter().all(|&handle| {
            let ([x, y], travel_m) = body(handle);
            let wall_m = x.min(y).min(s.side_m - x).min(s.side_m - y) - s.radius_m;
            wall_m > s.gap_m + travel_m
        });
        walls_clear
            && self.robots.iter().enumerate().all(|(i, &first)| {
                let (a, travel_a) = body(first);
                self.robots[i + 1..].iter().all(|&second| {
                    let (b, travel_b) = body(second);
                    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
                    let needed_m = s.gap_m + travel_a + travel_b;
                    distance::beyond(dx, dy, 2.0 * s.radius_m + needed_m)
                        .unwrap_or_else(|| dx.hypot(dy) - 2.0 * s.radius_m > needed_m)
                })
            })
    }

    /// Rapier's integration of a free dynamic body, for every robot (see [`Physics::step`]).
    fn integrate_free(&mut self) {
        let h = self.world.integration_parameters.dt / SOLVER_ITERATIONS as f32;
        for &handle in &self.robots {
            let body = &mut self.world.bodies[handle];
            // The solver's velocity: the body's (never −0.0, see `set_velocity`), no forces.
            let linvel = body.linvel();
            let angvel = body.angvel();
            let mut translation = body.translation();
            let mut rotation = *body.rotation();
            for _ in 0..SOLVER_ITERATIONS {
                let dang = angvel * h;
                let new_cos = rotation.re - dang * rotation.im;
                let new_sin = rotation.im + dang * rotation.re;
                rotation = Rotation::from_cos_sin_unchecked(new_cos, new_sin);
                rotation.normalize_mut();
                translation += linvel * h;
            }
            body.set_position(Pose::from_parts(translation, rotation), true);
        }
    }

    /// Calls `touching(robot, other)` for every pair of colliders in contact, as the narrow
    /// phase saw them at the start of the last substep (rapier detects contacts before it
    /// integrates), so a contact is reported at most one substep late.
    pub fn for_each_contact(&self, mut touching: impl FnMut(usize, Body)) {
        let colliders = &self.world.colliders;
        for pair in self.world.narrow_phase.contact_pairs() {
            let in_contact = pair
                .manifolds()
                .iter()
                .any(|m| m.points.iter().any(|p| p.dist <= CONTACT_TOLERANCE_M));
            if !in_contact {
                continue;
            }
            let (Some(c1), Some(c2)) =
                (colliders.get(pair.collider1), colliders.get(pair.collider2))
            else {
                continue;
            };
            match (c1.user_data, c2.user_data) {
                (WALL_USER_DATA, WALL_USER_DATA) => {}
                (WALL_USER_DATA, r) | (r, WALL_USER_DATA) => touching(r as usize, Body::Wall),
                (a, b) => touching(a.min(b) as usize, Body::Robot(a.max(b) as usize)),
            }
        }
    }

    /// Appends the bits of every body's pose and velocity (as rapier stores them).
    pub fn fingerprint(&self, out: &mut Vec<u64>) {
        for &handle in &self.robots {
            let body = &self.world.bodies[handle];
            let t = body.translation();
            let r = body.rotation();
            let v = body.linvel();
            for value in [t.x, t.y, r.cos(), r.sin(), v.x, v.y, body.angvel()] {
                out.push(u64::from(value.to_bits()));
            }
        }
    }
}
