use std::borrow::Cow;
use std::f64::consts::{FRAC_PI_2, PI};

use super::*;
use crate::expected_scan::ScanModel;

// ----------------------------------------------------------------- the dodgy_2d reference

/// Largest |Δv| (m/s) allowed between this f64 ORCA and dodgy_2d's f32 one on the same state:
/// 0.04 % of the 0.25 m/s speed, 64× the largest difference measured, 1.6e-6 m/s (each
/// scenario's is printed by `orca_matches_dodgy_2d_on_shared_scenarios`).
const REFERENCE_TOLERANCE_MPS: f64 = 1e-4;

fn geometry() -> OrcaGeometry {
    OrcaConfig::default().geometry(0.5)
}

/// dodgy_2d's ORCA velocity for `me` among `others`, inside the room given as a closed
/// clockwise polygon (the outside solid), each robot a disc of half the combined radius with
/// equal responsibility.
fn dodgy_velocity(
    me: &OrcaAgent,
    others: &[OrcaAgent],
    preferred: [f64; 2],
    g: &OrcaGeometry,
) -> [f64; 2] {
    use dodgy_2d::{Agent, AvoidanceOptions, Obstacle, Vec2};
    let v = |a: [f64; 2]| Vec2::new(a[0] as f32, a[1] as f32);
    let agent = |a: &OrcaAgent| Agent {
        position: v(a.position),
        velocity: v(a.velocity),
        radius: (g.combined_radius_m / 2.0) as f32,
        avoidance_responsibility: 1.0,
    };
    let s = g.arena_side_m as f32;
    let room = Obstacle::Closed {
        vertices: vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(0.0, s),
            Vec2::new(s, s),
            Vec2::new(s, 0.0),
        ],
    };
    let neighbours: Vec<Cow<'_, Agent>> = others.iter().map(|o| Cow::Owned(agent(o))).collect();
    let out = agent(me).compute_avoiding_velocity(
        &neighbours,
        &[Cow::Owned(room)],
        v(preferred),
        g.max_speed_mps as f32,
        g.time_step_s as f32,
        &AvoidanceOptions {
            obstacle_margin: g.wall_margin_m as f32,
            time_horizon: g.time_horizon_s as f32,
            obstacle_time_horizon: g.obstacle_time_horizon_s as f32,
        },
    );
    [f64::from(out.x), f64::from(out.y)]
}

/// A robot of a reference scenario: where it starts, where it heads, how fast it would like to.
#[derive(Clone, Copy)]
struct Walker {
    start: [f64; 2],
    goal: [f64; 2],
    speed_mps: f64,
}

fn walker(start: [f64; 2], goal: [f64; 2]) -> Walker {
    Walker {
        start,
        goal,
        speed_mps: 0.25,
    }
}

fn toward(from: [f64; 2], goal: [f64; 2], speed: f64) -> [f64; 2] {
    let (dx, dy) = (goal[0] - from[0], goal[1] - from[1]);
    let d = dx.hypot(dy);
    if d < 1e-9 {
        return [0.0; 2];
    }
    let s = speed.min(d) / d;
    [dx * s, dy * s]
}

fn gap(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// What one scenario's run against the reference showed.
#[derive(Debug, Default)]
struct Agreement {
    solves: usize,
    /// Solves whose velocity is not the preferred one (some line bound).
    constrained: usize,
    max_difference_mps: f64,
    min_separation_m: f64,
}

/// Runs `walkers` for `steps` time steps with this module's ORCA (dodgy_2d's share, so that
/// every line is the reference's), comparing every robot's velocity at every step with
/// dodgy_2d's on the same state.
fn run_against_reference(walkers: &[Walker], steps: usize) -> Agreement {
    let g = geometry();
    let mut agents: Vec<OrcaAgent> = walkers
        .iter()
        .map(|w| OrcaAgent {
            position: w.start,
            velocity: toward(w.start, w.goal, w.speed_mps),
        })
        .collect();
    let mut a = Agreement {
        min_separation_m: f64::INFINITY,
        ..Agreement::default()
    };
    for step in 0..steps {
        let mut next = Vec::with_capacity(agents.len());
        for (i, me) in agents.iter().enumerate() {
            let others: Vec<OrcaAgent> = agents
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, o)| *o)
                .collect();
            let preferred = toward(me.position, walkers[i].goal, walkers[i].speed_mps);
            let ours = orca_velocity_with_share(me, &others, preferred, &g, 1.0);
            let reference = dodgy_velocity(me, &others, preferred, &g);
            let difference = gap(ours, reference);
            assert!(
                difference <= REFERENCE_TOLERANCE_MPS,
                "step {step}, robot {i}: ours {ours:?}, dodgy_2d {reference:?} (|Δ| {difference})"
            );
            a.solves += 1;
            a.max_difference_mps = a.max_difference_mps.max(difference);
            if gap(ours, preferred) > 1e-6 {
                a.constrained += 1;
            }
            next.push(ours);
        }
        for (agent, v) in agents.iter_mut().zip(next) {
            agent.velocity = v;
            agent.position[0] += v[0] * g.time_step_s;
            agent.position[1] += v[1] * g.time_step_s;
        }
        for i in 0..agents.len() {
            for j in i + 1..agents.len() {
                a.min_separation_m = a
                    .min_separation_m
                    .min(gap(agents[i].position, agents[j].position));
            }
        }
    }
    a
}

#[test]
fn orca_matches_dodgy_2d_on_shared_scenarios() {
    let scenarios: [(&str, Vec<Walker>); 6] = [
        (
            // 2 cm off the line: an exactly symmetric head-on is a tie that RVO2 and dodgy_2d
            // break on opposite sides.
            "head-on",
            vec![
                walker([0.5, 1.25], [2.0, 1.25]),
                walker([2.0, 1.27], [0.5, 1.27]),
            ],
        ),
        (
            // Not quite symmetric either (the same tie).
            "crossing",
            vec![
                walker([0.4, 1.25], [2.1, 1.25]),
                walker([1.25, 0.45], [1.25, 2.1]),
            ],
        ),
        (
            "overtaking",
            vec![
                walker([0.4, 1.25], [2.1, 1.25]),
                Walker {
                    speed_mps: 0.08,
                    ..walker([0.9, 1.27], [2.1, 1.27])
                },
            ],
        ),
        (
            // Into the left wall at a slant, a second robot coming along it.
            "near a wall",
            vec![
                walker([0.6, 1.2], [-1.0, 0.9]),
                walker([0.35, 0.3], [0.35, 2.4]),
            ],
        ),
        ("corner", vec![walker([0.5, 0.6], [-1.0, -1.2])]),
        (
            // Four robots swapping corners through the centre, slightly off symmetry.
            "4 agents",
            vec![
                walker([0.5, 0.5], [2.0, 2.02]),
                walker([2.0, 2.0], [0.52, 0.5]),
                walker([0.5, 2.0], [2.0, 0.49]),
                walker([2.01, 0.5], [0.5, 2.0]),
            ],
        ),
    ];
    for (name, walkers) in scenarios {
        let a = run_against_reference(&walkers, 16);
        println!("{name}: {a:?}");
        assert!(
            a.constrained >= 4,
            "{name}: too few constrained solves to mean anything: {a:?}"
        );
        if walkers.len() > 1 {
            assert!(
                a.min_separation_m > 0.25,
                "{name}: ORCA let robots collide: {a:?}"
            );
        }
    }
}

#[test]
fn collision_lines_match_dodgy_2d() {
    // Already overlapping robots (0.2 m apart, less than 0.33), and a robot inside a wall's
    // margin: the one-time-step cut-off circle and the wall's "no deeper" line.
    let g = geometry();
    let cases = [
        (
            OrcaAgent {
                position: [1.0, 1.0],
                velocity: [0.25, 0.0],
            },
            vec![OrcaAgent {
                position: [1.2, 1.02],
                velocity: [-0.2, 0.05],
            }],
            [0.25, 0.0],
        ),
        (
            OrcaAgent {
                position: [0.15, 1.0],
                velocity: [-0.2, 0.1],
            },
            vec![],
            [-0.2, 0.15],
        ),
        (
            OrcaAgent {
                position: [2.4, 2.38],
                velocity: [0.1, 0.1],
            },
            vec![OrcaAgent {
                position: [2.2, 2.35],
                velocity: [0.0, 0.0],
            }],
            [0.2, 0.15],
        ),
    ];
    for (me, others, preferred) in cases {
        let ours = orca_velocity_with_share(&me, &others, preferred, &g, 1.0);
        let reference = dodgy_velocity(&me, &others, preferred, &g);
        assert!(
            gap(ours, reference) <= REFERENCE_TOLERANCE_MPS,
            "{me:?}: ours {ours:?}, dodgy_2d {reference:?}"
        );
        assert!(gap(ours, preferred) > 1e-3, "the case must constrain");
    }
}

#[test]
fn rvo2_share_is_half_of_u_outside_the_obstacle_and_inside() {
    let g = geometry();
    // Outside: converging slowly, far apart. Inside: head-on at full speed.
    let outside = (
        OrcaAgent {
            position: [0.5, 1.0],
            velocity: [0.1, 0.0],
        },
        OrcaAgent {
            position: [2.0, 1.3],
            velocity: [-0.1, 0.0],
        },
    );
    let inside = (
        OrcaAgent {
            position: [0.8, 1.25],
            velocity: [0.25, 0.0],
        },
        OrcaAgent {
            position: [1.7, 1.27],
            velocity: [-0.25, 0.0],
        },
    );
    for (me, other, is_inside) in [(outside.0, outside.1, false), (inside.0, inside.1, true)] {
        let half = agent_line(&me, &other, &g, 0.5);
        let full = agent_line(&me, &other, &g, 1.0);
        assert_eq!(half.direction, full.direction);
        let v = V2::of(me.velocity);
        let (u_half, u_full) = (half.point - v, full.point - v);
        if is_inside {
            // dodgy_2d also takes half inside.
            assert_eq!(u_half, u_full);
        } else {
            assert!(
                (u_half * 2.0 - u_full).abs() < 1e-15,
                "{u_half:?} {u_full:?}"
            );
            assert!(u_full.abs() > 1e-3);
        }
        // Reciprocity: the other robot's line mirrors mine (same u, opposite sign).
        let theirs = agent_line(&other, &me, &g, 0.5);
        let u_theirs = theirs.point - V2::of(other.velocity);
        assert!((u_theirs + u_half).abs() < 1e-12, "{u_theirs:?} {u_half:?}");
    }
}

#[test]
fn wall_lines_are_the_shifted_walls() {
    let g = geometry();
    let tau = g.obstacle_time_horizon_s;
    let m = g.wall_margin_m;
    // Inside, clear of every wall: four lines, v·n ≤ (d − m)/τ for each wall.
    let lines = wall_lines([0.5, 2.0], &g);
    assert_eq!(lines.len(), 4);
    let bound = |l: &OrcaLine| {
        // The normal towards the wall is the right of the direction: (dy, −dx).
        let n = [l.direction[1], -l.direction[0]];
        (n, l.point[0] * n[0] + l.point[1] * n[1])
    };
    let expected = [
        ([-1.0, 0.0], 0.5),
        ([0.0, 1.0], 0.5),
        ([1.0, 0.0], 2.0),
        ([0.0, -1.0], 2.0),
    ];
    for (line, (normal, d)) in lines.iter().zip(expected) {
        let (n, b) = bound(line);
        assert!(gap(n, normal) < 1e-12, "{n:?} vs {normal:?}");
        assert!(
            (b - (d - m) / tau).abs() < 1e-12,
            "{b} vs {}",
            (d - m) / tau
        );
    }
    // Within the margin of the left wall: only velocities that do not go deeper.
    let lines = wall_lines([0.1, 1.0], &g);
    assert_eq!(lines[0].point, [0.0, 0.0]);
    assert_eq!(lines[0].direction, [0.0, -1.0]);
    // Outside the room through the left wall: that wall gives no line.
    assert_eq!(wall_lines([-0.1, 1.0], &g).len(), 3);
}

#[test]
fn free_space_keeps_the_preferred_velocity_and_walls_deflect_it() {
    // A wall horizon of 2 s: with the default 4 s the walls bind even at the centre.
    let g = OrcaGeometry {
        obstacle_time_horizon_s: 2.0,
        ..geometry()
    };
    let me = OrcaAgent {
        position: [1.25, 1.25],
        velocity: [0.25, 0.0],
    };
    assert_eq!(orca_velocity(&me, &[], [0.25, 0.0], &g), [0.25, 0.0]);
    // Heading straight into the right wall from 0.4 m: the velocity towards it is cut to
    // (d − m)/τ and the rest stays as near the preferred velocity as possible.
    let me = OrcaAgent {
        position: [2.1, 1.25],
        velocity: [0.25, 0.0],
    };
    let v = orca_velocity(&me, &[], [0.25, 0.0], &g);
    let limit = (0.4 - g.wall_margin_m) / g.obstacle_time_horizon_s;
    assert!((v[0] - limit).abs() < 1e-12, "{v:?}");
    assert!(v[1].abs() < 1e-12, "{v:?}");
    // A slanted approach slides along the wall at up to the maximum speed.
    let v = orca_velocity(&me, &[], [0.2, 0.15], &g);
    assert!((v[0] - limit).abs() < 1e-12 && v[1] > 0.14, "{v:?}");
    assert!(v[0].hypot(v[1]) <= g.max_speed_mps + 1e-12);
}

#[test]
fn full_speed_velocity_keeps_the_speed_and_the_permitted_side() {
    let g = OrcaGeometry {
        obstacle_time_horizon_s: 2.0,
        ..geometry()
    };
    let s = g.max_speed_mps;
    // Free space: the heading itself.
    let me = OrcaAgent {
        position: [1.25, 1.25],
        velocity: [0.0, 0.25],
    };
    let v = full_speed_velocity(&me, &[], FRAC_PI_2, &g).unwrap();
    assert!(gap(v, [0.0, 0.25]) < 1e-15, "{v:?}");
    // Straight at the right wall from 0.4 m: the nearest full-speed direction whose velocity
    // towards the wall is at most (d − m)/τ, the clockwise one of the two (the first arc end).
    let me = OrcaAgent {
        position: [2.1, 1.25],
        velocity: [0.25, 0.0],
    };
    let limit = (0.4 - g.wall_margin_m) / g.obstacle_time_horizon_s;
    let v = full_speed_velocity(&me, &[], 0.0, &g).unwrap();
    assert!((v[0] - limit).abs() < 1e-12, "{v:?}");
    assert!((v[0].hypot(v[1]) - s).abs() < 1e-12 && v[1] < 0.0, "{v:?}");
    // Heading slightly up: the counter-clockwise side, nearer.
    let v = full_speed_velocity(&me, &[], 0.1, &g).unwrap();
    assert!((v[0] - limit).abs() < 1e-12 && v[1] > 0.0, "{v:?}");
    // Every line holds it.
    for line in orca_lines(&me, &[], &g) {
        let (p, d) = (V2::of(line.point), V2::of(line.direction));
        assert!(d.det(V2::of(v) - p) >= -1e-12);
    }
    // Within the margin (0.25 m from the wall): get out at (m − d)/τ, not just go no deeper.
    let me = OrcaAgent {
        position: [2.25, 1.25],
        velocity: [0.0, 0.25],
    };
    let v = full_speed_velocity(&me, &[], FRAC_PI_2, &g).unwrap();
    let out = (0.25 - g.wall_margin_m) / g.obstacle_time_horizon_s;
    assert!(
        out < 0.0 && (v[0] - out).abs() < 1e-12 && v[1] > 0.0,
        "{v:?}"
    );
    // An overlapping robot rushing in within one time step of 0.5 s forbids the whole circle
    // (RVO2's way out of the overlap: v_x ≥ 0.305 m/s); the least violation is then +x.
    let g = OrcaGeometry {
        time_step_s: 0.5,
        ..g
    };
    let me = OrcaAgent {
        position: [1.0, 1.0],
        velocity: [0.0, 0.0],
    };
    let other = OrcaAgent {
        position: [1.1, 1.0],
        velocity: [-0.25, 0.0],
    };
    assert_eq!(
        full_speed_velocity(&me, &[other], 0.0, &g),
        Some([0.25, 0.0])
    );
    let v = full_speed_velocity(&me, &[other], 2.0, &g).unwrap();
    assert!(v[0] > 0.2499, "{v:?}");
    let g = OrcaGeometry {
        max_speed_mps: 0.0,
        ..g
    };
    assert_eq!(full_speed_velocity(&me, &[], 0.0, &g), None);
}

#[test]
fn an_infeasible_crowd_falls_back_to_the_least_violation() {
    // Boxed in by three robots rushing at it: no velocity satisfies every line; linear
    // program 3 still answers within the speed limit, and never into the wall.
    let g = geometry();
    let me = OrcaAgent {
        position: [0.4, 1.25],
        velocity: [0.0, 0.0],
    };
    let others = [
        OrcaAgent {
            position: [0.82, 1.25],
            velocity: [-0.25, 0.0],
        },
        OrcaAgent {
            position: [0.45, 1.67],
            velocity: [0.0, -0.25],
        },
        OrcaAgent {
            position: [0.45, 0.83],
            velocity: [0.0, 0.25],
        },
    ];
    let v = orca_velocity(&me, &others, [0.25, 0.0], &g);
    assert!(v.iter().all(|x| x.is_finite()));
    assert!(v[0].hypot(v[1]) <= g.max_speed_mps + 1e-9, "{v:?}");
    let wall = (0.4 - g.wall_margin_m) / g.obstacle_time_horizon_s;
    assert!(-v[0] <= wall + 1e-12, "{v:?} goes into the wall");
    let reference = dodgy_velocity(&me, &others, [0.25, 0.0], &g);
    let ours = orca_velocity_with_share(&me, &others, [0.25, 0.0], &g, 1.0);
    assert!(
        gap(ours, reference) <= REFERENCE_TOLERANCE_MPS,
        "{ours:?} {reference:?}"
    );
}

#[test]
fn exact_head_on_is_reciprocal() {
    // Mirror-symmetric head-on: each robot deviates to its own side by the same amount (no
    // random tie-break), and the pair stays apart.
    let g = geometry();
    let a = OrcaAgent {
        position: [0.75, 1.25],
        velocity: [0.25, 0.0],
    };
    let b = OrcaAgent {
        position: [1.75, 1.25],
        velocity: [-0.25, 0.0],
    };
    let va = orca_velocity(&a, &[b], [0.25, 0.0], &g);
    let vb = orca_velocity(&b, &[a], [-0.25, 0.0], &g);
    assert!(gap(va, [-vb[0], -vb[1]]) < 1e-12, "{va:?} {vb:?}");
    assert!(va[1].abs() > 0.01, "no deviation: {va:?}");
}

#[test]
fn a_zero_length_collision_direction_is_deterministic() {
    let g = geometry();
    // Relative velocity exactly relative position / time step: RVO2 would divide by zero.
    let me = OrcaAgent {
        position: [1.0, 1.0],
        velocity: [0.1, 0.0],
    };
    let other = OrcaAgent {
        position: [1.05, 1.0],
        velocity: [0.0, 0.0],
    };
    let g1 = OrcaGeometry {
        time_step_s: 0.5,
        ..g
    };
    let line = agent_line(&me, &other, &g1, 0.5);
    assert!(line.point.x.is_finite() && line.point.y.is_finite());
    // Pushed straight away from the other robot (−x).
    assert!(line.point.x < me.velocity[0]);
    let v = orca_velocity(&me, &[other], [0.25, 0.0], &g1);
    assert_eq!(v, orca_velocity(&me, &[other], [0.25, 0.0], &g1));
    assert!(v[0] < 0.0, "{v:?}");
}

// ------------------------------------------------------------------- estimation, actions

#[test]
fn velocities_match_nearest_previous_poses_excluding_self() {
    let previous = [
        Pose2::new(1.0, 1.0, 0.0), // previous self
        Pose2::new(2.0, 1.0, 0.0),
        Pose2::new(1.0, 2.0, 0.0),
    ];
    // Shuffled; robot at (1.0, 2.0) moved to (1.2, 2.0); the other one moved 0.1 towards the
    // previous self's spot but must not be matched to it.
    let poses = [
        Pose2::new(1.2, 2.0, 0.0),
        Pose2::new(1.25, 1.0, 0.0), // self now
        Pose2::new(1.5, 1.0, 0.0),
    ];
    let v = estimate_velocities(Some((&previous, 0)), &poses, 1, 0.5, 0.5);
    assert!(gap(v[0], [0.4, 0.0]) < 1e-12, "{v:?}");
    assert!(gap(v[1], [0.5, 0.0]) < 1e-12, "{v:?}");
    // (1.5, 1.0): nearest but previous self is (1.0, 1.0) at 0.5; (2.0, 1.0) is also 0.5 — the
    // self is excluded, so it is (2.0, 1.0): −1 m/s, above the 0.5 m/s gate: no match.
    assert_eq!(v[2], [0.0, 0.0]);
    let v = estimate_velocities(Some((&previous, 0)), &poses, 1, 0.5, 1.5);
    assert!(gap(v[2], [-1.0, 0.0]) < 1e-12, "{v:?}");
    // No previous list: every velocity zero.
    assert_eq!(
        estimate_velocities(None, &poses, 1, 1.0, 0.5),
        vec![[0.0; 2]; 3]
    );
}

#[test]
fn the_action_is_the_heading_after_one_tick_nearest_the_orca_direction() {
    let turn = 0.5;
    // Straight ahead, or within half a turn of it: straight.
    assert_eq!(action_for_velocity(0.0, [0.25, 0.0], turn, 1.0), 1);
    assert_eq!(action_for_velocity(0.0, [0.25, 0.06], turn, 1.0), 1);
    // Beyond half a turn to the left: +turn (index 2); to the right: −turn (index 0).
    assert_eq!(action_for_velocity(0.0, [0.2, 0.15], turn, 1.0), 2);
    assert_eq!(action_for_velocity(0.0, [0.2, -0.15], turn, 1.0), 0);
    // Behind: the nearer turn, across the ±π seam.
    assert_eq!(action_for_velocity(0.0, [-0.25, -0.01], turn, 1.0), 0);
    assert_eq!(action_for_velocity(0.0, [-0.25, 0.01], turn, 1.0), 2);
    assert_eq!(action_for_velocity(3.0, [-0.25, -0.01], turn, 1.0), 1);
    // No speed, or no turn rate (a three-way tie): straight.
    assert_eq!(action_for_velocity(1.0, [0.0, 0.0], turn, 1.0), 1);
    assert_eq!(action_for_velocity(1.0, [0.0, -0.25], 0.0, 1.0), 1);
    // The period scales the turn: a turn is worth it beyond half of ω·period.
    let slant = [0.2f64.cos(), 0.2f64.sin()];
    assert_eq!(action_for_velocity(0.0, slant, 0.15, 1.0), 2);
    assert_eq!(action_for_velocity(0.0, slant, 0.15, 4.0), 1);
}

#[test]
fn period_and_config_checks() {
    assert_eq!(period_from_stamp(0, 0.0), None);
    assert_eq!(period_from_stamp(4, 2.0), Some(0.5));
    assert_eq!(period_from_stamp(3, f64::NAN), None);
    assert!(OrcaConfig::default().validate().is_ok());
    let bad = OrcaConfig {
        time_horizon_s: 0.0,
        ..OrcaConfig::default()
    };
    let e = OrcaPolicy::new(bad).unwrap_err();
    assert_eq!(e.name, "time_horizon_s");
    assert!(e.to_string().contains("> 0"), "{e}");
    let bad = OrcaConfig {
        linear_mps: -1.0,
        ..OrcaConfig::default()
    };
    assert_eq!(bad.validate().unwrap_err().name, "linear_mps");
    // serde: every field by name, defaults for missing ones.
    let json = serde_json::to_value(OrcaConfig::default()).unwrap();
    assert_eq!(json["arena_side_m"], 2.5);
    let back: OrcaConfig = serde_json::from_str(r#"{"turn_radps": 0.5}"#).unwrap();
    assert_eq!(
        back,
        OrcaConfig {
            turn_radps: 0.5,
            ..OrcaConfig::default()
        }
    );
}

// ------------------------------------------------------------------------------ the policy

/// The pinned scenario, shared with `agent-py/tests/test_orca.py`: three robots on open-loop
/// straight lines (robot 0, the agent, along +x; robot 1 head-on 5 cm off its line; robot 2
/// crossing from below), the list rotated left by `t mod 3` each tick, robot 0's odometry
/// starting at its spawn pose, its scan the core's expected scan (as f32), stamp `t` s.
fn scenario_poses(t: u64) -> Vec<Pose2> {
    let s = t as f64;
    vec![
        Pose2::new(0.5 + 0.25 * s, 1.25, 0.0),
        Pose2::new(2.0 - 0.25 * s, 1.3, PI),
        Pose2::new(1.25, 0.3 + 0.2 * s, FRAC_PI_2),
    ]
}

fn scenario_decisions(policy: &mut OrcaPolicy, ticks: u64) -> Vec<OrcaDecision> {
    let model = ScanModel::default();
    (0..ticks)
        .map(|t| {
            let truth = scenario_poses(t);
            let scan: Vec<f32> = model
                .expected_scan(truth[0], &truth[1..], 360)
                .iter()
                .map(|&r| r as f32)
                .collect();
            let mut poses = truth.clone();
            poses.rotate_left((t % 3) as usize);
            let odom = Pose2::new(0.25 * t as f64, 0.0, 0.0);
            policy
                .decide(&OrcaInput {
                    tick: t,
                    episode: 0,
                    stamp_s: t as f64,
                    odom,
                    scan: &scan,
                    poses: &poses,
                })
                .unwrap()
        })
        .collect()
}

/// The actions robot 0 chooses on the pinned scenario with `--turn-radps 0.5` (the Python test
/// pins the same list).
const PINNED_ACTIONS: [usize; 8] = [2, 1, 2, 2, 2, 0, 0, 0];

/// Two of its steering velocities, exactly (the Python test pins them too).
const PINNED_STEERING: [(usize, [f64; 2]); 2] = [
    (2, [-0.15219035725218016, 0.1983383350728088]),
    (6, [-0.08176758220713136, -0.23625000000000004]),
];

#[test]
fn pinned_scenario_decisions() {
    let config = OrcaConfig {
        turn_radps: 0.5,
        ..OrcaConfig::default()
    };
    let mut policy = OrcaPolicy::new(config).unwrap();
    let decisions = scenario_decisions(&mut policy, 8);
    for (t, d) in decisions.iter().enumerate() {
        println!(
            "t {t}: action {} self {} v {:?} orca {:?} steering {:?}",
            d.action, d.self_index, d.own_velocity, d.orca_velocity, d.steering_velocity
        );
        // Self found every tick where the rotation put it.
        assert_eq!(d.self_index, (3 - t % 3) % 3, "tick {t}");
        assert_eq!(d.neighbours, 2);
        assert_eq!(d.linear_mps, 0.25);
        assert_eq!(
            d.angular_radps,
            crate::action_angular_radps_with(d.action, 0.5).unwrap()
        );
    }
    // Velocities: zero on the first tick, then the true 0.25 m/s along +x.
    assert_eq!(decisions[0].own_velocity, [0.0, 0.0]);
    assert_eq!(decisions[0].period_s, 1.0);
    for d in &decisions[1..] {
        assert!(gap(d.own_velocity, [0.25, 0.0]) < 1e-12, "{d:?}");
    }
    let actions: Vec<usize> = decisions.iter().map(|d| d.action).collect();
    assert_eq!(actions, PINNED_ACTIONS, "{decisions:#?}");
    for (t, v) in PINNED_STEERING {
        assert_eq!(decisions[t].steering_velocity, v, "tick {t}");
    }
    // Same inputs, same outputs.
    let mut again = OrcaPolicy::new(config).unwrap();
    assert_eq!(scenario_decisions(&mut again, 8), decisions);
}

#[test]
fn the_list_order_does_not_matter() {
    let config = OrcaConfig::default();
    let model = ScanModel::default();
    let orders: [[usize; 4]; 3] = [[0, 1, 2, 3], [3, 1, 0, 2], [2, 3, 1, 0]];
    let mut results = Vec::new();
    for order in orders {
        let mut policy = OrcaPolicy::new(config).unwrap();
        let mut out = Vec::new();
        for t in 0..4u64 {
            let s = t as f64;
            let truth = [
                Pose2::new(0.6 + 0.25 * s, 1.2, 0.0),
                Pose2::new(1.9 - 0.2 * s, 1.25, PI),
                Pose2::new(1.3, 0.4 + 0.2 * s, FRAC_PI_2),
                Pose2::new(2.1, 2.1 - 0.1 * s, -FRAC_PI_2),
            ];
            let scan: Vec<f32> = model
                .expected_scan(truth[0], &truth[1..], 360)
                .iter()
                .map(|&r| r as f32)
                .collect();
            let poses: Vec<Pose2> = order.iter().map(|&i| truth[i]).collect();
            let d = policy
                .decide(&OrcaInput {
                    tick: t,
                    episode: 0,
                    stamp_s: s,
                    odom: Pose2::new(0.25 * s, 0.0, 0.0),
                    scan: &scan,
                    poses: &poses,
                })
                .unwrap();
            assert_eq!(order[d.self_index], 0);
            out.push((d.action, d.orca_velocity, d.own_velocity));
        }
        results.push(out);
    }
    assert_eq!(results[0], results[1]);
    assert_eq!(results[0], results[2]);
}

#[test]
fn gaps_and_episodes_forget_the_previous_list() {
    let mut policy = OrcaPolicy::new(OrcaConfig::default()).unwrap();
    let model = ScanModel::default();
    let input = |t: u64, episode: u32, poses: &[Pose2], scan: &[f32]| {
        (t, episode, poses.to_vec(), scan.to_vec())
    };
    let observe = |p: &mut OrcaPolicy,
                   (t, episode, poses, scan): (u64, u32, Vec<Pose2>, Vec<f32>)| {
        p.decide(&OrcaInput {
            tick: t,
            episode,
            stamp_s: t as f64 * 0.5,
            odom: Pose2::new(poses[0].x_m - 0.5, 0.0, 0.0),
            scan: &scan,
            poses: &poses,
        })
        .unwrap()
    };
    let at = |x: f64| {
        let poses = [Pose2::new(x, 1.0, 0.0), Pose2::new(2.0, 2.0, PI)];
        let scan: Vec<f32> = model
            .expected_scan(poses[0], &poses[1..], 360)
            .iter()
            .map(|&r| r as f32)
            .collect();
        (poses, scan)
    };
    let (p, s) = at(0.5);
    let d = observe(&mut policy, input(1, 0, &p, &s));
    assert_eq!(d.own_velocity, [0.0, 0.0]);
    assert_eq!(d.period_s, 0.5);
    let (p, s) = at(0.6);
    let d = observe(&mut policy, input(2, 0, &p, &s));
    assert!(gap(d.own_velocity, [0.2, 0.0]) < 1e-12, "{d:?}");
    // Tick 4 after tick 2: a gap, velocities zero again.
    let (p, s) = at(0.7);
    assert_eq!(
        observe(&mut policy, input(4, 0, &p, &s)).own_velocity,
        [0.0, 0.0]
    );
    let (p, s) = at(0.8);
    assert!(observe(&mut policy, input(5, 0, &p, &s)).own_velocity[0] > 0.0);
    // A new episode: forgotten too.
    let (p, s) = at(0.9);
    assert_eq!(
        observe(&mut policy, input(6, 1, &p, &s)).own_velocity,
        [0.0, 0.0]
    );
}
