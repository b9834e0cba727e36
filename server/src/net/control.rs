//! What operators see and ask: the `control/{info,pause,resume,stop,reset}` queryables and the
//! `<arena>/status` messages, both JSON.

use std::time::Instant;

use arena_protocol::keys::ControlOp;
use arena_transport::put_logged;
use zenoh::query::Query;
use zenoh::Wait;

use super::serve::Server;

impl Server {
    /// Answers one control query; pause, resume and stop take effect in the loop.
    pub(super) fn on_control(&mut self, op: ControlOp, query: Query) {
        let reply = match op {
            ControlOp::Info => self.info_json(),
            ControlOp::Pause => {
                self.paused = true;
                r#"{"ok":true,"paused":true}"#.to_string()
            }
            ControlOp::Resume => {
                self.paused = false;
                r#"{"ok":true,"paused":false}"#.to_string()
            }
            ControlOp::Stop => {
                self.stop_requested = true;
                r#"{"ok":true,"stopping":true}"#.to_string()
            }
            ControlOp::Reset => {
                let _ = query.reply_err("reset is not supported yet").wait();
                return;
            }
        };
        if let Err(e) = query.reply(query.key_expr().clone(), reply).wait() {
            tracing::warn!("cannot answer control/{}: {e}", op.as_str());
        }
    }

    /// The reply to `control/info`.
    fn info_json(&self) -> String {
        serde_json::json!({
            "protocol_version": arena_protocol::PROTOCOL_VERSION,
            "arena_version": env!("CARGO_PKG_VERSION"),
            "prefix": self.prefix,
            "robot_count": self.robot_count(),
            "period_secs": self.config.sim.period_secs,
            "arena_side_m": self.config.sim.arena_side_m,
            "seed": self.config.sim.seed,
            "clock": self.config.run.clock.as_str(),
            "tick": self.world.tick(),
            "ticks_requested": self.config.run.ticks,
            "paused": self.paused,
            "attached": self.attached_list(),
            "out_dir": self.records.dir().display().to_string(),
        })
        .to_string()
    }

    /// Publishes `<arena>/status` with `state` and the speed since the previous status.
    pub(super) fn publish_status(&mut self, state: &str) {
        let now = Instant::now();
        let ticks = self.world.tick();
        let secs = now.duration_since(self.last_status).as_secs_f64();
        if secs > 0.0 {
            self.ticks_per_sec = (ticks - self.ticks_at_last_status) as f64 / secs;
        }
        self.last_status = now;
        self.ticks_at_last_status = ticks;
        let status = serde_json::json!({
            "tick": ticks,
            "state": state,
            "clock": self.config.run.clock.as_str(),
            "ticks_per_sec": self.ticks_per_sec,
            "waiting_for": self.missing(),
            "attached": self.attached_list(),
        });
        put_logged(&self.link.status, status.to_string().into_bytes());
    }
}
