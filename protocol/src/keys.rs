//! Every Zenoh key expression of the protocol (docs/design.md §4.3). No other module or crate
//! builds or parses keys by hand.
//!
//! `prefix` is the arena's prefix ([`DEFAULT_PREFIX`] unless configured; check configured ones
//! with [`validate_prefix`]) and `k` the robot index.
//!
//! | function | key |
//! |---|---|
//! | [`obs`] | `<prefix>/robot_<k>/obs` |
//! | [`cmd_vel`] | `<prefix>/robot_<k>/cmd_vel` |
//! | [`telemetry`] | `<prefix>/robot_<k>/telemetry` |
//! | [`agent_token`] | `<prefix>/robot_<k>/agent` (liveliness) |
//! | [`truth`] | `<prefix>/truth` |
//! | [`truth_obs`] | `<prefix>/truth/robot_<k>/obs` |
//! | [`status`] | `<prefix>/status` |
//! | [`server_token`] | `<prefix>/server` (liveliness) |
//! | [`control`] | `<prefix>/control/{info,reset,pause,resume,stop}` |

use std::fmt;
use std::str::FromStr;

/// The default key prefix.
pub const DEFAULT_PREFIX: &str = "arena";

/// Why a prefix (or a control operation name) is not acceptable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// The prefix is empty.
    #[error("key prefix is empty")]
    Empty,
    /// The prefix contains a character with a meaning in key expressions.
    #[error("key prefix contains the forbidden character {0:?}")]
    ForbiddenChar(char),
    /// The prefix starts or ends with `/`.
    #[error("key prefix starts or ends with '/'")]
    EdgeSlash,
    /// The prefix contains `//`.
    #[error("key prefix has an empty segment")]
    EmptySegment,
    /// Not one of the control operations.
    #[error("unknown control operation {0:?}")]
    UnknownControlOp(String),
}

/// Checks that `prefix` can start our keys: non-empty, no `*`, `$`, `#`, `?`, no leading or
/// trailing `/`, no empty segment.
pub fn validate_prefix(prefix: &str) -> Result<(), KeyError> {
    if prefix.is_empty() {
        return Err(KeyError::Empty);
    }
    if let Some(c) = prefix.chars().find(|c| matches!(c, '*' | '$' | '#' | '?')) {
        return Err(KeyError::ForbiddenChar(c));
    }
    if prefix.starts_with('/') || prefix.ends_with('/') {
        return Err(KeyError::EdgeSlash);
    }
    if prefix.contains("//") {
        return Err(KeyError::EmptySegment);
    }
    Ok(())
}

fn robot_key(prefix: &str, k: usize, leaf: &str) -> String {
    format!("{prefix}/robot_{k}/{leaf}")
}

/// `<prefix>/robot_<k>/obs`: observations of robot k (server → agent k).
pub fn obs(prefix: &str, k: usize) -> String {
    robot_key(prefix, k, "obs")
}

/// `<prefix>/robot_<k>/cmd_vel`: velocity commands for robot k (agent k → server).
pub fn cmd_vel(prefix: &str, k: usize) -> String {
    robot_key(prefix, k, "cmd_vel")
}

/// `<prefix>/robot_<k>/telemetry`: JSON telemetry of agent k (agent k → recorder).
pub fn telemetry(prefix: &str, k: usize) -> String {
    robot_key(prefix, k, "telemetry")
}

/// `<prefix>/robot_<k>/agent`: liveliness token of the agent driving robot k.
pub fn agent_token(prefix: &str, k: usize) -> String {
    robot_key(prefix, k, "agent")
}

/// `<prefix>/truth`: ground truth with robot ids (server → viewers, recorder; never agents).
pub fn truth(prefix: &str) -> String {
    format!("{prefix}/truth")
}

/// `<prefix>/truth/robot_<k>/obs`: a copy of robot k's observation for viewers (its scan), in
/// the ground truth's space: never readable by agents under the secure profile.
pub fn truth_obs(prefix: &str, k: usize) -> String {
    format!("{prefix}/truth/robot_{k}/obs")
}

/// `<prefix>/truth/robot_$*/obs`: every robot's observation copy.
pub fn truth_obs_all(prefix: &str) -> String {
    format!("{prefix}/truth/robot_$*/obs")
}

/// `<prefix>/status`: JSON server status (server → all).
pub fn status(prefix: &str) -> String {
    format!("{prefix}/status")
}

/// `<prefix>/server`: liveliness token of the server.
pub fn server_token(prefix: &str) -> String {
    format!("{prefix}/server")
}

/// `<prefix>/control/<op>`: the queryable for control operation `op`.
pub fn control(prefix: &str, op: ControlOp) -> String {
    format!("{prefix}/control/{}", op.as_str())
}

/// `<prefix>/robot_$*/cmd_vel`: every robot's commands (the server subscribes to this).
pub fn cmd_vel_all(prefix: &str) -> String {
    format!("{prefix}/robot_$*/cmd_vel")
}

/// `<prefix>/robot_$*/agent`: every agent's liveliness token.
pub fn agent_token_all(prefix: &str) -> String {
    format!("{prefix}/robot_$*/agent")
}

/// `<prefix>/robot_$*/telemetry`: every agent's telemetry.
pub fn telemetry_all(prefix: &str) -> String {
    format!("{prefix}/robot_$*/telemetry")
}

/// `<prefix>/control/*`: every control operation.
pub fn control_all(prefix: &str) -> String {
    format!("{prefix}/control/*")
}

/// The robot index k of a key `<prefix>/robot_<k>/<rest>` (`rest` non-empty), or `None`.
///
/// Strict: k is plain decimal digits without leading zeros (`robot_0` yes, `robot_01` no), no
/// sign, fits `usize`.
pub fn robot_of(prefix: &str, key: &str) -> Option<usize> {
    let rest = key.strip_prefix(prefix)?.strip_prefix("/robot_")?;
    let (digits, leaf) = rest.split_once('/')?;
    if leaf.is_empty() || digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    if digits.len() > 1 && digits.starts_with('0') {
        return None;
    }
    digits.parse().ok()
}

/// The control operation of a key `<prefix>/control/<op>`, or `None`.
pub fn control_op_of(prefix: &str, key: &str) -> Option<ControlOp> {
    let op = key.strip_prefix(prefix)?.strip_prefix("/control/")?;
    ControlOp::from_segment(op)
}

/// A run-control operation, queried on `<prefix>/control/<op>` (JSON).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ControlOp {
    /// Introspection: protocol version, arena, robots, period, seed.
    Info,
    /// Reset the world.
    Reset,
    /// Pause the clock.
    Pause,
    /// Resume the clock.
    Resume,
    /// Stop the server.
    Stop,
}

impl ControlOp {
    /// Every operation, in declaration order.
    pub const ALL: [ControlOp; 5] = [
        ControlOp::Info,
        ControlOp::Reset,
        ControlOp::Pause,
        ControlOp::Resume,
        ControlOp::Stop,
    ];

    /// The key segment: `info`, `reset`, `pause`, `resume`, `stop`.
    pub const fn as_str(self) -> &'static str {
        match self {
            ControlOp::Info => "info",
            ControlOp::Reset => "reset",
            ControlOp::Pause => "pause",
            ControlOp::Resume => "resume",
            ControlOp::Stop => "stop",
        }
    }

    /// The operation whose key segment is exactly `segment`.
    pub fn from_segment(segment: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|op| op.as_str() == segment)
    }
}

impl fmt::Display for ControlOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ControlOp {
    type Err = KeyError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_segment(s).ok_or_else(|| KeyError::UnknownControlOp(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: &str = DEFAULT_PREFIX;

    #[test]
    fn builders() {
        assert_eq!(obs(P, 0), "arena/robot_0/obs");
        assert_eq!(cmd_vel(P, 12), "arena/robot_12/cmd_vel");
        assert_eq!(telemetry("lab/a1", 3), "lab/a1/robot_3/telemetry");
        assert_eq!(agent_token(P, 7), "arena/robot_7/agent");
        assert_eq!(truth(P), "arena/truth");
        assert_eq!(truth_obs(P, 2), "arena/truth/robot_2/obs");
        assert_eq!(truth_obs_all(P), "arena/truth/robot_$*/obs");
        assert_eq!(status(P), "arena/status");
        assert_eq!(server_token(P), "arena/server");
        assert_eq!(control(P, ControlOp::Info), "arena/control/info");
        assert_eq!(control(P, ControlOp::Resume), "arena/control/resume");
        assert_eq!(cmd_vel_all(P), "arena/robot_$*/cmd_vel");
        assert_eq!(agent_token_all(P), "arena/robot_$*/agent");
        assert_eq!(telemetry_all(P), "arena/robot_$*/telemetry");
        assert_eq!(control_all(P), "arena/control/*");
    }

    #[test]
    fn robot_parser() {
        for k in [0usize, 1, 9, 10, 123, usize::MAX] {
            for key in [obs(P, k), cmd_vel(P, k), telemetry(P, k), agent_token(P, k)] {
                assert_eq!(robot_of(P, &key), Some(k), "{key}");
            }
            assert_eq!(robot_of("lab/a1", &cmd_vel("lab/a1", k)), Some(k));
        }
        for bad in [
            "arena/robot_01/obs",
            "arena/robot_00/obs",
            "arena/robot_/obs",
            "arena/robot_x/obs",
            "arena/robot_1x/obs",
            "arena/robot_+1/obs",
            "arena/robot_-1/obs",
            "arena/robot_ 1/obs",
            "arena/robot_1",
            "arena/robot_1/",
            "arena/robot_$*/cmd_vel",
            "arena/robot_99999999999999999999999/obs",
            "arenas/robot_1/obs",
            "other/robot_1/obs",
            "arena/truth",
            "arena//robot_1/obs",
            "",
        ] {
            assert_eq!(robot_of(P, bad), None, "{bad}");
        }
        // a different prefix does not match
        assert_eq!(robot_of("lab", &obs(P, 1)), None);
    }

    #[test]
    fn control_ops() {
        assert_eq!(ControlOp::ALL.len(), 5);
        for op in ControlOp::ALL {
            assert_eq!(control_op_of(P, &control(P, op)), Some(op));
            assert_eq!(op.as_str().parse::<ControlOp>(), Ok(op));
            assert_eq!(op.to_string(), op.as_str());
        }
        assert_eq!(control_op_of(P, "arena/control/Info"), None);
        assert_eq!(control_op_of(P, "arena/control/info/x"), None);
        assert_eq!(control_op_of(P, "arena/control/*"), None);
        assert_eq!(control_op_of("lab", "arena/control/info"), None);
        assert_eq!(
            "halt".parse::<ControlOp>(),
            Err(KeyError::UnknownControlOp("halt".into()))
        );
    }

    #[test]
    fn prefixes() {
        for ok in ["arena", "lab/arena_2", "a-b.c/d"] {
            assert_eq!(validate_prefix(ok), Ok(()), "{ok}");
        }
        assert_eq!(validate_prefix(""), Err(KeyError::Empty));
        for c in ['*', '$', '#', '?'] {
            assert_eq!(
                validate_prefix(&format!("ar{c}na")),
                Err(KeyError::ForbiddenChar(c))
            );
        }
        assert_eq!(validate_prefix("/arena"), Err(KeyError::EdgeSlash));
        assert_eq!(validate_prefix("arena/"), Err(KeyError::EdgeSlash));
        assert_eq!(validate_prefix("/"), Err(KeyError::EdgeSlash));
        assert_eq!(validate_prefix("a//b"), Err(KeyError::EmptySegment));
    }
}
