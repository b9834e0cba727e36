//! The ground truth published on `<arena>/truth` each tick: poses and reflex states with robot
//! ids, for viewers and recorders, never for agents (the secure profile denies it to them).

use arena_sim::{RobotTruth, StepEvents};

/// Ground truth of one tick as JSON: the state at `tick` (`before` the step, indexed by robot)
/// and the event counts of the period that followed; a non-finite `min_robot_distance_m` (no
/// pair of robots) is written as −1.
pub(super) fn truth_json(tick: u64, before: &[RobotTruth], events: &StepEvents) -> String {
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
