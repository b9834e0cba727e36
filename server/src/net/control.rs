//! What operators see and ask: the `control/{info,pause,resume,stop,reset}` queryables and the
//! `<arena>/status` messages, both JSON of the types `arena_protocol::control` declares.

use arena_protocol::control::{to_json, ControlAck, Info, RunState, Status};
use arena_protocol::keys::ControlOp;

use super::link::{ControlQuery, Topic};
use super::serve::Server;

impl Server {
    /// Answers one control query; pause, resume and stop take effect in the loop. The reply
    /// goes out through the link ([`super::link::Link::answer`]; in real time the Zenoh link's
    /// outbox thread sends it, so that a querier behind a dead link cannot stop the loop).
    pub(super) fn on_control(&mut self, op: ControlOp, query: ControlQuery) {
        let reply = match op {
            ControlOp::Info => Ok(to_json(&self.info())),
            ControlOp::Pause | ControlOp::Resume => {
                self.paused = op == ControlOp::Pause;
                Ok(to_json(&ControlAck {
                    ok: true,
                    paused: Some(self.paused),
                    stopping: None,
                }))
            }
            ControlOp::Stop => {
                self.stop_requested = true;
                Ok(to_json(&ControlAck {
                    ok: true,
                    paused: None,
                    stopping: Some(true),
                }))
            }
            ControlOp::Reset => self.on_reset(&query).inspect_err(|message| {
                tracing::warn!("control/reset refused: {message}");
            }),
        };
        self.link.answer(query, reply);
    }

    /// `control/reset` (docs/design.md §4.9): the payload is empty or a JSON object with an
    /// optional `seed` (a `u64`); the episode ends at the tick being served and the next one
    /// starts at the next tick. The reply names it, or the error says what is wrong.
    fn on_reset(&mut self, query: &ControlQuery) -> Result<String, String> {
        let seed = arena_protocol::control::ResetRequest::decode(query.payload())
            .map_err(|e| format!("control/reset: {e}"))?
            .seed;
        let tick = self.world.tick();
        let sim = &self.config.sim;
        let reply = self.episodes.request_reset(tick, seed, |seed| {
            arena_sim::World::new(arena_sim::SimConfig {
                seed,
                ..sim.clone()
            })
            .map(drop)
            .map_err(|e| format!("seed {seed} cannot spawn: {e}"))
        })?;
        tracing::info!(
            "control/reset: episode {} ends at tick {tick}; episode {} from seed {}",
            reply.episode - 1,
            reply.episode,
            reply.seed
        );
        Ok(to_json(&reply))
    }

    /// The reply to `control/info`.
    fn info(&self) -> Info {
        Info {
            protocol_version: arena_protocol::PROTOCOL_VERSION,
            arena_version: crate::build::ARENA_VERSION.to_string(),
            prefix: self.prefix.clone(),
            robot_count: self.robot_count(),
            period_secs: self.config.sim.period_secs,
            arena_side_m: self.config.sim.arena_side_m,
            seed: self.config.sim.seed,
            clock: self.config.run.clock.as_str().to_string(),
            tick: self.world.tick(),
            ticks_requested: self.config.run.ticks,
            episode: self.episodes.episode,
            episode_seed: self.episodes.seed,
            episode_first_tick: self.episodes.first_tick,
            episode_ticks: self.config.run.episode_ticks,
            paused: self.paused,
            attached: self.attached_list(),
            out_dir: self.records.dir().display().to_string(),
        }
    }

    /// Publishes `<arena>/status` with `state` and the speed since the previous status.
    pub(super) fn publish_status(&mut self, state: RunState) {
        let now = self.clock.now();
        let ticks = self.world.tick();
        let secs = now.duration_since(self.last_status).as_secs_f64();
        if secs > 0.0 {
            self.ticks_per_sec = (ticks - self.ticks_at_last_status) as f64 / secs;
        }
        self.last_status = now;
        self.ticks_at_last_status = ticks;
        let status = Status {
            tick: ticks,
            state,
            clock: self.config.run.clock.as_str().to_string(),
            ticks_per_sec: self.ticks_per_sec,
            waiting_for: self.missing(),
            attached: self.attached_list(),
        };
        self.link.put(Topic::Status, to_json(&status).into_bytes());
    }
}
