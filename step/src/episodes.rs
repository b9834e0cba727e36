//! Episodes (docs/design.md §4.9): the episode of the current tick, whether that tick is an
//! episode's last, and the reset `control/reset` asked for. Pure bookkeeping: the loop asks
//! [`Episodes::boundary`] before each tick's step and respawns the world instead when it says
//! so.

use arena_core::{derive_seed, SeedPurpose};
use arena_protocol::control::ResetReply;
use arena_records::{EpisodeEnd, EpisodeRow};

/// The episodes of one run.
#[derive(Clone, Debug)]
pub struct Episodes {
    run_seed: u64,
    /// `run.episode_ticks` (0: no time limit).
    episode_ticks: u64,
    /// `run.ticks`.
    run_ticks: u64,
    /// The current episode.
    pub episode: u32,
    /// Its world seed.
    pub seed: u64,
    /// Its first tick.
    pub first_tick: u64,
    /// The next episode's seed, when a reset was asked for at the current tick.
    pending: Option<u64>,
}

impl Episodes {
    /// Episode 0 from tick 0, spawned from the run seed.
    pub fn new(run_seed: u64, episode_ticks: u64, run_ticks: u64) -> Episodes {
        Episodes {
            run_seed,
            episode_ticks,
            run_ticks,
            episode: 0,
            seed: run_seed,
            first_tick: 0,
            pending: None,
        }
    }

    /// Whether the run has fixed-length episodes.
    pub fn fixed_length(&self) -> bool {
        self.episode_ticks > 0
    }

    /// Whether `tick` is the last tick of its episode by the time limit: its observation says
    /// `truncated`.
    pub fn truncates_at(&self, tick: u64) -> bool {
        self.fixed_length() && tick + 1 == self.first_tick + self.episode_ticks
    }

    /// The seed of the next episode when nobody asks for one: `derive_seed(run seed, Episode,
    /// its number)`.
    fn derived_seed(&self) -> u64 {
        derive_seed(
            self.run_seed,
            SeedPurpose::Episode,
            u64::from(self.episode) + 1,
        )
    }

    /// A reset asked for while `tick` is being served: the current episode ends at `tick`
    /// (its answer is not applied) and the next one, from `seed` (or the derived seed), starts
    /// at `tick + 1`. `can_spawn` says whether that seed spawns (a config crowded enough can
    /// fail), so a bad request never reaches the world. A second request for the same tick joins
    /// the first if it names no seed or the same one; another seed is refused.
    pub fn request_reset(
        &mut self,
        tick: u64,
        seed: Option<u64>,
        can_spawn: impl FnOnce(u64) -> Result<(), String>,
    ) -> Result<ResetReply, String> {
        let episode = self
            .episode
            .checked_add(1)
            .ok_or_else(|| format!("episode {} is the last one there can be", self.episode))?;
        if tick + 1 >= self.run_ticks {
            return Err(format!(
                "tick {tick} is the run's last (run.ticks = {}): no episode would start",
                self.run_ticks
            ));
        }
        let seed = match (self.pending, seed) {
            (Some(pending), None) => pending,
            (Some(pending), Some(asked)) if asked == pending => pending,
            (Some(pending), Some(asked)) => {
                return Err(format!(
                    "a reset to seed {pending} is already asked for at tick {tick}; \
                     seed {asked} refused"
                ))
            }
            (None, asked) => {
                let seed = asked.unwrap_or_else(|| self.derived_seed());
                can_spawn(seed)?;
                self.pending = Some(seed);
                seed
            }
        };
        Ok(ResetReply {
            ok: true,
            episode,
            seed,
            first_tick: tick + 1,
            last_tick: tick,
        })
    }

    /// Whether the episode ends at `tick` (a reset asked for, or the time limit), with the
    /// next episode's seed.
    pub fn boundary(&self, tick: u64) -> Option<(EpisodeEnd, u64)> {
        let end = if self.truncates_at(tick) {
            EpisodeEnd::Truncated
        } else if self.pending.is_some() {
            EpisodeEnd::Reset
        } else {
            return None;
        };
        Some((end, self.pending.unwrap_or_else(|| self.derived_seed())))
    }

    /// After the boundary at `tick`: the next episode begins at `tick + 1` from `seed`.
    /// Returns the ended episode's row.
    pub fn begin_next(&mut self, tick: u64, end: EpisodeEnd, seed: u64) -> EpisodeRow {
        let ended = self.row(tick, end);
        self.episode += 1;
        self.seed = seed;
        self.first_tick = tick + 1;
        self.pending = None;
        ended
    }

    /// The current episode's row when the run ends after `ticks_completed` ticks; `None` if it
    /// has no tick (the run ended on the boundary before it).
    pub fn final_row(&self, ticks_completed: u64) -> Option<EpisodeRow> {
        (self.first_tick < ticks_completed)
            .then(|| self.row(ticks_completed - 1, EpisodeEnd::RunEnd))
    }

    fn row(&self, last_tick: u64, end: EpisodeEnd) -> EpisodeRow {
        EpisodeRow {
            episode: self.episode,
            seed: self.seed,
            first_tick: self.first_tick,
            last_tick,
            end,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spawns(_: u64) -> Result<(), String> {
        Ok(())
    }

    #[test]
    fn a_continuing_run_has_no_boundary_until_a_reset() {
        let mut e = Episodes::new(5, 0, 100);
        assert!((0..100).all(|t| e.boundary(t).is_none() && !e.truncates_at(t)));
        let reply = e.request_reset(10, Some(7), spawns).unwrap();
        assert_eq!(
            reply,
            ResetReply {
                ok: true,
                episode: 1,
                seed: 7,
                first_tick: 11,
                last_tick: 10
            }
        );
        // Joined by a request without a seed or with the same one; another seed is refused.
        assert_eq!(e.request_reset(10, None, spawns), Ok(reply));
        assert_eq!(e.request_reset(10, Some(7), spawns), Ok(reply));
        assert!(e
            .request_reset(10, Some(8), spawns)
            .unwrap_err()
            .contains("seed 8"));
        assert_eq!(e.boundary(10), Some((EpisodeEnd::Reset, 7)));
        let row = e.begin_next(10, EpisodeEnd::Reset, 7);
        assert_eq!(
            (row.episode, row.seed, row.first_tick, row.last_tick),
            (0, 5, 0, 10)
        );
        assert_eq!((e.episode, e.seed, e.first_tick), (1, 7, 11));
        assert_eq!(e.boundary(11), None);
        // Without a seed: derived from the run seed and the episode number.
        let reply = e.request_reset(20, None, spawns).unwrap();
        assert_eq!(reply.seed, derive_seed(5, SeedPurpose::Episode, 2));
        let row = e.final_row(30).unwrap();
        assert_eq!(
            (row.episode, row.last_tick, row.end),
            (1, 29, EpisodeEnd::RunEnd)
        );
    }

    #[test]
    fn fixed_length_episodes_truncate_every_n_ticks_with_derived_seeds() {
        let mut e = Episodes::new(5, 4, 10);
        let mut ends = Vec::new();
        for tick in 0..10 {
            if let Some((end, seed)) = e.boundary(tick) {
                assert_eq!(end, EpisodeEnd::Truncated);
                assert_eq!(
                    seed,
                    derive_seed(5, SeedPurpose::Episode, u64::from(e.episode) + 1)
                );
                ends.push(e.begin_next(tick, end, seed).last_tick);
            }
        }
        assert_eq!(ends, [3, 7]);
        assert_eq!(e.first_tick, 8);
        assert_eq!(e.final_row(10).unwrap().last_tick, 9);
        // A run that ends on a boundary has no tick of a next episode.
        let mut e = Episodes::new(5, 5, 10);
        for tick in 0..10 {
            if let Some((end, seed)) = e.boundary(tick) {
                e.begin_next(tick, end, seed);
            }
        }
        assert_eq!(e.final_row(10), None);
    }

    #[test]
    fn bad_requests_are_refused_and_change_nothing() {
        let mut e = Episodes::new(5, 0, 100);
        assert!(e
            .request_reset(99, None, spawns)
            .unwrap_err()
            .contains("last"));
        assert!(e
            .request_reset(3, Some(1), |_| Err("no room".into()))
            .unwrap_err()
            .contains("no room"));
        assert_eq!(e.boundary(3), None);
        // A reset at a time limit's last tick only chooses the next seed.
        let mut e = Episodes::new(5, 4, 100);
        e.request_reset(3, Some(9), spawns).unwrap();
        assert_eq!(e.boundary(3), Some((EpisodeEnd::Truncated, 9)));
    }
}
