//! `arena-agent twin` (hidden): a policy deciding recorded observations, one JSON line per tick,
//! so that the twin agents of the two languages can be compared on the same inputs
//! (`agent-py/tests/test_twins.py`; `python -m arena_agent twin` prints the same lines).
//!
//! The observation file holds one robot's observations in tick order, each as
//! `[u32 little-endian length][CDR bytes]` (what `agent-py/tests/harness.py` records from a
//! live `arena serve`). Each output line is an object: `tick`, `linear_mps`, `angular_radps`
//! (the command), `telemetry` (what the agent would publish, or `null`), `state`,
//! `probabilities` and `draw` (the DQN's state s_t, π(·|s_t) and the uniform draw that picked
//! the action, or `null` for a scripted policy). Floats are printed exactly (an `f32` as the
//! `f64` of the same value).

use std::io::Write;
use std::path::Path;

use anyhow::{bail, Context, Result};
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::Observation;

use crate::policy::Policy;

/// The observations of an observation file, in file order.
pub fn read_observations(path: &Path) -> Result<Vec<Observation>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let Some(len) = bytes.get(at..at + 4) else {
            bail!("{}: truncated length at byte {at}", path.display());
        };
        let len = u32::from_le_bytes([len[0], len[1], len[2], len[3]]) as usize;
        let Some(message) = bytes.get(at + 4..at + 4 + len) else {
            bail!("{}: truncated observation at byte {at}", path.display());
        };
        out.push(
            Observation::decode(message)
                .with_context(|| format!("{}: observation at byte {at}", path.display()))?,
        );
        at += 4 + len;
    }
    Ok(out)
}

/// Lets `policy` decide every observation in order, writing one line per tick to `out`, then
/// finishes it.
pub fn run(
    policy: &mut dyn Policy,
    observations: &[Observation],
    out: &mut impl Write,
) -> Result<()> {
    for obs in observations {
        let decision = policy.decide(obs)?;
        let inputs = policy.last_inputs();
        let line = serde_json::json!({
            "tick": obs.tick,
            "linear_mps": decision.action.linear_mps,
            "angular_radps": decision.action.angular_radps,
            "telemetry": decision.telemetry,
            "state": inputs.as_ref().map(|i| &i.state),
            "probabilities": inputs.as_ref().map(|i| &i.probabilities),
            "draw": inputs.as_ref().map(|i| i.draw),
        });
        serde_json::to_writer(&mut *out, &line)?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    policy.finish()
}
