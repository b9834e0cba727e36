//! The ground truth published on `<arena>/truth` each tick ([`arena_protocol::truth::Truth`]):
//! poses, reflex states and reflex triggers with robot ids, for viewers and recorders, never for
//! agents (the secure profile denies it to them).

use arena_protocol::truth::{Truth, TruthRobot};
use arena_sim::{Body, RobotTruth, SimConfig, StepEvents};

/// Ground truth of one tick: the state at `tick` (`before` the step, indexed by robot) and the
/// events of the period that followed; a non-finite `min_robot_distance_m` (no pair of robots)
/// is written as −1.
pub(super) fn truth_message(
    sim: &SimConfig,
    tick: u64,
    before: &[RobotTruth],
    events: &StepEvents,
) -> Truth {
    let robots = before
        .iter()
        .enumerate()
        .map(|(r, t)| TruthRobot {
            x_m: t.pose.x_m,
            y_m: t.pose.y_m,
            heading_rad: t.pose.heading_rad,
            reflex: t.reflex.as_str().to_string(),
            trigger: events
                .reflex_triggers
                .iter()
                .find(|trigger| trigger.robot == r)
                .map(|trigger| match trigger.cause {
                    Body::Robot(_) => "robot".to_string(),
                    Body::Wall => "wall".to_string(),
                }),
        })
        .collect();
    Truth {
        tick,
        arena_side_m: sim.arena_side_m,
        robot_radius_m: sim.robot_radius_m,
        robots,
        reflex_triggers: events.reflex_triggers.len(),
        contacts: events.contacts.len(),
        min_robot_distance_m: if events.min_robot_distance_m.is_finite() {
            events.min_robot_distance_m
        } else {
            -1.0
        },
    }
}
