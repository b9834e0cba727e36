//! A hand-written analytic 2-D lidar: rays against the four wall lines and the other robots'
//! circles.
//!
//! # Performance
//! Rapier's ray casts were measured at ~8× the cost of this for our scene (docs/design.md §5.3).
//! A ray costs two divisions (walls, exploiting that the origin is inside an axis-aligned square)
//! plus one quadratic per other robot it can hit; ray directions come from a precomputed table
//! rotated by the robot's heading, so no trigonometry runs per ray.
//!
//! A scan first works out, for each other robot, which rays can reach its circle at all (the
//! angular interval it subtends, widened by a margin far above rounding, and nothing beyond the
//! lidar's range) and runs the quadratic only for those: with N robots a scan costs
//! O(rays + N · rays-per-robot) instead of O(rays · N) — the N² term of a tick with many robots.
//! The circles a ray is tested against, in index order, are a superset of those it can hit, each
//! with the same arithmetic (`circle_distance`): every reading is bit for bit what testing every
//! circle gives (a unit test compares the two on random scenes).

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::SimConfig;
use crate::distance;
use crate::events::Body;

/// Rays closer than this to a tie are considered equal.
const ANGLE_TOLERANCE_DEG: f64 = 1e-9;

/// A robot as the lidar sees it: a circle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Circle {
    pub x_m: f64,
    pub y_m: f64,
    pub radius_m: f64,
}

/// A sensor pose: position and unit heading vector (cos, sin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SensorPose {
    pub x_m: f64,
    pub y_m: f64,
    pub cos: f64,
    pub sin: f64,
}

/// Nearest hit of one ray, before noise and clamping.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RayHit {
    pub distance_m: f64,
    pub body: Body,
}

/// The shortest frontal reading of a scan and what that ray hit (`None`: no return in range).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Frontal {
    pub min_m: f64,
    pub cause: Option<Body>,
}

/// Casts one ray from `origin` along the unit vector `dir` in the arena `[0, side]²` against
/// every circle but `own` (the sensor's own body): the reference the culled scans of
/// [`Lidar`] are tested against.
#[cfg(test)]
fn cast_ray(
    origin: [f64; 2],
    dir: [f64; 2],
    side_m: f64,
    circles: &[Circle],
    own: usize,
) -> RayHit {
    let mut best = wall_hit(origin, dir, side_m);
    for (index, circle) in circles.iter().enumerate() {
        if index == own {
            continue;
        }
        let (offset, c) = circle_offset(origin, circle);
        if let Some(t) = circle_distance(offset, c, dir) {
            if t < best.distance_m {
                best = RayHit {
                    distance_m: t,
                    body: Body::Robot(index),
                };
            }
        }
    }
    best
}

/// The nearest wall along the unit vector `dir` from `origin` in the arena `[0, side]²`.
fn wall_hit(origin: [f64; 2], dir: [f64; 2], side_m: f64) -> RayHit {
    let axis = |p: f64, d: f64| {
        if d > 0.0 {
            (side_m - p) / d
        } else if d < 0.0 {
            -p / d
        } else {
            f64::INFINITY
        }
    };
    // From outside the square (only reachable by teleporting) a wall is "already hit".
    RayHit {
        distance_m: axis(origin[0], dir[0])
            .min(axis(origin[1], dir[1]))
            .max(0.0),
        body: Body::Wall,
    }
}

/// `circle`'s centre relative to `origin`, and c = |offset|² − r² (≤ 0: `origin` is inside).
fn circle_offset(origin: [f64; 2], circle: &Circle) -> ([f64; 2], f64) {
    let ox = circle.x_m - origin[0];
    let oy = circle.y_m - origin[1];
    (
        [ox, oy],
        ox * ox + oy * oy - circle.radius_m * circle.radius_m,
    )
}

/// How far along the unit vector `dir` a ray from the origin enters the circle at `offset` with
/// `c` of [`circle_offset`] (0 from inside it), or `None` when it misses.
fn circle_distance(offset: [f64; 2], c: f64, dir: [f64; 2]) -> Option<f64> {
    if c <= 0.0 {
        return Some(0.0); // origin inside the other robot (overlap)
    }
    let b = offset[0] * dir[0] + offset[1] * dir[1];
    if b <= 0.0 {
        return None;
    }
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    Some(b - disc.sqrt())
}

/// Which rays a scan casts.
#[derive(Clone, Copy)]
enum Zone {
    /// Every ray (a full scan).
    All,
    /// The frontal zone's rays (the reflex's scans between ticks).
    Frontal,
}

/// The lidar model shared by every robot of a world.
#[derive(Clone, Debug)]
pub(crate) struct Lidar {
    /// (cos, sin) of each ray's angle in the robot frame, ray 0 ahead, CCW.
    directions: Vec<[f64; 2]>,
    /// Indices of the rays within the frontal zone, ascending.
    frontal: Vec<usize>,
    /// For each ray, its position in `frontal` (`None` outside the frontal zone).
    frontal_slot: Vec<Option<usize>>,
    /// Every ray index, ascending (a full scan's rays).
    all_rays: Vec<usize>,
    range_min_m: f64,
    range_max_m: f64,
    noise_std_m: f64,
    side_m: f64,
    /// Whether every frontal ray points ahead (a positive x in the robot frame, as with any
    /// frontal half-angle below 90°): then circles behind the robot are skipped.
    frontal_faces_forward: bool,
    /// A frontal scan between ticks whose every return is at least this far needs no ray: its
    /// noisy readings cannot fall below the reflex threshold (see [`Lidar::frontal_scan`]).
    frontal_clear_m: f64,
}

/// Angular margin added to the half-width of the rays that can reach a circle (radians): far
/// above the rounding of the ray–circle quadratic and of the rotated direction table (~1e-15).
const REACH_MARGIN_RAD: f64 = 1e-6;
/// Range margin before a circle is skipped as out of range (metres).
const REACH_MARGIN_M: f64 = 1e-6;

/// How many noise standard deviations below its true distance a reading is allowed to fall in
/// [`Lidar::frontal_scan`]'s shortcut: P(z < −8) ≈ 6·10⁻¹⁶ per reading.
const CLEAR_NOISE_SIGMAS: f64 = 8.0;

impl Lidar {
    pub fn new(config: &SimConfig) -> Self {
        let n = config.lidar_rays;
        let directions = (0..n)
            .map(|i| {
                let (sin, cos) = (std::f64::consts::TAU * i as f64 / n as f64).sin_cos();
                [cos, sin]
            })
            .collect::<Vec<[f64; 2]>>();
        let frontal = (0..n)
            .filter(|&i| {
                let mut angle_deg = 360.0 * i as f64 / n as f64;
                if angle_deg > 180.0 {
                    angle_deg -= 360.0;
                }
                angle_deg.abs() <= config.reflex_half_angle_deg + ANGLE_TOLERANCE_DEG
            })
            .collect::<Vec<usize>>();
        let mut frontal_slot = vec![None; n];
        for (i, &ray) in frontal.iter().enumerate() {
            frontal_slot[ray] = Some(i);
        }
        let frontal_faces_forward = frontal.iter().all(|&ray| directions[ray][0] > 1e-3);
        Self {
            frontal_faces_forward,
            directions,
            frontal,
            frontal_slot,
            all_rays: (0..n).collect(),
            range_min_m: config.lidar_range_min_m,
            range_max_m: config.lidar_range_max_m,
            noise_std_m: config.lidar_noise_std_m,
            side_m: config.arena_side_m,
            frontal_clear_m: config.reflex_threshold_m
                + CLEAR_NOISE_SIGMAS * config.lidar_noise_std_m,
        }
    }

    /// Number of rays in the frontal zone.
    #[cfg(test)]
    pub fn frontal_ray_count(&self) -> usize {
        self.frontal.len()
    }

    /// Straight-line distance from the sensor to the nearest wall or other robot's circle.
    ///
    /// Circles of one radius (every robot's) need a `hypot` only for the nearest centres
    /// ([`distance::min_hypot`]): `x ↦ x − r` rounds monotonically, so the nearest centre gives
    /// the nearest circle, bit for bit.
    fn clearance_m(&self, pose: &SensorPose, circles: &[Circle], own: usize) -> f64 {
        let walls_m = pose
            .x_m
            .min(pose.y_m)
            .min(self.side_m - pose.x_m)
            .min(self.side_m - pose.y_m);
        let others = circles
            .iter()
            .enumerate()
            .filter(move |&(index, _)| index != own)
            .map(|(_, c)| c);
        let radius_m = others.clone().next().map(|c| c.radius_m);
        match radius_m {
            Some(r) if others.clone().all(|c| c.radius_m == r) => {
                let offsets = others.map(|c| [c.x_m - pose.x_m, c.y_m - pose.y_m]);
                walls_m.min(distance::min_hypot(offsets) - r)
            }
            _ => others
                .map(|c| (c.x_m - pose.x_m).hypot(c.y_m - pose.y_m) - c.radius_m)
                .fold(walls_m, f64::min),
        }
    }

    /// Ray `ray`'s unit direction in the arena frame.
    fn direction(&self, ray: usize, pose: &SensorPose) -> [f64; 2] {
        let [dx, dy] = self.directions[ray];
        [pose.cos * dx - pose.sin * dy, pose.sin * dx + pose.cos * dy]
    }

    /// The nearest hits of `zone`'s rays into `hits` (its i-th ray into `hits[i]`): the walls
    /// first, then each other circle in index order, only for the rays that can reach it
    /// ([`Lidar::rays_reaching`]), with the tie rule of testing every circle (a hit replaces
    /// the best one only when strictly nearer).
    fn hits(
        &self,
        pose: &SensorPose,
        circles: &[Circle],
        own: usize,
        zone: Zone,
        hits: &mut [RayHit],
    ) {
        let (rays, forward_only) = match zone {
            Zone::All => (&self.all_rays, false),
            Zone::Frontal => (&self.frontal, self.frontal_faces_forward),
        };
        let slot = |ray: usize| match zone {
            Zone::All => Some(ray),
            Zone::Frontal => self.frontal_slot[ray],
        };
        let origin = [pose.x_m, pose.y_m];
        for (i, &ray) in rays.iter().enumerate() {
            hits[i] = wall_hit(origin, self.direction(ray, pose), self.side_m);
        }
        for (index, circle) in circles.iter().enumerate() {
            if index == own {
                continue;
            }
            if forward_only {
                // Every ray points ahead (a positive x in the robot frame), so no point of a ray
                // lies behind the robot: a circle wholly behind it is met by none.
                let ahead_m =
                    pose.cos * (circle.x_m - pose.x_m) + pose.sin * (circle.y_m - pose.y_m);
                if ahead_m + circle.radius_m < -REACH_MARGIN_M {
                    continue;
                }
            }
            let Some(reach) = self.rays_reaching(pose, circle) else {
                continue;
            };
            let (offset, c) = circle_offset(origin, circle);
            for ray in reach {
                let Some(i) = slot(ray) else { continue };
                match circle_distance(offset, c, self.direction(ray, pose)) {
                    Some(t) if t < hits[i].distance_m => {
                        hits[i] = RayHit {
                            distance_m: t,
                            body: Body::Robot(index),
                        }
                    }
                    _ => {}
                }
            }
        }
    }

    /// The rays that can reach `circle` from `pose`, as ray indices (ascending from the interval's
    /// start, wrapping past the last ray), or `None` when none can within the lidar's range.
    ///
    /// A ray at angle Δ from the circle's centre direction meets the circle iff
    /// sin²Δ ≤ r²/d² (and cos Δ > 0): the interval is ±asin(r/d) around the centre, widened by
    /// [`REACH_MARGIN_RAD`] and one ray on each side, so that rounding in the quadratic (relative
    /// 1e-15) or in the direction table can never make a ray outside it a hit. A circle whose
    /// nearest point is beyond the range only gives returns beyond it, which read the same as the
    /// wall behind (`range_max`, no body, no noise drawn): skipped. The origin inside the circle
    /// (an overlap) reaches it with every ray.
    fn rays_reaching(
        &self,
        pose: &SensorPose,
        circle: &Circle,
    ) -> Option<impl Iterator<Item = usize>> {
        let n = self.directions.len() as i64;
        let rays = move |first: i64, count: i64| {
            (0..count).map(move |k| (first + k).rem_euclid(n) as usize)
        };
        let ox = circle.x_m - pose.x_m;
        let oy = circle.y_m - pose.y_m;
        let beyond_range =
            distance::beyond(ox, oy, circle.radius_m + self.range_max_m + REACH_MARGIN_M);
        if beyond_range == Some(true) {
            return None;
        }
        let distance_m = ox.hypot(oy);
        if distance_m - circle.radius_m > self.range_max_m + REACH_MARGIN_M {
            return None;
        }
        if distance_m <= circle.radius_m * (1.0 + 1e-9) {
            return Some(rays(0, n));
        }
        // The centre's bearing in the robot frame, in rays.
        let local_x = pose.cos * ox + pose.sin * oy;
        let local_y = -pose.sin * ox + pose.cos * oy;
        let rays_per_rad = n as f64 / std::f64::consts::TAU;
        let centre = local_y.atan2(local_x) * rays_per_rad;
        let half =
            ((circle.radius_m / distance_m).min(1.0).asin() + REACH_MARGIN_RAD) * rays_per_rad;
        let first = (centre - half).floor() as i64 - 1;
        let last = (centre + half).ceil() as i64 + 1;
        if last - first + 1 >= n {
            return Some(rays(0, n));
        }
        Some(rays(first, last - first + 1))
    }

    /// Noisy, clamped reading of a hit; `None` body when nothing returns within range.
    /// Draws from `rng` only for a return within range and a non-zero noise.
    fn reading(&self, hit: RayHit, rng: &mut ChaCha8Rng) -> (f32, Option<Body>) {
        if hit.distance_m > self.range_max_m {
            return (self.range_max_m as f32, None);
        }
        let mut range_m = hit.distance_m;
        if self.noise_std_m > 0.0 {
            let z: f64 = rng.sample(StandardNormal);
            range_m += self.noise_std_m * z;
        }
        (
            range_m.clamp(self.range_min_m, self.range_max_m) as f32,
            Some(hit.body),
        )
    }

    /// A full scan into `ranges` and `bodies` (length `lidar_rays`), with its frontal minimum.
    pub fn full_scan(
        &self,
        pose: &SensorPose,
        circles: &[Circle],
        own: usize,
        rng: &mut ChaCha8Rng,
        ranges: &mut [f32],
        bodies: &mut [Option<Body>],
    ) -> Frontal {
        let n = self.directions.len();
        let mut hits = vec![
            RayHit {
                distance_m: 0.0,
                body: Body::Wall,
            };
            n
        ];
        self.hits(pose, circles, own, Zone::All, &mut hits);
        for ray in 0..n {
            let (range, body) = self.reading(hits[ray], rng);
            ranges[ray] = range;
            bodies[ray] = body;
        }
        let mut frontal = Frontal {
            min_m: f64::INFINITY,
            cause: None,
        };
        for &ray in &self.frontal {
            let range = f64::from(ranges[ray]);
            if range < frontal.min_m {
                frontal = Frontal {
                    min_m: range,
                    cause: bodies[ray],
                };
            }
        }
        frontal
    }

    /// Only the frontal rays, for the firmware between two ticks: nobody reads the others, and
    /// these only go to the reflex, which compares their minimum with its threshold.
    ///
    /// So when nothing is near, no ray is cast and no noise is drawn: a return is never closer
    /// than the straight-line distance to the nearest wall or other robot, and if that is at
    /// least the threshold plus 8 σ of noise, no reading can fall below the threshold. The scan
    /// then answers that distance as its minimum (a lower bound of the true one), with no cause.
    ///
    /// # Performance
    /// Instants with nothing near (most of a robot's time away from walls) cost one distance
    /// per wall and robot instead of 141 rays and draws (see the `sim_step` bench).
    pub fn frontal_scan(
        &self,
        pose: &SensorPose,
        circles: &[Circle],
        own: usize,
        rng: &mut ChaCha8Rng,
    ) -> Frontal {
        let clearance_m = self.clearance_m(pose, circles, own);
        if clearance_m >= self.frontal_clear_m {
            return Frontal {
                min_m: clearance_m,
                cause: None,
            };
        }
        let mut frontal = Frontal {
            min_m: f64::INFINITY,
            cause: None,
        };
        let mut hits = vec![
            RayHit {
                distance_m: 0.0,
                body: Body::Wall,
            };
            self.frontal.len()
        ];
        self.hits(pose, circles, own, Zone::Frontal, &mut hits);
        for hit in hits {
            let (range, body) = self.reading(hit, rng);
            let range = f64::from(range);
            if range < frontal.min_m {
                frontal = Frontal {
                    min_m: range,
                    cause: body,
                };
            }
        }
        frontal
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    const SIDE: f64 = 2.5;

    fn pose(x_m: f64, y_m: f64, heading_rad: f64) -> SensorPose {
        SensorPose {
            x_m,
            y_m,
            cos: heading_rad.cos(),
            sin: heading_rad.sin(),
        }
    }

    fn exact_config() -> SimConfig {
        SimConfig {
            lidar_noise_std_m: 0.0,
            ..SimConfig::default()
        }
    }

    /// The scan as it was before the culling: every ray tested against every circle.
    fn brute_full(
        lidar: &Lidar,
        p: &SensorPose,
        circles: &[Circle],
        rng: &mut ChaCha8Rng,
    ) -> Vec<(u32, Option<Body>)> {
        (0..lidar.directions.len())
            .map(|ray| {
                let hit = cast_ray(
                    [p.x_m, p.y_m],
                    lidar.direction(ray, p),
                    lidar.side_m,
                    circles,
                    0,
                );
                let (range, body) = lidar.reading(hit, rng);
                (range.to_bits(), body)
            })
            .collect()
    }

    fn brute_frontal(
        lidar: &Lidar,
        p: &SensorPose,
        circles: &[Circle],
        rng: &mut ChaCha8Rng,
    ) -> Frontal {
        let mut frontal = Frontal {
            min_m: f64::INFINITY,
            cause: None,
        };
        for &ray in &lidar.frontal {
            let hit = cast_ray(
                [p.x_m, p.y_m],
                lidar.direction(ray, p),
                lidar.side_m,
                circles,
                0,
            );
            let (range, body) = lidar.reading(hit, rng);
            if f64::from(range) < frontal.min_m {
                frontal = Frontal {
                    min_m: f64::from(range),
                    cause: body,
                };
            }
        }
        frontal
    }

    /// The culled scans read exactly what testing every circle with every ray reads, and draw
    /// the same noise: random crowds (overlaps, far robots, varied radii) and circles placed
    /// tangent to a ray, the culling's edge.
    #[test]
    fn culled_scans_equal_testing_every_circle() {
        let side_m = 5.0;
        let config = SimConfig {
            arena_side_m: side_m,
            ..SimConfig::default()
        };
        let lidar = Lidar::new(&config);
        let mut scene_rng = ChaCha8Rng::seed_from_u64(11);
        for scene in 0..400 {
            let robots = scene_rng.random_range(2..40);
            let mut circles: Vec<Circle> = (0..robots)
                .map(|_| Circle {
                    x_m: scene_rng.random_range(0.0..side_m),
                    y_m: scene_rng.random_range(0.0..side_m),
                    radius_m: scene_rng.random_range(0.02..0.4),
                })
                .collect();
            let heading_rad: f64 = scene_rng.random_range(-4.0..4.0);
            let p = pose(circles[0].x_m, circles[0].y_m, heading_rad);
            if scene % 4 == 0 {
                // Tangent to a ray: centre one radius off the ray, at a random distance.
                let ray = scene_rng.random_range(0..lidar.directions.len());
                let [dx, dy] = lidar.direction(ray, &p);
                let along_m: f64 = scene_rng.random_range(0.2..3.0);
                let r = circles[1].radius_m;
                circles[1].x_m = p.x_m + dx * along_m - dy * r;
                circles[1].y_m = p.y_m + dy * along_m + dx * r;
            }
            let seed = scene_rng.random::<u64>();
            let (mut a, mut b) = (
                ChaCha8Rng::seed_from_u64(seed),
                ChaCha8Rng::seed_from_u64(seed),
            );
            let n = lidar.directions.len();
            let (mut ranges, mut bodies) = (vec![0.0f32; n], vec![None; n]);
            lidar.full_scan(&p, &circles, 0, &mut a, &mut ranges, &mut bodies);
            let brute = brute_full(&lidar, &p, &circles, &mut b);
            let got: Vec<(u32, Option<Body>)> = ranges
                .iter()
                .zip(&bodies)
                .map(|(r, b)| (r.to_bits(), *b))
                .collect();
            assert_eq!(got, brute, "scene {scene}: full scan");
            assert_eq!(
                lidar.frontal_scan(&p, &circles, 0, &mut a),
                if lidar.clearance_m(&p, &circles, 0) >= lidar.frontal_clear_m {
                    Frontal {
                        min_m: lidar.clearance_m(&p, &circles, 0),
                        cause: None,
                    }
                } else {
                    brute_frontal(&lidar, &p, &circles, &mut b)
                },
                "scene {scene}: frontal scan"
            );
            assert_eq!(a.random::<u64>(), b.random::<u64>(), "scene {scene}: draws");
        }
    }

    /// Independent reference: intersect the ray with each of the 4 wall segments explicitly.
    fn wall_distance_reference(o: [f64; 2], angle: f64) -> f64 {
        let (s, c) = angle.sin_cos();
        let mut best = f64::INFINITY;
        // Lines x = 0, x = SIDE, y = 0, y = SIDE.
        for (normal_x, value) in [(true, 0.0), (true, SIDE), (false, 0.0), (false, SIDE)] {
            let (p, d, q, e) = if normal_x {
                (o[0], c, o[1], s)
            } else {
                (o[1], s, o[0], c)
            };
            if d.abs() < 1e-15 {
                continue;
            }
            let t = (value - p) / d;
            let other = q + t * e;
            if t > 0.0 && (-1e-9..=SIDE + 1e-9).contains(&other) {
                best = best.min(t);
            }
        }
        best
    }

    #[test]
    fn known_pose_against_walls() {
        let config = exact_config();
        let lidar = Lidar::new(&config);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let circles = [Circle {
            x_m: 1.0,
            y_m: 1.25,
            radius_m: 0.105,
        }];
        let mut ranges = vec![0.0f32; 360];
        let mut bodies = vec![None; 360];
        let frontal = lidar.full_scan(
            &pose(1.0, 1.25, 0.0),
            &circles,
            0,
            &mut rng,
            &mut ranges,
            &mut bodies,
        );
        assert!((ranges[0] - 1.5).abs() < 1e-6, "ahead {}", ranges[0]);
        assert!((ranges[180] - 1.0).abs() < 1e-6, "behind {}", ranges[180]);
        assert!((ranges[90] - 1.25).abs() < 1e-6, "left {}", ranges[90]);
        assert!((ranges[270] - 1.25).abs() < 1e-6, "right {}", ranges[270]);
        assert!(bodies.iter().all(|b| *b == Some(Body::Wall) || b.is_none()));
        // Own collider ignored: nothing reads the 0.105 m radius or range_min.
        assert!(ranges.iter().all(|&r| r > 0.9));
        for (i, &r) in ranges.iter().enumerate() {
            let expected = wall_distance_reference([1.0, 1.25], (i as f64).to_radians())
                .clamp(config.lidar_range_min_m, config.lidar_range_max_m);
            assert!(
                (f64::from(r) - expected).abs() < 1e-5,
                "ray {i}: {r} vs {expected}"
            );
            assert_eq!(bodies[i].is_none(), expected >= config.lidar_range_max_m);
        }
        // Frontal zone: −70°..70°; its minimum is the ±70° rays reaching the side walls.
        assert_eq!(lidar.frontal_ray_count(), 141);
        let edge_m = 1.25 / 70f64.to_radians().sin();
        assert!((frontal.min_m - edge_m).abs() < 1e-6, "{}", frontal.min_m);
        assert_eq!(frontal.cause, Some(Body::Wall));
        // Heading rotates the scan: facing +y, ray 0 reads the top wall.
        lidar.full_scan(
            &pose(1.0, 1.25, std::f64::consts::FRAC_PI_2),
            &circles,
            0,
            &mut rng,
            &mut ranges,
            &mut bodies,
        );
        assert!((ranges[0] - 1.25).abs() < 1e-6);
        assert!((ranges[270] - 1.5).abs() < 1e-6);
    }

    #[test]
    fn hits_another_robot_circle() {
        let config = exact_config();
        let lidar = Lidar::new(&config);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let (c45, s45) = (45f64.to_radians().cos(), 45f64.to_radians().sin());
        let circles = [
            Circle {
                x_m: 1.0,
                y_m: 1.25,
                radius_m: 0.105,
            },
            Circle {
                x_m: 1.0 + 0.5 * c45,
                y_m: 1.25 + 0.5 * s45,
                radius_m: 0.105,
            },
        ];
        let mut ranges = vec![0.0f32; 360];
        let mut bodies = vec![None; 360];
        let frontal = lidar.full_scan(
            &pose(1.0, 1.25, 0.0),
            &circles,
            0,
            &mut rng,
            &mut ranges,
            &mut bodies,
        );
        assert!(
            (f64::from(ranges[45]) - 0.395).abs() < 1e-6,
            "{}",
            ranges[45]
        );
        assert_eq!(bodies[45], Some(Body::Robot(1)));
        // A ray grazing off-centre: chord geometry, at 5° off the centre line.
        let off = 5f64.to_radians();
        let expected = 0.5 * off.cos() - (0.105f64.powi(2) - (0.5 * off.sin()).powi(2)).sqrt();
        assert!((f64::from(ranges[50]) - expected).abs() < 1e-6);
        assert_eq!(bodies[50], Some(Body::Robot(1)));
        // Angular half-width of the circle seen from 0.5 m: asin(0.105/0.5) ≈ 12.1°.
        assert_eq!(bodies[57], Some(Body::Robot(1)));
        assert_eq!(bodies[58], Some(Body::Wall));
        assert!((frontal.min_m - 0.395).abs() < 1e-6);
        assert_eq!(frontal.cause, Some(Body::Robot(1)));
        // Seen from robot 1, robot 0 is at 225°, and robot 1's own circle is ignored.
        let from_1 = pose(circles[1].x_m, circles[1].y_m, 0.0);
        lidar.full_scan(&from_1, &circles, 1, &mut rng, &mut ranges, &mut bodies);
        assert!((f64::from(ranges[225]) - 0.395).abs() < 1e-6);
        assert_eq!(bodies[225], Some(Body::Robot(0)));
        // Nothing within the threshold (0.225 m): the frontal-only scan answers the clearance.
        let quick = lidar.frontal_scan(&pose(1.0, 1.25, 0.0), &circles, 0, &mut rng);
        assert!((quick.min_m - 0.395).abs() < 1e-6);
        assert_eq!(quick.cause, None);
    }

    #[test]
    fn frontal_scan_agrees_with_the_full_one_when_something_is_near() {
        let config = SimConfig {
            lidar_noise_std_m: 0.01,
            ..SimConfig::default()
        };
        let lidar = Lidar::new(&config);
        let mut ranges = vec![0.0f32; 360];
        let mut bodies = vec![None; 360];
        // Another robot 0.3 m ahead (0.195 m to its surface); a wall 0.28 m behind.
        let circles = [
            Circle {
                x_m: 0.28,
                y_m: 1.25,
                radius_m: 0.105,
            },
            Circle {
                x_m: 0.58,
                y_m: 1.25,
                radius_m: 0.105,
            },
        ];
        let sensor = pose(0.28, 1.25, 0.0);
        let (mut a, mut b) = (ChaCha8Rng::seed_from_u64(3), ChaCha8Rng::seed_from_u64(3));
        let full = lidar.full_scan(&sensor, &circles, 0, &mut a, &mut ranges, &mut bodies);
        // The two draw their noise at different positions of the stream: compare within noise.
        let quick = lidar.frontal_scan(&sensor, &circles, 0, &mut b);
        assert_eq!(quick.cause, Some(Body::Robot(1)));
        assert_eq!(full.cause, Some(Body::Robot(1)));
        assert!((quick.min_m - 0.195).abs() < 0.06, "{}", quick.min_m);
        assert!(quick.min_m < config.reflex_threshold_m);
    }

    #[test]
    fn frontal_scan_draws_nothing_when_no_reading_can_reach_the_threshold() {
        let config = SimConfig {
            lidar_noise_std_m: 0.01,
            ..SimConfig::default()
        };
        let lidar = Lidar::new(&config);
        let circles = [
            Circle {
                x_m: 1.25,
                y_m: 1.25,
                radius_m: 0.105,
            },
            Circle {
                x_m: 2.0,
                y_m: 2.0,
                radius_m: 0.105,
            },
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let before = rng.get_word_pos();
        let quick = lidar.frontal_scan(&pose(1.25, 1.25, 0.3), &circles, 0, &mut rng);
        assert_eq!(rng.get_word_pos(), before, "no draw");
        assert_eq!(quick.cause, None);
        assert!(quick.min_m >= config.reflex_threshold_m);
        // 0.30 m from a wall, facing away from it: 0.225 + 8 × 0.01 = 0.305 > 0.30, so the rays
        // are cast (and draw) even though none can see the wall.
        let quick = lidar.frontal_scan(&pose(0.30, 1.25, 0.0), &circles, 0, &mut rng);
        assert!(rng.get_word_pos() > before);
        assert!(quick.min_m > 0.9, "{}", quick.min_m);
    }

    #[test]
    fn clamps_and_noise() {
        let config = SimConfig {
            lidar_noise_std_m: 0.01,
            ..SimConfig::default()
        };
        let lidar = Lidar::new(&config);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ranges = vec![0.0f32; 360];
        let mut bodies = vec![None; 360];
        // Against a wall closer than range_min: clamped to range_min, never below.
        lidar.full_scan(
            &pose(0.05, 1.25, std::f64::consts::PI),
            &[],
            0,
            &mut rng,
            &mut ranges,
            &mut bodies,
        );
        assert_eq!(ranges[0], 0.12);
        assert!(ranges
            .iter()
            .all(|r| r.is_finite() && (0.12..=3.5).contains(r)));
        // Noise is centred: mean error over the scan is small, spread about σ.
        lidar.full_scan(
            &pose(1.25, 1.25, 0.3),
            &[],
            0,
            &mut rng,
            &mut ranges,
            &mut bodies,
        );
        let errors: Vec<f64> = (0..360)
            .map(|i| {
                f64::from(ranges[i])
                    - wall_distance_reference([1.25, 1.25], 0.3 + (i as f64).to_radians())
            })
            .collect();
        let mean = errors.iter().sum::<f64>() / 360.0;
        let std = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / 360.0).sqrt();
        assert!(mean.abs() < 0.003, "mean {mean}");
        assert!((0.007..0.013).contains(&std), "std {std}");
    }
}
