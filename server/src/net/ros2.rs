//! The loop's side of the ROS 2 mirror (`--ros2`, docs/guide/ros2.md): what is published on the
//! graph at each tick — the messages and frames `run.mcap` records for the tick, built by the
//! same functions — and the commands of robots driven from the graph (`--ros2-agent K`).
//!
//! The node itself (keys, tokens, attachments) is `arena-ros2`'s, declared by the Zenoh link on
//! the server's session; the loop only hands it [`Topic::Ros2`] payloads through its link, in
//! real time through the same conflating outbox as everything else. Without `--ros2` the loop
//! holds no [`Ros2Mirror`] and nothing here runs.
//!
//! **Lockstep with a ROS 2 agent.** A `Twist` carries no stamp, so a robot driven from the
//! graph answers the observation it was last sent: the first valid command that arrives while
//! tick n is current is tick n's, later ones are duplicates. Its agent must therefore see every
//! tick once: the tick's messages are held until its agent is on the graph (a publisher on
//! `/robot_<k>/cmd_vel`), and an agent should declare its subscriptions before that publisher,
//! as Arena's agents declare their subscriber before their token.

use arena_bag::observe;
use arena_bag::write::{static_frames, truth_tf};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::{Clock, Header, TwistStamped};
use arena_ros2::{CommandType, Ros2Config, Ros2Topic};
use arena_sim::RobotTruth;

use super::command::check_ros2_command;
use super::link::Topic;
use super::serve::Server;
use crate::config::ClockMode;

/// What the loop keeps for the mirror.
pub(super) struct Ros2Mirror {
    /// Per robot, whether its commands come from the graph.
    driven: Vec<bool>,
    /// Per robot driven from the graph, its publishers on `/robot_<k>/cmd_vel` now on the graph.
    agents: Vec<u32>,
    /// The last tick whose messages were published.
    published: Option<u64>,
    /// Whether `/tf_static` went out (once, with the first tick, as in `run.mcap`).
    static_sent: bool,
    /// `robot_<k>/base_link`, the child frame of each robot's `/tf` transform.
    child_frames: Vec<String>,
}

impl Ros2Mirror {
    /// The mirror of an arena of `robot_count` robots.
    pub(super) fn new(config: &Ros2Config, robot_count: usize) -> Ros2Mirror {
        Ros2Mirror {
            driven: (0..robot_count)
                .map(|k| config.agents.contains(&k))
                .collect(),
            agents: vec![0; robot_count],
            published: None,
            static_sent: false,
            child_frames: arena_bag::write::child_frames(robot_count),
        }
    }

    /// Whether robot `robot` takes its commands from the graph.
    pub(super) fn drives(&self, robot: usize) -> bool {
        self.driven.get(robot).copied().unwrap_or(false)
    }
}

impl Server {
    /// Publishes the current tick on the graph — each robot's scan, odometry and pose list (the
    /// parts of the observation it was sent), `/tf` (the ground truth), `/tf_static` with the
    /// first tick, `/clock` — unless it went out already or, in lockstep, a robot driven from
    /// the graph that has not answered it has no agent there yet. Needs the tick's observations
    /// (`Server::observations`).
    pub(super) fn publish_ros2(&mut self) {
        let lockstep = self.config.run.clock == ClockMode::Lockstep;
        let tick = self.world.tick();
        let Some(mirror) = &mut self.ros2 else {
            return;
        };
        if mirror.published == Some(tick) {
            return;
        }
        let waiting = (0..mirror.driven.len())
            .any(|r| mirror.driven[r] && mirror.agents[r] == 0 && self.commands[r].is_none());
        if lockstep && waiting {
            return;
        }
        mirror.published = Some(tick);
        let stamp = observe::tick_stamp(tick, self.config.sim.period_secs);
        for (robot, obs) in self.observations.iter().enumerate() {
            self.link
                .put(Topic::Ros2(Ros2Topic::Scan(robot)), obs.scan.encode());
            self.link
                .put(Topic::Ros2(Ros2Topic::Odom(robot)), obs.odom.encode());
            self.link
                .put(Topic::Ros2(Ros2Topic::Poses(robot)), obs.poses.encode());
        }
        let robot_count = mirror.driven.len();
        let truth: Vec<RobotTruth> = (0..robot_count).map(|r| *self.world.truth(r)).collect();
        let tf = truth_tf(stamp, &truth, &mirror.child_frames);
        self.link.put(Topic::Ros2(Ros2Topic::Tf), tf.encode());
        if !mirror.static_sent {
            mirror.static_sent = true;
            let frames = static_frames(stamp, robot_count);
            self.link
                .put(Topic::Ros2(Ros2Topic::TfStatic), frames.encode());
        }
        self.link.put(
            Topic::Ros2(Ros2Topic::Clock),
            Clock { clock: stamp }.encode(),
        );
    }

    /// A command from the graph for a robot driven from it: validated as an Arena agent's
    /// (undecodable, non-finite and out-of-range ones counted and dropped), the first valid one
    /// of the tick kept. `run.mcap` records it as the `TwistStamped` an Arena agent would have
    /// sent (the tick's stamp, frame `robot_<k>`).
    pub(super) fn on_ros2_command(&mut self, robot: usize, ty: CommandType, payload: &[u8]) {
        if !self.ros2.as_ref().is_some_and(|m| m.drives(robot)) {
            return;
        }
        match check_ros2_command(payload, ty, &self.config.sim) {
            Ok(command) => {
                if self.commands[robot].is_some() {
                    self.records.summary.robots[robot].duplicates += 1;
                    return;
                }
                self.commands[robot] = Some(command);
                if self.mcap.is_some() {
                    let stamp = observe::tick_stamp(self.world.tick(), self.config.sim.period_secs);
                    let mut twist = arena_protocol::msg::Twist::default();
                    twist.linear.x = command.linear_mps;
                    twist.angular.z = command.angular_radps;
                    let stamped = TwistStamped {
                        header: Header::new(stamp, format!("robot_{robot}")),
                        twist,
                    };
                    self.command_bytes[robot] = Some(stamped.encode());
                }
            }
            Err(reject) => self.count_reject(robot, &reject),
        }
    }

    /// A publisher on a driven robot's `/robot_<k>/cmd_vel` appeared or went: counted, and a
    /// tick held for it published once it is there.
    pub(super) fn on_ros2_agent(&mut self, robot: usize, alive: bool) {
        let Some(mirror) = &mut self.ros2 else {
            return;
        };
        let Some(count) = mirror.agents.get_mut(robot) else {
            return;
        };
        if alive {
            *count += 1;
            tracing::info!(
                "a ROS 2 agent of robot {robot} is on the graph at tick {}",
                self.world.tick()
            );
            self.publish_ros2();
        } else {
            *count = count.saturating_sub(1);
            tracing::warn!(
                "a ROS 2 agent of robot {robot} left the graph at tick {}",
                self.world.tick()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use arena_bag::observe;
    use arena_bag::write::{child_frames, static_frames, truth_tf};
    use arena_protocol::cdr::CdrMessage;
    use arena_protocol::msg::{Clock, Observation, TFMessage, Twist};
    use arena_records::{read_csv, RunStatus, TickRow};
    use arena_ros2::{Ros2Config, Ros2Topic};
    use arena_sim::{Command, World};

    use super::super::clock::ManualClock;
    use super::super::link::Topic;
    use super::super::memory::{config, scripted_command, server_with, Entry, MemoryLink};

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    /// Lockstep, robot 1 driven from the graph by an agent that appears at 500 ms, and a NaN
    /// Twist at 510 ms (while tick 0 waits for robot 1). Nothing goes on the graph before the
    /// agent is there; then every tick's messages go out once, in order, equal to the world's
    /// (the scans are the bytes of the observations' scans, `/tf` the ground truth,
    /// `/tf_static` once); robot 1 drives as its agent said, and the NaN is counted and dropped.
    #[test]
    fn lockstep_with_a_ros2_agent_publishes_each_tick_once_and_applies_its_commands() {
        const TICKS: u64 = 8;
        let dir = tempfile::tempdir().unwrap();
        let config = config(TICKS);
        let sim = config.sim.clone();
        let time = ManualClock::new();
        let mut nan = Twist::default().encode();
        nan[4..12].copy_from_slice(&f64::NAN.to_le_bytes());
        let link = MemoryLink::new(
            2,
            &time,
            Box::new(|robot, tick| Some((ms(20), scripted_command(robot, tick)))),
        )
        .ros2_agent(1, ms(500), sim.period_secs)
        .ros2_sample(1, ms(510), nan);
        let log = link.log();
        let ros2 = Ros2Config {
            domain_id: 0,
            agents: vec![1],
        };
        let outcome = server_with(config, dir.path(), link, &time, Some(ros2))
            .run()
            .unwrap();
        assert_eq!(outcome.summary.status, RunStatus::Completed);
        let log = log.lock().unwrap().clone();

        let graph: Vec<(Duration, Ros2Topic, Vec<u8>)> = log
            .iter()
            .filter_map(|e| match e {
                Entry::Put {
                    at,
                    topic: Topic::Ros2(t),
                    payload,
                } => Some((*at, *t, payload.clone())),
                _ => None,
            })
            .collect();
        assert!(
            graph.iter().all(|(at, _, _)| *at >= ms(500)),
            "held for the agent"
        );
        // Per tick: scan, odom, poses of each robot, /tf, (/tf_static), /clock.
        let mut world = World::new(sim.clone()).unwrap();
        let frames = child_frames(2);
        let mut i = 0;
        for tick in 0..TICKS {
            let stamp = observe::tick_stamp(tick, sim.period_secs);
            for robot in 0..2 {
                let obs = observe::observation(&world, robot, 0, false);
                assert_eq!(graph[i].1, Ros2Topic::Scan(robot), "tick {tick}");
                assert_eq!(graph[i].2, obs.scan.encode(), "tick {tick}");
                assert_eq!(graph[i + 1].1, Ros2Topic::Odom(robot));
                assert_eq!(graph[i + 1].2, obs.odom.encode());
                assert_eq!(graph[i + 2].1, Ros2Topic::Poses(robot));
                assert_eq!(graph[i + 2].2, obs.poses.encode());
                i += 3;
            }
            let truth: Vec<_> = (0..2).map(|r| *world.truth(r)).collect();
            assert_eq!(graph[i].1, Ros2Topic::Tf);
            assert_eq!(
                TFMessage::decode(&graph[i].2).unwrap(),
                truth_tf(stamp, &truth, &frames)
            );
            i += 1;
            if tick == 0 {
                assert_eq!(graph[i].1, Ros2Topic::TfStatic);
                assert_eq!(graph[i].2, static_frames(stamp, 2).encode());
                i += 1;
            }
            assert_eq!(graph[i].1, Ros2Topic::Clock);
            assert_eq!(Clock::decode(&graph[i].2).unwrap().clock, stamp);
            i += 1;
            let commands: Vec<Command> = (0..2).map(|r| scripted_command(r, tick)).collect();
            world.step(&commands).unwrap();
        }
        assert_eq!(i, graph.len(), "nothing else on the graph");
        // The Arena observations still go to both robots.
        let arena_obs = log
            .iter()
            .filter(|e| {
                matches!(e, Entry::Put { topic: Topic::Obs(_), payload, .. }
                if Observation::decode(payload).is_ok())
            })
            .count();
        assert_eq!(arena_obs, 2 * TICKS as usize);

        let rows: Vec<TickRow> = read_csv(&outcome.dir.join("ticks.csv")).unwrap().unwrap();
        for row in rows.iter().filter(|r| r.robot == 1) {
            let c = scripted_command(1, row.tick);
            assert_eq!(
                (row.cmd_linear_mps, row.cmd_angular_radps),
                (c.linear_mps, c.angular_radps),
                "tick {}",
                row.tick
            );
        }
        let robot_1 = &outcome.summary.robots[1];
        assert_eq!(robot_1.rejected_non_finite, 1);
        assert_eq!((robot_1.rejected(), robot_1.duplicates), (1, 0));
    }
}
