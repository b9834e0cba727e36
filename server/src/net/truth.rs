//! What watchers read (`<arena>/truth`, [`arena_protocol::truth::Truth`], and the observation
//! copies `<arena>/truth/robot_<k>/obs`): poses, reflex states and reflex-trigger counts with
//! robot ids, for viewers and recorders — never for agents (the secure profile denies it to
//! them). Published at most `run.truth_rate_hz` times per wall-clock second: a watcher sees the
//! latest state, and the counts make up for the ticks it did not see; the records have every
//! tick.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use arena_protocol::telemetry::Telemetry;
use arena_protocol::truth::{TriggerTally, Truth, TruthRobot, REWARD_WINDOW_TICKS};
use arena_sim::{Body, RobotTruth, SimConfig, StepEvents};

/// Reflex triggers of one robot so far, and what its agent reported lately.
#[derive(Clone, Debug, Default)]
struct Counts {
    triggers: TriggerTally,
    rewards: VecDeque<f64>,
    cr: Option<f64>,
}

impl Counts {
    fn reward_mean(&self) -> Option<f64> {
        (!self.rewards.is_empty())
            .then(|| self.rewards.iter().sum::<f64>() / self.rewards.len() as f64)
    }
}

/// The watchers' side of the loop: trigger counts of every tick and when to publish next.
pub(super) struct Watch {
    /// Wall time between publications; zero: every tick.
    period: Duration,
    last_published: Option<Instant>,
    counts: Vec<Counts>,
}

impl Watch {
    /// For `robot_count` robots, publishing at most `rate_hz` times a second (0: every tick).
    pub(super) fn new(robot_count: usize, rate_hz: f64) -> Watch {
        Watch {
            period: if rate_hz > 0.0 {
                Duration::from_secs_f64(1.0 / rate_hz)
            } else {
                Duration::ZERO
            },
            last_published: None,
            counts: vec![Counts::default(); robot_count],
        }
    }

    /// Whether this tick, at `now` on the server's clock, is published: the first, any after a
    /// period has passed, the last.
    pub(super) fn due(&mut self, now: Instant, last_tick: bool) -> bool {
        let due = last_tick
            || self
                .last_published
                .is_none_or(|t| now.duration_since(t) >= self.period);
        if due {
            self.last_published = Some(now);
        }
        due
    }

    /// Counts the reflex triggers of the period after `tick` and keeps each agent's reported
    /// reward (the last [`REWARD_WINDOW_TICKS`]) and Cr of the tick.
    pub(super) fn count(
        &mut self,
        tick: u64,
        events: &StepEvents,
        telemetry: &[Option<(Telemetry, Option<bool>)>],
    ) {
        for (counts, entry) in self.counts.iter_mut().zip(telemetry) {
            let Some((t, _)) = entry else { continue };
            if let Some(reward) = t.reward {
                if counts.rewards.len() == REWARD_WINDOW_TICKS {
                    counts.rewards.pop_front();
                }
                counts.rewards.push_back(reward);
            }
            if t.cr.is_some() {
                counts.cr = t.cr;
            }
        }
        for trigger in &events.reflex_triggers {
            self.counts[trigger.robot]
                .triggers
                .add(tick, matches!(trigger.cause, Body::Robot(_)));
        }
    }

    /// Ground truth of one tick: the state at `tick` (`before` the step, indexed by robot),
    /// the counts up to the period that followed it (call [`Watch::count`] first) and that
    /// period's events; a non-finite `min_robot_distance_m` (no pair of robots) is written
    /// as −1.
    pub(super) fn message(
        &self,
        sim: &SimConfig,
        tick: u64,
        before: &[RobotTruth],
        events: &StepEvents,
    ) -> Truth {
        let robots = before
            .iter()
            .zip(&self.counts)
            .map(|(t, counts)| TruthRobot {
                x_m: t.pose.x_m,
                y_m: t.pose.y_m,
                heading_rad: t.pose.heading_rad,
                reflex: t.reflex.as_str().to_string(),
                collisions: counts.triggers.collisions,
                wall_triggers: counts.triggers.wall_triggers,
                last_trigger_tick: counts.triggers.last_trigger_tick(),
                last_trigger: counts.triggers.last_trigger(),
                reward_mean: counts.reward_mean(),
                cr: counts.cr,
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn publishes_the_first_tick_the_last_and_at_most_the_rate_in_between() {
        let start = Instant::now();
        let mut watch = Watch::new(1, 1.0);
        assert!(watch.due(start, false));
        assert!(!watch.due(start + Duration::from_millis(999), false));
        assert!(watch.due(start + Duration::from_millis(999), true));
        assert!(!watch.due(start + Duration::from_millis(1_998), false));
        assert!(watch.due(start + Duration::from_millis(1_999), false));
        let mut every = Watch::new(1, 0.0);
        assert!((0..10).all(|_| every.due(start, false)));
    }

    #[test]
    fn keeps_the_rolling_reward_and_the_last_cr() {
        let mut watch = Watch::new(2, 0.0);
        let events = StepEvents::default();
        for i in 0..250u64 {
            let t = Telemetry {
                tick: i,
                reward: Some(i as f64),
                cr: (i < 200).then_some(-0.2),
                ..Telemetry::default()
            };
            watch.count(i, &events, &[Some((t, None)), None]);
        }
        let robot = |r: usize| watch.counts[r].clone();
        // Mean of 150..=249; the Cr of the last tick that had one.
        assert_eq!(robot(0).reward_mean(), Some(199.5));
        assert_eq!(robot(0).cr, Some(-0.2));
        assert_eq!((robot(1).reward_mean(), robot(1).cr), (None, None));
    }
}
