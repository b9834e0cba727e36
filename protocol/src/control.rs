//! The operators' messages, declared once (docs/design.md §4.4, §4.9): the payload of the
//! control queryables (`<prefix>/control/<op>`; only `control/reset` takes one), their replies
//! ([`Info`], [`ControlAck`], [`ResetReply`]) and `<prefix>/status` ([`Status`]). JSON, built
//! by the server from these types and read by the Rust agent and Python (through the native
//! module) with them.

use serde::{Deserialize, Serialize};

/// The largest control payload accepted.
pub const MAX_CONTROL_BYTES: usize = 4096;

/// What `control/reset` asks: a new episode of the whole arena, from `seed` (`None`: the seed the
/// server derives from the run seed and the episode number).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetRequest {
    /// The world seed of the new episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
}

/// Why a control payload was refused.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// Bigger than [`MAX_CONTROL_BYTES`].
    #[error("a control payload of {0} bytes exceeds {MAX_CONTROL_BYTES}")]
    TooLong(usize),
    /// Not the JSON of the request.
    #[error(
        "the payload must be empty or JSON like {{\"seed\": 7}} (seed an integer in 0..2^64): {0}"
    )]
    Json(#[from] serde_json::Error),
    /// JSON, but not an object (serde would read `[7]` as the object's fields in order).
    #[error("the payload must be empty or a JSON object like {{\"seed\": 7}}")]
    NotAnObject,
}

impl ResetRequest {
    /// Encodes as JSON bytes (`{}` without a seed).
    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a reset request is always representable as JSON")
    }

    /// Decodes a payload: empty (or only whitespace) is a request without a seed.
    pub fn decode(bytes: &[u8]) -> Result<ResetRequest, ControlError> {
        if bytes.len() > MAX_CONTROL_BYTES {
            return Err(ControlError::TooLong(bytes.len()));
        }
        match bytes.iter().find(|b| !b.is_ascii_whitespace()) {
            None => Ok(ResetRequest::default()),
            Some(b'{') => Ok(serde_json::from_slice(bytes)?),
            Some(_) => Err(ControlError::NotAnObject),
        }
    }
}

/// The state a `<prefix>/status` message reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RunState {
    /// Lockstep: waiting for commands (or for agents to attach).
    Waiting,
    /// Real time: ticking.
    Running,
    /// Paused by `control/pause`.
    Paused,
    /// Every tick served.
    Completed,
    /// Stopped early (`control/stop`, Ctrl-C).
    Stopped,
    /// Ended by an error (an agent lost in lockstep, …).
    Failed,
}

impl RunState {
    /// The JSON spelling.
    pub const fn as_str(self) -> &'static str {
        match self {
            RunState::Waiting => "waiting",
            RunState::Running => "running",
            RunState::Paused => "paused",
            RunState::Completed => "completed",
            RunState::Stopped => "stopped",
            RunState::Failed => "failed",
        }
    }

    /// Whether the run has ended (`completed`, `stopped` or `failed`): what ends an agent.
    pub const fn is_over(self) -> bool {
        matches!(
            self,
            RunState::Completed | RunState::Stopped | RunState::Failed
        )
    }

    /// The state of a `<prefix>/status` payload, reading only its `state` field (a reader
    /// tolerant of the rest, as an agent of an older or newer server must be); `None` if it is
    /// not a JSON object with a known state.
    pub fn of_status(bytes: &[u8]) -> Option<RunState> {
        #[derive(Deserialize)]
        struct StateOnly {
            state: RunState,
        }
        serde_json::from_slice::<StateOnly>(bytes)
            .ok()
            .map(|s| s.state)
    }
}

/// `<prefix>/status`: published on every change of state and every `run.status_period_secs`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// The tick being served.
    pub tick: u64,
    /// What the server is doing.
    pub state: RunState,
    /// `lockstep` or `realtime`.
    pub clock: String,
    /// Ticks per wall-clock second since the previous status.
    pub ticks_per_sec: f64,
    /// The robots whose command for this tick has not arrived.
    pub waiting_for: Vec<usize>,
    /// The robots whose agent is attached (its liveliness token is present).
    pub attached: Vec<usize>,
}

/// The reply to `control/info`: the run's settings and state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Info {
    /// [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// The server's version.
    pub arena_version: String,
    /// The key prefix.
    pub prefix: String,
    /// Number of robots.
    pub robot_count: usize,
    /// Simulated seconds per tick.
    pub period_secs: f64,
    /// Side of the arena square.
    pub arena_side_m: f64,
    /// The run's seed.
    pub seed: u64,
    /// `lockstep` or `realtime`.
    pub clock: String,
    /// The tick being served.
    pub tick: u64,
    /// Ticks the run was asked for.
    pub ticks_requested: u64,
    /// The current episode.
    pub episode: u32,
    /// Its world seed.
    pub episode_seed: u64,
    /// Its first tick.
    pub episode_first_tick: u64,
    /// Fixed episode length (0: one continuing episode).
    pub episode_ticks: u64,
    /// Paused by `control/pause`.
    pub paused: bool,
    /// The robots whose agent is attached.
    pub attached: Vec<usize>,
    /// The run directory, as the server was given it.
    pub out_dir: String,
}

/// The reply to `control/pause`, `control/resume` and `control/stop`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ControlAck {
    /// Always true (an error is a Zenoh error reply).
    pub ok: bool,
    /// After pause or resume: whether the run is paused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paused: Option<bool>,
    /// After stop: the run is stopping.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopping: Option<bool>,
}

/// What `control/reset` answers: the episode that will start, its seed and its first tick,
/// and the last tick of the episode it ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResetReply {
    /// Always true (an error is a Zenoh error reply).
    pub ok: bool,
    /// The new episode's number.
    pub episode: u32,
    /// Its world seed.
    pub seed: u64,
    /// Its first tick (the tick after `last_tick`).
    pub first_tick: u64,
    /// The last tick of the episode that ends: its answer is not applied.
    pub last_tick: u64,
}

/// JSON text of any of the messages above (they always serialise).
pub fn to_json<T: Serialize>(message: &T) -> String {
    serde_json::to_string(message).expect("control messages are always representable as JSON")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_what_it_encodes_and_refuses_the_rest() {
        for request in [
            ResetRequest::default(),
            ResetRequest {
                seed: Some(u64::MAX),
            },
        ] {
            assert_eq!(ResetRequest::decode(&request.encode()).unwrap(), request);
        }
        assert_eq!(
            ResetRequest::decode(b"  \n").unwrap(),
            ResetRequest::default()
        );
        assert_eq!(
            ResetRequest::decode(br#"{"seed": 7}"#).unwrap().seed,
            Some(7)
        );
        for bad in [
            &br#"{"seed": -1}"#[..],
            br#"{"seed": 18446744073709551616}"#,
            br#"{"seed": 1.5}"#,
            br#"{"seeds": 1}"#,
            b"[1]",
            b"\xff",
        ] {
            assert!(ResetRequest::decode(bad).is_err(), "{bad:?}");
        }
        assert!(matches!(
            ResetRequest::decode(&vec![b' '; MAX_CONTROL_BYTES + 1]),
            Err(ControlError::TooLong(_))
        ));
    }

    #[test]
    fn status_and_replies_keep_their_wire_form() {
        let status = Status {
            tick: 3,
            state: RunState::Waiting,
            clock: "lockstep".into(),
            ticks_per_sec: 0.0,
            waiting_for: vec![1],
            attached: vec![0, 1],
        };
        let json = to_json(&status);
        assert_eq!(
            json,
            r#"{"tick":3,"state":"waiting","clock":"lockstep","ticks_per_sec":0.0,"waiting_for":[1],"attached":[0,1]}"#
        );
        assert_eq!(serde_json::from_str::<Status>(&json).unwrap(), status);
        let paused = ControlAck {
            ok: true,
            paused: Some(true),
            stopping: None,
        };
        assert_eq!(to_json(&paused), r#"{"ok":true,"paused":true}"#);
        let stopping = ControlAck {
            ok: true,
            paused: None,
            stopping: Some(true),
        };
        assert_eq!(to_json(&stopping), r#"{"ok":true,"stopping":true}"#);
    }

    #[test]
    fn the_state_of_a_status_ends_agents_only_when_over() {
        for state in ["completed", "stopped", "failed"] {
            let json = format!(r#"{{"tick":3,"state":"{state}","waiting_for":[]}}"#);
            assert!(
                RunState::of_status(json.as_bytes()).unwrap().is_over(),
                "{state}"
            );
        }
        for json in [
            r#"{"tick":3,"state":"waiting"}"#,
            r#"{"tick":3,"state":"running"}"#,
            r#"{"tick":3,"state":"paused"}"#,
        ] {
            assert!(
                !RunState::of_status(json.as_bytes()).unwrap().is_over(),
                "{json}"
            );
        }
        for bad in [r#"{"state":7}"#, "not json", r#"{"state":"dancing"}"#, "[]"] {
            assert_eq!(RunState::of_status(bad.as_bytes()), None, "{bad}");
        }
    }
}
