//! Run metrics of docs/design.md §7, computed from the ground truth as the run goes: per segment of
//! `run.segment_ticks` ticks (the paper's 10 000) and robot, collisions (reflex triggers caused by
//! another robot, counted at their onset), wall triggers, physical contacts, and the mean and
//! standard deviation of the reward; the optimum segment; collisions from `run.window_start_tick`
//! (the paper's 40 000) to the end of the run.
//!
//! Two rewards are kept: `reward` computed by the server from the ground-truth frontal minimum
//! after the action (the paper's thresholds, so every run has it, scripted agents included), and
//! `agent_reward`, what the agent itself reported in its telemetry (its lidar is noisy). Standard
//! deviations are population ones (ddof = 0, as numpy's default).

use std::fs::File;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use arena_records::{optimum_segment, CsvRecord, RobotSegment, Segment, SegmentRow, Window};
use arena_sim::{Body, StepEvents};

pub use arena_records::Metrics as MetricsSummary;

#[derive(Clone, Debug, Default)]
struct Moments {
    count: u64,
    sum: f64,
    sum_sq: f64,
}

impl Moments {
    fn push(&mut self, x: f64) {
        self.count += 1;
        self.sum += x;
        self.sum_sq += x * x;
    }
    fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
    fn std(&self) -> Option<f64> {
        self.mean()
            .map(|m| (self.sum_sq / self.count as f64 - m * m).max(0.0).sqrt())
    }
}

#[derive(Clone, Debug, Default)]
struct Accumulator {
    collisions: u64,
    wall_triggers: u64,
    contacts: u64,
    reward: Moments,
    agent_reward: Moments,
}

/// Accumulates metrics tick by tick and appends `segments.csv` as segments complete.
pub struct Metrics {
    segment_ticks: u64,
    window_start_tick: u64,
    window_collisions: u64,
    current: Vec<Accumulator>,
    current_start: u64,
    next_tick: u64,
    done: Vec<Segment>,
    file: File,
}

impl Metrics {
    /// Creates `segments.csv` in `dir`.
    pub fn create(
        dir: &Path,
        robots: usize,
        segment_ticks: u64,
        window_start_tick: u64,
    ) -> Result<Self> {
        let path = dir.join("segments.csv");
        let mut file =
            File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        file.write_all(SegmentRow::header().as_bytes())?;
        Ok(Metrics {
            segment_ticks,
            window_start_tick,
            window_collisions: 0,
            current: vec![Accumulator::default(); robots],
            current_start: 0,
            next_tick: 0,
            done: Vec::new(),
            file,
        })
    }

    /// Adds tick `tick`: its events, each robot's ground-truth reward after the action (none at
    /// an episode's last tick, whose action was not applied), and the reward each agent
    /// reported (if it did).
    pub fn record_tick(
        &mut self,
        tick: u64,
        events: &StepEvents,
        truth_rewards: Option<&[f64]>,
        agent_rewards: &[Option<f64>],
    ) -> Result<()> {
        for trigger in &events.reflex_triggers {
            let seg = &mut self.current[trigger.robot];
            match trigger.cause {
                Body::Robot(_) => {
                    seg.collisions += 1;
                    if tick >= self.window_start_tick {
                        self.window_collisions += 1;
                    }
                }
                Body::Wall => seg.wall_triggers += 1,
            }
        }
        for contact in &events.contacts {
            self.current[contact.robot].contacts += 1;
            if let Body::Robot(other) = contact.other {
                self.current[other].contacts += 1;
            }
        }
        for (robot, seg) in self.current.iter_mut().enumerate() {
            if let Some(rewards) = truth_rewards {
                seg.reward.push(rewards[robot]);
            }
            if let Some(r) = agent_rewards[robot] {
                seg.agent_reward.push(r);
            }
        }
        self.next_tick = tick + 1;
        if self.next_tick - self.current_start == self.segment_ticks {
            self.close_segment(true)?;
        }
        Ok(())
    }

    fn close_segment(&mut self, complete: bool) -> Result<()> {
        let segment = self.done.len() as u64;
        let robots: Vec<RobotSegment> = self
            .current
            .iter()
            .map(|s| RobotSegment {
                collisions: s.collisions,
                wall_triggers: s.wall_triggers,
                contacts: s.contacts,
                reward_mean: s.reward.mean(),
                reward_std: s.reward.std(),
                agent_reward_mean: s.agent_reward.mean(),
                agent_reward_std: s.agent_reward.std(),
                agent_reward_count: s.agent_reward.count,
            })
            .collect();
        let summary = Segment {
            segment,
            start_tick: self.current_start,
            end_tick: self.next_tick,
            complete,
            collisions: robots.iter().map(|r| r.collisions).sum(),
            robots,
        };
        let mut text = Vec::new();
        for row in SegmentRow::of(&summary) {
            row.write_csv(&mut text);
        }
        self.file
            .write_all(&text)
            .context("cannot append to segments.csv")?;
        self.file.flush()?;
        self.done.push(summary);
        self.current
            .iter_mut()
            .for_each(|s| *s = Accumulator::default());
        self.current_start = self.next_tick;
        Ok(())
    }

    /// Closes a partial last segment (if any ticks are in it) and returns the summary.
    pub fn finish(&mut self) -> Result<MetricsSummary> {
        if self.next_tick > self.current_start {
            self.close_segment(false)?;
        }
        Ok(self.summary())
    }

    /// The metrics so far (complete segments only, plus the window).
    pub fn summary(&self) -> MetricsSummary {
        let optimum_segment = optimum_segment(&self.done).map(|i| self.done[i].segment);
        MetricsSummary {
            segments: self.done.clone(),
            optimum_segment,
            window: Window {
                start_tick: self.window_start_tick,
                end_tick: self.next_tick,
                collisions: (self.next_tick > self.window_start_tick)
                    .then_some(self.window_collisions),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena_sim::ReflexTrigger;

    fn trigger(robot: usize, cause: Body) -> StepEvents {
        StepEvents {
            reflex_triggers: vec![ReflexTrigger { robot, cause }],
            ..StepEvents::default()
        }
    }

    /// 25 ticks in segments of 10, window from tick 12.
    fn run(collision_ticks: &[(u64, usize)]) -> (MetricsSummary, String) {
        let dir = tempfile::tempdir().unwrap();
        let mut m = Metrics::create(dir.path(), 2, 10, 12).unwrap();
        for tick in 0..25 {
            let events = match collision_ticks.iter().find(|(t, _)| *t == tick) {
                Some(&(_, robot)) => trigger(robot, Body::Robot(1 - robot)),
                None if tick == 3 => trigger(0, Body::Wall),
                None => StepEvents::default(),
            };
            let reward = if tick % 2 == 0 { 1.0 } else { -1.0 };
            m.record_tick(tick, &events, Some(&[reward, 1.0]), &[Some(reward), None])
                .unwrap();
        }
        let summary = m.finish().unwrap();
        let csv = std::fs::read_to_string(dir.path().join("segments.csv")).unwrap();
        (summary, csv)
    }

    #[test]
    fn segments_window_and_optimum() {
        // Onsets at ticks 9 and 10 fall in segments 0 and 1; 11 is before the window, 12 in it.
        let (s, csv) = run(&[(9, 0), (10, 1), (11, 0), (12, 1), (24, 0)]);
        assert_eq!(s.segments.len(), 3);
        let counts: Vec<u64> = s.segments.iter().map(|g| g.collisions).collect();
        assert_eq!(counts, vec![1, 3, 1]);
        assert_eq!(s.segments[0].robots[0].wall_triggers, 1);
        assert_eq!(s.segments[0].robots[0].collisions, 1);
        assert!(s.segments[1].complete && !s.segments[2].complete);
        assert_eq!(s.segments[2].end_tick, 25);
        // Segment 2 also has 1 but is partial; segment 0 wins the tie among complete ones.
        assert_eq!(s.optimum_segment, Some(0));
        assert_eq!(s.window.collisions, Some(2)); // ticks 12 and 24
        let r0 = &s.segments[0].robots[0];
        assert_eq!(r0.reward_mean, Some(0.0));
        assert_eq!(r0.reward_std, Some(1.0));
        assert_eq!(r0.agent_reward_mean, Some(0.0));
        assert_eq!(s.segments[0].robots[1].agent_reward_mean, None);
        assert_eq!(s.segments[0].robots[1].reward_std, Some(0.0));
        assert_eq!(csv.lines().count(), 1 + 3 * 2);
        assert!(
            csv.lines()
                .nth(1)
                .unwrap()
                .starts_with("0,0,10,true,0,1,1,0,0,1,0,1,10"),
            "{csv}"
        );
    }

    #[test]
    fn optimum_ties_go_to_the_earliest_and_window_may_be_empty() {
        let dir = tempfile::tempdir().unwrap();
        let mut m = Metrics::create(dir.path(), 1, 5, 100).unwrap();
        for tick in 0..15 {
            let events = if tick == 2 || tick == 7 {
                trigger(0, Body::Robot(1))
            } else {
                StepEvents::default()
            };
            m.record_tick(tick, &events, Some(&[1.0]), &[None]).unwrap();
        }
        let s = m.finish().unwrap();
        assert_eq!(
            s.segments.iter().map(|g| g.collisions).collect::<Vec<_>>(),
            vec![1, 1, 0]
        );
        assert_eq!(s.optimum_segment, Some(2));
        assert_eq!(s.window.collisions, None);
    }
}
