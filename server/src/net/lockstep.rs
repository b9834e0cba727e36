//! The lockstep loop: tick n+1 starts when every robot has answered tick n, so a run's records do
//! not depend on how fast anything is.

use arena_protocol::control::RunState;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{anyhow, Result};

use super::serve::Server;

impl Server {
    /// Publishes tick 0, then for each tick waits (handling events in slices of at most 50 ms)
    /// for one valid command per robot, and advances. A pause holds the tick and restarts the
    /// agent timeout; a robot silent for `run.agent_timeout_secs` (on the server's clock) fails
    /// the run.
    pub(super) fn run_lockstep(&mut self) -> Result<()> {
        self.publish_observations();
        // For the profile: when the last tick's work ended (the first tick's wait, for the
        // agents to attach, is not a tick's).
        let mut work_ended: Option<std::time::Instant> = None;
        while !self.done() {
            let mut wait_started = self.clock.now();
            while self.commands.iter().any(Option::is_none) || self.paused {
                if self.stop_requested || self.cancel.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let was_paused = self.paused;
                self.next_event(Duration::from_millis(50));
                if self.paused || was_paused {
                    wait_started = self.clock.now();
                }
                let waited = self.clock.now().saturating_duration_since(wait_started);
                if self.status_due() {
                    self.publish_status(if self.paused {
                        RunState::Paused
                    } else {
                        RunState::Waiting
                    });
                }
                if waited.as_secs_f64() > self.config.run.agent_timeout_secs {
                    let missing = self.missing();
                    return Err(anyhow!(
                        "no command from robot(s) {missing:?} for tick {} within {} s \
                         (attached agents: {:?}); is an agent running for each robot?",
                        self.world.tick(),
                        self.config.run.agent_timeout_secs,
                        self.attached_list()
                    ));
                }
            }
            if let Some(ended) = work_ended {
                self.profile.push(ended.elapsed().as_nanos() as u64);
            }
            self.profile.begin_tick();
            let mut commands = std::mem::take(&mut self.tick_commands);
            commands.clear();
            commands.extend(self.commands.iter().map(|c| c.unwrap_or_default()));
            let advanced = self.advance(&commands);
            self.tick_commands = commands;
            advanced?;
            work_ended = self.profile.end_tick();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use arena_bag::observe;
    use arena_protocol::cdr::CdrMessage;
    use arena_protocol::keys::ControlOp;
    use arena_records::{read_csv, read_json, RunStatus, RunSummary, TickRow};
    use arena_sim::{Command, World};

    use super::super::clock::ManualClock;
    use super::super::memory::{
        config, observations, scripted_command, server, statuses, Entry, MemoryLink,
    };

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    /// Robot 0 answers 10 ms after each observation, robot 1 300 ms after: every tick waits
    /// for robot 1, and only then advances with both commands.
    #[test]
    fn a_tick_waits_for_every_robot_then_advances_with_their_commands() {
        const TICKS: u64 = 6;
        let dir = tempfile::tempdir().unwrap();
        let time = ManualClock::new();
        let link = MemoryLink::new(
            2,
            &time,
            Box::new(|robot, tick| {
                let delay = if robot == 0 { ms(10) } else { ms(300) };
                Some((delay, scripted_command(robot, tick)))
            }),
        );
        let log = link.log();
        let outcome = server(config(TICKS), dir.path(), link, &time)
            .run()
            .unwrap();
        assert_eq!(outcome.summary.status, RunStatus::Completed);
        assert_eq!(outcome.summary.ticks_completed, TICKS);
        let log = log.lock().unwrap().clone();

        // Observation n+1 goes out only once both robots have answered tick n, at the moment
        // the slower one's answer arrives.
        let mut answers = [0; TICKS as usize];
        let mut last_answer = Duration::ZERO;
        for entry in &log {
            match entry {
                Entry::Cmd { at, robot, tick } => {
                    assert_eq!(*robot, answers[*tick as usize], "robot 0 answers first");
                    answers[*tick as usize] += 1;
                    last_answer = *at;
                }
                Entry::Put { at, .. } => {
                    let Some((_, _, obs)) = observations(std::slice::from_ref(entry)).pop() else {
                        continue;
                    };
                    if obs.tick > 0 {
                        assert_eq!(answers[obs.tick as usize - 1], 2, "tick {}", obs.tick);
                        assert_eq!(*at, last_answer, "tick {}", obs.tick);
                    }
                }
                Entry::Answer { .. } => unreachable!("no control query"),
            }
        }
        assert_eq!(
            answers, [2; TICKS as usize],
            "each robot answered each tick once"
        );
        assert_eq!(
            time.elapsed(),
            ms(300) * TICKS as u32,
            "one slow answer per tick"
        );

        // Each tick's observations, for each robot once, with the tick's stamp; and they are
        // those of a world stepped with the scripted commands.
        let sim = config(TICKS).sim;
        let mut world = World::new(sim.clone()).unwrap();
        let observations = observations(&log);
        assert_eq!(observations.len(), 2 * TICKS as usize);
        for (i, (at, robot, obs)) in observations.iter().enumerate() {
            let tick = i as u64 / 2;
            assert_eq!((obs.tick, *robot), (tick, i % 2), "publication {i}");
            assert_eq!(*at, ms(300) * tick as u32);
            assert_eq!(obs.header.stamp, observe::tick_stamp(tick, sim.period_secs));
            assert_eq!(
                obs.encode(),
                observe::observation(&world, *robot, 0, false).encode(),
                "tick {tick}, robot {robot}"
            );
            if *robot == 1 {
                let commands: Vec<Command> = (0..2).map(|r| scripted_command(r, tick)).collect();
                world.step(&commands).unwrap();
            }
        }

        // The records have the commands applied, as received.
        let rows: Vec<TickRow> = read_csv(&outcome.dir.join("ticks.csv")).unwrap().unwrap();
        assert_eq!(rows.len(), 2 * TICKS as usize);
        for row in &rows {
            let command = scripted_command(row.robot, row.tick);
            assert_eq!(
                (row.cmd_linear_mps, row.cmd_angular_radps),
                (command.linear_mps, command.angular_radps),
                "tick {}, robot {}",
                row.tick,
                row.robot
            );
        }
        let summary: RunSummary = read_json(&outcome.dir.join("summary.json")).unwrap();
        assert_eq!(summary, outcome.summary);
        assert!(summary
            .robots
            .iter()
            .all(|r| r.rejected() == 0 && r.duplicates == 0));

        // A status every 0.5 s of waiting, the final one last.
        let statuses = statuses(&log);
        let (last_at, last) = statuses.last().unwrap();
        assert_eq!(last["state"], "completed");
        assert_eq!(*last_at, time.elapsed());
        assert!(statuses[..statuses.len() - 1]
            .iter()
            .all(|(_, s)| s["state"] == "waiting"));
        assert!(statuses.len() >= 3, "{statuses:?}");
    }

    /// Robot 1's agent answers ticks 0 to 2 and then never again: the run fails
    /// `run.agent_timeout_secs` after tick 3 was published, on the manual clock (no real wait),
    /// naming the robot, with the records of the ticks served.
    #[test]
    fn an_agent_that_never_answers_fails_the_run_after_the_agent_timeout() {
        const TICKS: u64 = 10;
        let dir = tempfile::tempdir().unwrap();
        let mut config = config(TICKS);
        config.run.agent_timeout_secs = 1.5;
        let time = ManualClock::new();
        let link = MemoryLink::new(
            2,
            &time,
            Box::new(|robot, tick| {
                (robot == 0 || tick < 3).then(|| (ms(20), scripted_command(robot, tick)))
            }),
        );
        let log = link.log();
        let real = std::time::Instant::now();
        let err = server(config, dir.path(), link, &time)
            .run()
            .unwrap_err()
            .to_string();
        assert!(real.elapsed() < Duration::from_secs(10), "no real waiting");
        assert!(
            err.contains("robot(s) [1] for tick 3 within 1.5 s"),
            "{err}"
        );

        // Tick 3 was published at 60 ms; the wait gave up in the first 50 ms slice past 1.5 s.
        let waited = time.elapsed() - ms(60);
        assert!(waited > ms(1_500) && waited <= ms(1_550), "{waited:?}");

        let summary: RunSummary = read_json(&dir.path().join("run/summary.json")).unwrap();
        assert_eq!(summary.status, RunStatus::Failed);
        assert_eq!(summary.ticks_completed, 3);
        assert!(summary.error.unwrap().contains("[1]"));
        let rows: Vec<TickRow> = read_csv(&dir.path().join("run/ticks.csv"))
            .unwrap()
            .unwrap();
        assert_eq!(rows.len(), 2 * 3);

        // While waiting: a status every 0.5 s naming the robot waited for, then `failed`.
        let log = log.lock().unwrap().clone();
        let statuses = statuses(&log);
        let waiting: Vec<_> = statuses
            .iter()
            .filter(|(at, _)| *at > ms(60))
            .map(|(_, s)| s)
            .collect();
        let (last, waiting) = waiting.split_last().unwrap();
        assert_eq!(last["state"], "failed");
        assert_eq!(waiting.len(), 3, "{waiting:?}");
        for status in waiting {
            assert_eq!(status["state"], "waiting");
            assert_eq!(status["tick"], 3);
            assert_eq!(status["waiting_for"], serde_json::json!([1]));
        }
    }

    /// Agents answer within 10 ms. `control/pause` at 15 ms (tick 1) holds the run for 3 s,
    /// longer than the agent timeout (1 s), which a pause restarts; `resume` lets tick 1
    /// advance at once, its commands being in; `stop` at 3.1 s ends the run, `stopped`.
    #[test]
    fn a_pause_holds_the_tick_without_failing_and_a_stop_ends_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let mut config = config(1_000);
        config.run.agent_timeout_secs = 1.0;
        let time = ManualClock::new();
        let link = MemoryLink::new(
            2,
            &time,
            Box::new(|robot, tick| Some((ms(10), scripted_command(robot, tick)))),
        )
        .query(ms(15), ControlOp::Pause, b"")
        .query(ms(3_015), ControlOp::Resume, b"")
        .query(ms(3_100), ControlOp::Stop, b"");
        let log = link.log();
        let outcome = server(config, dir.path(), link, &time).run().unwrap();
        assert_eq!(outcome.summary.status, RunStatus::Stopped);
        let log = log.lock().unwrap().clone();

        let (at, replies): (Vec<Duration>, Vec<serde_json::Value>) = log
            .iter()
            .filter_map(|e| match e {
                Entry::Answer { at, reply } => {
                    Some((*at, serde_json::from_str(reply.as_ref().unwrap()).unwrap()))
                }
                _ => None,
            })
            .unzip();
        assert_eq!(
            at,
            [ms(15), ms(3_015), ms(3_100)],
            "answered as they arrive"
        );
        assert!(replies.iter().all(|r| r["ok"] == true), "{replies:?}");
        assert_eq!(
            (replies[0]["paused"].clone(), replies[1]["paused"].clone()),
            (true.into(), false.into())
        );

        // Tick 2 goes out on resuming; then a tick every 10 ms until the stop, in tick 10.
        let ticks: Vec<(u64, Duration)> = observations(&log)
            .into_iter()
            .filter(|(_, robot, _)| *robot == 0)
            .map(|(at, _, obs)| (obs.tick, at))
            .collect();
        let mut expected = vec![(0, ms(0)), (1, ms(10))];
        expected.extend((2..=10).map(|tick| (tick, ms(3_015 + 10 * (tick - 2)))));
        assert_eq!(ticks, expected);
        assert_eq!(outcome.summary.ticks_completed, 10);

        // `paused` every 0.5 s while paused, `stopped` last.
        let statuses = statuses(&log);
        let paused = statuses
            .iter()
            .filter(|(at, s)| *at < ms(3_015) && s["state"] == "paused")
            .count();
        assert!((5..=6).contains(&paused), "{statuses:?}");
        assert_eq!(statuses.last().unwrap().1["state"], "stopped");
    }
}
