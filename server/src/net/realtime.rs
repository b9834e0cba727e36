//! The real-time loop: ticks follow the wall clock at `run.rate_hz` ([`super::clock`] says when
//! each is due and counts late ones); a robot without a fresh command when its tick is due keeps
//! its previous one, and the miss is counted.

use arena_protocol::control::RunState;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Result;
use arena_sim::Command;

use super::serve::Server;

impl Server {
    /// Publishes tick 0, then for each tick handles events (in slices of at most 50 ms) until
    /// the clock says it is due, and advances with the commands received, each missing one
    /// replaced by the robot's previous command. A pause holds the tick; resuming gives it a
    /// full period. A late tick is counted in the summary's `late_ticks` and logged.
    pub(super) fn run_realtime(&mut self) -> Result<()> {
        let mut held = vec![Command::default(); self.robot_count()];
        self.publish_observations();
        while !self.done() {
            if let Some(overrun) = self.clock.begin_tick() {
                let late_ticks = self.clock.late_ticks();
                self.records.summary.late_ticks = late_ticks;
                // The first few and then every thousandth, so a slow machine cannot flood the log.
                if late_ticks <= 5 || late_ticks.is_multiple_of(1000) {
                    tracing::warn!(
                        "tick {} is late: it began {:.1} ms past its deadline; {late_ticks} so far",
                        self.world.tick(),
                        overrun.as_secs_f64() * 1e3
                    );
                }
            }
            loop {
                let left = self.clock.time_left();
                if left.is_zero() && !self.paused {
                    break;
                }
                if self.stop_requested || self.cancel.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let wait = if self.paused {
                    Duration::from_millis(50)
                } else {
                    left
                };
                let was_paused = self.paused;
                self.next_event(wait.min(Duration::from_millis(50)));
                if was_paused && !self.paused {
                    self.clock.restart();
                }
                if self.status_due() {
                    self.publish_status(if self.paused {
                        RunState::Paused
                    } else {
                        RunState::Running
                    });
                }
            }
            for (robot, command) in self.commands.iter().enumerate() {
                match command {
                    Some(c) => held[robot] = *c,
                    None => self.records.summary.robots[robot].missed_deadlines += 1,
                }
            }
            self.records.summary.superseded_publications = self.link.superseded();
            let commands = held.clone();
            self.advance(&commands)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use arena_records::{read_csv, RunStatus, TickRow};

    use super::super::clock::ManualClock;
    use super::super::memory::{
        config, observations, scripted_command, server, statuses, MemoryLink,
    };
    use crate::config::ClockMode;

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    /// At 10 Hz on the manual clock, publishing tick 2 takes 250 ms: tick 2 begins 150 ms past
    /// its deadline (300 ms), is counted late, and gets a full period from then on; the
    /// schedule slips without catch-up, as `clock` documents. Robot 1 answers tick 3 only after
    /// 150 ms: it misses that deadline, keeps its tick-2 command, and its late answer is
    /// rejected as a wrong stamp in tick 4.
    #[test]
    fn an_overrun_tick_is_late_and_the_schedule_slips_a_missed_deadline_keeps_the_command() {
        const TICKS: u64 = 6;
        let dir = tempfile::tempdir().unwrap();
        let mut config = config(TICKS);
        config.run.clock = ClockMode::Realtime;
        config.run.rate_hz = 10.0;
        let time = ManualClock::new();
        let link = MemoryLink::new(
            2,
            &time,
            Box::new(|robot, tick| {
                let delay = if (robot, tick) == (1, 3) {
                    ms(150)
                } else {
                    ms(10)
                };
                Some((delay, scripted_command(robot, tick)))
            }),
        )
        .stall(2, ms(250));
        let log = link.log();
        let outcome = server(config, dir.path(), link, &time).run().unwrap();
        let summary = &outcome.summary;
        assert_eq!(summary.status, RunStatus::Completed);
        assert_eq!(summary.ticks_completed, TICKS);
        assert_eq!(summary.late_ticks, 1);

        // Each tick is decided at its deadline, when the next one's observations go out.
        let log = log.lock().unwrap().clone();
        let published: Vec<(u64, Duration)> = observations(&log)
            .into_iter()
            .filter(|(_, robot, _)| *robot == 0)
            .map(|(at, _, obs)| (obs.tick, at))
            .collect();
        let expected: Vec<(u64, Duration)> = [0, 100, 200, 550, 650, 750]
            .into_iter()
            .enumerate()
            .map(|(tick, at)| (tick as u64, ms(at)))
            .collect();
        assert_eq!(published, expected);
        assert_eq!(time.elapsed(), ms(850), "tick 5 decided at its deadline");

        assert_eq!(summary.robots[0].missed_deadlines, 0);
        assert_eq!(summary.robots[1].missed_deadlines, 1);
        assert_eq!(summary.robots[0].rejected(), 0);
        assert_eq!(summary.robots[1].rejected_wrong_stamp, 1);
        let rows: Vec<TickRow> = read_csv(&outcome.dir.join("ticks.csv")).unwrap().unwrap();
        assert_eq!(rows.len(), 2 * TICKS as usize);
        for row in &rows {
            let answered = if (row.robot, row.tick) == (1, 3) {
                2
            } else {
                row.tick
            };
            let command = scripted_command(row.robot, answered);
            assert_eq!(
                (row.cmd_linear_mps, row.cmd_angular_radps),
                (command.linear_mps, command.angular_radps),
                "tick {}, robot {}",
                row.tick,
                row.robot
            );
        }

        // `running` from the wait, every 0.5 s; `completed` last.
        let states: Vec<_> = statuses(&log)
            .into_iter()
            .map(|(_, s)| s["state"].clone())
            .collect();
        let (last, running) = states.split_last().unwrap();
        assert_eq!(last, "completed");
        assert!(
            !running.is_empty() && running.iter().all(|s| s == "running"),
            "{states:?}"
        );
    }
}
