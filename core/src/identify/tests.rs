use std::f64::consts::{FRAC_PI_2, PI};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::*;

const SIDE_M: f64 = 2.5;
const RADIUS_M: f64 = 0.105;

/// Independent of `ScanModel`: wall hits by intersecting the four lines and checking the hit
/// lies on the square's boundary.
fn truth_scan(pose: Pose2, others: &[Pose2]) -> Vec<f32> {
    noisy_scan(pose, others, &mut ChaCha8Rng::seed_from_u64(0), 0.0)
}

/// [`truth_scan`] plus Gaussian noise of standard deviation `sigma_m` (none drawn if 0).
fn noisy_scan(pose: Pose2, others: &[Pose2], rng: &mut ChaCha8Rng, sigma_m: f64) -> Vec<f32> {
    (0..360)
        .map(|i| {
            let a = pose.heading_rad + (i as f64).to_radians();
            let (dx, dy) = (a.cos(), a.sin());
            let mut best = f64::INFINITY;
            for (t, hit) in [
                ((0.0 - pose.x_m) / dx, pose.y_m + (0.0 - pose.x_m) / dx * dy),
                (
                    (SIDE_M - pose.x_m) / dx,
                    pose.y_m + (SIDE_M - pose.x_m) / dx * dy,
                ),
                ((0.0 - pose.y_m) / dy, pose.x_m + (0.0 - pose.y_m) / dy * dx),
                (
                    (SIDE_M - pose.y_m) / dy,
                    pose.x_m + (SIDE_M - pose.y_m) / dy * dx,
                ),
            ] {
                if t.is_finite() && t >= 0.0 && (-1e-9..=SIDE_M + 1e-9).contains(&hit) {
                    best = best.min(t);
                }
            }
            for o in others {
                // Closest approach of the ray to the centre, then back off along the chord.
                let (ox, oy) = (o.x_m - pose.x_m, o.y_m - pose.y_m);
                let along = ox * dx + oy * dy;
                let perp2 = ox * ox + oy * oy - along * along;
                if along > 0.0 && perp2 <= RADIUS_M * RADIUS_M {
                    best = best.min(along - (RADIUS_M * RADIUS_M - perp2).sqrt());
                }
            }
            let mut r = best;
            if sigma_m > 0.0 {
                r += Normal::new(0.0, sigma_m).unwrap().sample(rng);
            }
            r.clamp(0.12, 3.5) as f32
        })
        .collect()
}

/// Analytic motions.
#[derive(Clone, Copy)]
enum Motion {
    /// Centre, radius, angular speed (sign = direction), phase.
    Circle([f64; 2], f64, f64, f64),
    /// Back and forth along y = const between x0 and x1 at speed v (triangle wave).
    Shuttle(f64, f64, f64, f64),
}

impl Motion {
    fn pose(&self, t: f64) -> Pose2 {
        match *self {
            Motion::Circle(c, r, w, phase) => {
                let a = phase + w * t;
                let heading = a + FRAC_PI_2 * w.signum();
                Pose2::new(c[0] + r * a.cos(), c[1] + r * a.sin(), heading)
            }
            Motion::Shuttle(y, x0, x1, v) => {
                let period = 2.0 * (x1 - x0) / v;
                let s = (t * v).rem_euclid(period * v);
                if s <= x1 - x0 {
                    Pose2::new(x0 + s, y, 0.0)
                } else {
                    Pose2::new(x1 - (s - (x1 - x0)), y, PI)
                }
            }
        }
    }
}

fn odom(spawn: Pose2, pose: Pose2) -> Pose2 {
    Pose2::from_isometry(&(spawn.to_isometry().inverse() * pose.to_isometry()))
}

fn permutations(n: usize) -> Vec<Vec<usize>> {
    if n == 1 {
        return vec![vec![0]];
    }
    let mut out = Vec::new();
    for p in permutations(n - 1) {
        for k in 0..n {
            let mut q = p.clone();
            q.insert(k, n - 1);
            out.push(q);
        }
    }
    out
}

/// Runs every robot's identifier for `ticks`, the list permuted differently every tick; returns
/// the per-robot stats. `odom_noise_m` perturbs each tick's odometry increment.
fn run(
    motions: &[Motion],
    ticks: usize,
    odom_noise_m: f64,
    lidar_noise_m: f64,
) -> Vec<IdentifyStats> {
    let n = motions.len();
    let perms = permutations(n);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut identifiers: Vec<_> = (0..n)
        .map(|_| SelfIdentifier::new(IdentifyConfig::default()))
        .collect();
    let spawns: Vec<Pose2> = motions.iter().map(|m| m.pose(0.0)).collect();
    let mut odom_error = vec![Pose2::default(); n];
    for tick in 0..ticks {
        let t = tick as f64;
        let truth: Vec<Pose2> = motions.iter().map(|m| m.pose(t)).collect();
        for w in 0..n {
            for j in 0..w {
                assert!(
                    truth[w].distance_m(&truth[j]) > 2.0 * RADIUS_M,
                    "overlap at {tick}"
                );
            }
        }
        // Consecutive ticks always use different permutations.
        let order = &perms[tick % perms.len()];
        let list: Vec<Pose2> = order.iter().map(|&k| truth[k]).collect();
        for me in 0..n {
            if odom_noise_m > 0.0 {
                odom_error[me].x_m += rng.random_range(-odom_noise_m..odom_noise_m);
                odom_error[me].y_m += rng.random_range(-odom_noise_m..odom_noise_m);
                odom_error[me].heading_rad += rng.random_range(-0.01..0.01);
            }
            let mut o = odom(spawns[me], truth[me]);
            o.x_m += odom_error[me].x_m;
            o.y_m += odom_error[me].y_m;
            o.heading_rad += odom_error[me].heading_rad;
            let others: Vec<Pose2> = (0..n).filter(|&k| k != me).map(|k| truth[k]).collect();
            let scan = noisy_scan(truth[me], &others, &mut rng, lidar_noise_m);
            let id = identifiers[me].identify(o, &scan, &list).unwrap();
            let correct = order[id.self_index] == me;
            identifiers[me].record_truth(correct);
            assert_eq!(id.self_pose, truth[me]);
            assert_eq!(id.others.len(), n - 1);
            if tick == 0 {
                assert_eq!(id.method, Method::Bootstrap);
            }
        }
    }
    identifiers.iter().map(|i| i.stats()).collect()
}

fn two_robots() -> Vec<Motion> {
    // Two circles whose nearest points are 0.22 m apart (0.01 m between the bodies), both
    // counter-clockwise and in phase so that the robots meet there every period (~25 s).
    vec![
        Motion::Circle([0.75, 1.25], 0.45, 0.25, 0.0),
        Motion::Circle([1.87, 1.25], 0.45, 0.25, PI),
    ]
}

fn three_robots() -> Vec<Motion> {
    let mut m = two_robots();
    m.push(Motion::Shuttle(0.3, 0.4, 2.1, 0.2));
    m
}

#[test]
fn two_robots_swapped_every_tick_are_always_right() {
    for stats in run(&two_robots(), 300, 0.0, 0.0) {
        assert_eq!(stats.calls, 300);
        assert_eq!(stats.bootstraps, 1);
        assert_eq!(stats.accuracy(), Some(1.0));
    }
}

#[test]
fn three_robots_permuted_every_tick_are_always_right() {
    for stats in run(&three_robots(), 300, 0.0, 0.0) {
        assert_eq!(stats.calls, 300);
        assert_eq!(stats.bootstraps, 1);
        assert_eq!(stats.checked, 300);
        assert_eq!(stats.correct, 300);
    }
}

#[test]
fn three_robots_with_odometry_and_lidar_noise() {
    // 1 cm and 0.01 rad of odometry error per tick (cumulative in the odom frame), σ = 1 cm lidar.
    for stats in run(&three_robots(), 300, 0.01, 0.01) {
        assert_eq!(stats.accuracy(), Some(1.0));
        assert_eq!(stats.bootstraps, 1);
    }
}

#[test]
fn near_tie_broken_by_heading() {
    let mut id = SelfIdentifier::new(IdentifyConfig::default());
    let a0 = Pose2::new(1.0, 1.0, 0.0);
    let b0 = Pose2::new(1.6, 1.8, PI);
    let scan = truth_scan(a0, &[b0]);
    let first = id.identify(Pose2::default(), &scan, &[b0, a0]).unwrap();
    assert_eq!((first.self_index, first.method), (1, Method::Bootstrap));
    // Odometry claims 0.1 m forward, but A actually slid 0.11 m sideways; B, heading the other
    // way, sits 0.1099 m from the prediction on the other side: B is nearer by 0.1 mm.
    let predicted = Pose2::new(1.1, 1.0, 0.0);
    let a1 = Pose2::new(1.1, 1.0 - 0.11, 0.0);
    let b1 = Pose2::new(1.1, 1.0 + 0.1099, PI);
    assert_eq!(id.predict(Pose2::new(0.1, 0.0, 0.0)), Some(predicted));
    let second = id
        .identify(Pose2::new(0.1, 0.0, 0.0), &scan, &[b1, a1])
        .unwrap();
    assert_eq!(second.method, Method::Tracking);
    assert_eq!(second.self_index, 1);
    assert_eq!(second.others, vec![b1]);
    assert!((second.margin_m - 0.0001).abs() < 1e-9);
}

#[test]
fn clear_nearest_wins_over_heading() {
    let mut id = SelfIdentifier::new(IdentifyConfig::default());
    let a0 = Pose2::new(1.0, 1.0, 0.0);
    let b0 = Pose2::new(1.2, 1.2, 0.0);
    id.identify(Pose2::default(), &truth_scan(a0, &[b0]), &[a0, b0])
        .unwrap();
    // A turned in place by π (odometry agrees); B's heading now matches the old one better but it
    // is 0.28 m away.
    let a1 = Pose2::new(1.0, 1.0, PI);
    let id1 = id
        .identify(Pose2::new(0.0, 0.0, PI), &[], &[b0, a1])
        .unwrap();
    assert_eq!((id1.self_index, id1.method), (1, Method::Tracking));
    assert!((id1.margin_m - 0.2f64.hypot(0.2)).abs() < 1e-9);
}

#[test]
fn bootstrap_picks_the_right_robot_from_the_scan() {
    let poses = [
        Pose2::new(0.4, 0.6, 0.3),
        Pose2::new(1.9, 1.1, 2.0),
        Pose2::new(1.0, 2.0, -1.2),
        Pose2::new(1.2, 1.0, -2.8),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for n in 2..=poses.len() {
        for me in 0..n {
            let others: Vec<Pose2> = (0..n).filter(|&k| k != me).map(|k| poses[k]).collect();
            for noisy in [false, true] {
                let sigma_m = if noisy { 0.01 } else { 0.0 };
                let scan = noisy_scan(poses[me], &others, &mut rng, sigma_m);
                let mut list: Vec<Pose2> = poses[..n].to_vec();
                list.reverse();
                let mut id = SelfIdentifier::new(IdentifyConfig::default());
                // Odometry is irrelevant to a bootstrap.
                let got = id
                    .identify(Pose2::new(5.0, -3.0, 1.0), &scan, &list)
                    .unwrap();
                assert_eq!(got.method, Method::Bootstrap);
                assert_eq!(
                    got.self_pose, poses[me],
                    "n = {n}, me = {me}, noisy = {noisy}"
                );
                assert!(got.margin_m > 0.05, "margin {}", got.margin_m);
            }
        }
    }
}

#[test]
fn bootstrap_with_a_robot_right_in_front() {
    // The other robot blocks a wide sector of my scan (0.3 m ahead).
    let me = Pose2::new(1.0, 1.0, 0.0);
    let other = Pose2::new(1.3, 1.0, PI);
    let scan = truth_scan(me, &[other]);
    let mut id = SelfIdentifier::new(IdentifyConfig::default());
    let got = id.identify(Pose2::default(), &scan, &[other, me]).unwrap();
    assert_eq!(got.self_index, 1);
}

#[test]
fn lost_track_after_a_respawn_bootstraps() {
    let mut id = SelfIdentifier::new(IdentifyConfig::default());
    let a = Pose2::new(0.5, 0.5, 0.0);
    let b = Pose2::new(2.0, 2.0, PI);
    id.identify(Pose2::default(), &truth_scan(a, &[b]), &[a, b])
        .unwrap();
    // Respawned elsewhere: odometry restarts at zero, the arena pose jumped 1.2 m.
    let a2 = Pose2::new(1.7, 0.5, FRAC_PI_2);
    let got = id
        .identify(Pose2::default(), &truth_scan(a2, &[b]), &[b, a2])
        .unwrap();
    assert_eq!((got.self_index, got.method), (1, Method::Bootstrap));
    assert_eq!(id.stats().bootstraps, 2);
    // An explicit reset also bootstraps.
    id.reset();
    let got = id
        .identify(Pose2::default(), &truth_scan(a2, &[b]), &[a2, b])
        .unwrap();
    assert_eq!((got.self_index, got.method), (0, Method::Bootstrap));
}

#[test]
fn symmetric_start_is_flagged_and_retried() {
    // B is A rotated by π about the arena's centre: one scan cannot tell them apart.
    let a = Pose2::new(0.8, 1.0, 0.4);
    let b = Pose2::new(SIDE_M - 0.8, SIDE_M - 1.0, 0.4 + PI);
    let mut id = SelfIdentifier::new(IdentifyConfig::default());
    let first = id
        .identify(Pose2::default(), &truth_scan(a, &[b]), &[a, b])
        .unwrap();
    assert!(first.margin_m < 1e-6, "margin {}", first.margin_m);
    // A moves, B does not: the symmetry breaks and the retried bootstrap finds A.
    let a1 = Pose2::new(1.0, 1.0, 0.4);
    let o1 = odom(a, a1);
    let second = id.identify(o1, &truth_scan(a1, &[b]), &[b, a1]).unwrap();
    assert_eq!((second.self_index, second.method), (1, Method::Bootstrap));
    assert!(second.margin_m > 0.02);
    let a2 = Pose2::new(1.2, 1.0, 0.4);
    let third = id
        .identify(odom(a, a2), &truth_scan(a2, &[b]), &[a2, b])
        .unwrap();
    assert_eq!((third.self_index, third.method), (0, Method::Tracking));
}

#[test]
fn errors_leave_the_state_unchanged() {
    let mut id = SelfIdentifier::new(IdentifyConfig::default());
    assert_eq!(
        id.identify(Pose2::default(), &[1.0], &[]),
        Err(IdentifyError::EmptyPoseList)
    );
    let bad = Pose2::new(f64::NAN, 0.0, 0.0);
    assert!(matches!(
        id.identify(Pose2::default(), &[1.0], &[Pose2::default(), bad]),
        Err(IdentifyError::NonFinitePose { index: 1, .. })
    ));
    assert!(matches!(
        id.identify(bad, &[1.0], &[Pose2::default()]),
        Err(IdentifyError::NonFiniteOdometry(_))
    ));
    assert_eq!(
        id.identify(
            Pose2::default(),
            &[],
            &[Pose2::default(), Pose2::new(1.0, 1.0, 0.0)]
        ),
        Err(IdentifyError::UnusableScan { rays: 0 })
    );
    assert_eq!(id.stats(), IdentifyStats::default());
    assert_eq!(id.stats().accuracy(), None);
    // A single robot needs no scan at all... except to bootstrap, which is then trivial.
    let solo = id
        .identify(Pose2::default(), &[2.0], &[Pose2::new(1.0, 1.0, 0.0)])
        .unwrap();
    assert_eq!((solo.self_index, solo.margin_m), (0, f64::INFINITY));
}
