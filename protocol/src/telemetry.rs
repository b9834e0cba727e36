//! Agent telemetry (`<prefix>/robot_<k>/telemetry`, JSON): what an agent decided at a tick and
//! why, logged by the server's recorder beside the ground truth.
//!
//! An agent publishes tick n's telemetry *before* its tick-n command, on the same session, so the
//! server has it when it records tick n.

use serde::{Deserialize, Serialize};

/// Largest telemetry message accepted, in bytes.
pub const MAX_TELEMETRY_BYTES: usize = 4096;

/// One tick of one agent. Every field but `tick` is optional: a scripted agent sends little.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Telemetry {
    /// The tick this telemetry belongs to (the observation's `tick`).
    pub tick: u64,
    /// R_t: the reward of the previous action, measured on this tick's observation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reward: Option<f64>,
    /// The anticipation term Cr used in this tick's stored transition.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cr: Option<f64>,
    /// Index of the action chosen at this tick.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action: Option<usize>,
    /// Q-values of this tick's state, one per action.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub q_values: Vec<f64>,
    /// The Boltzmann inverse temperature k_t.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_t: Option<f64>,
    /// Loss of the training step made at this tick.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
    /// Index in the received (anonymous) pose list the agent took for itself.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub self_index: Option<usize>,
    /// Predicted (x_self, y_self, x_other, y_other) at t+1, in metres, when anticipating.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prediction: Option<[f64; 4]>,
}

/// Why telemetry bytes were refused.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// Bigger than [`MAX_TELEMETRY_BYTES`].
    #[error("telemetry of {0} bytes exceeds {MAX_TELEMETRY_BYTES}")]
    TooLong(usize),
    /// Not the JSON of a [`Telemetry`].
    #[error("invalid telemetry JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// A NaN or infinite number.
    #[error("non-finite telemetry value in {0}")]
    NonFinite(&'static str),
}

impl Telemetry {
    /// Encodes as JSON bytes.
    pub fn encode(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("telemetry is always representable as JSON")
    }

    /// Decodes and validates (size, schema, finite numbers).
    pub fn decode(bytes: &[u8]) -> Result<Telemetry, TelemetryError> {
        if bytes.len() > MAX_TELEMETRY_BYTES {
            return Err(TelemetryError::TooLong(bytes.len()));
        }
        let t: Telemetry = serde_json::from_slice(bytes)?;
        let finite = |v: Option<f64>| v.is_none_or(f64::is_finite);
        for (name, v) in [
            ("reward", t.reward),
            ("cr", t.cr),
            ("k_t", t.k_t),
            ("loss", t.loss),
        ] {
            if !finite(v) {
                return Err(TelemetryError::NonFinite(name));
            }
        }
        if !t.q_values.iter().all(|q| q.is_finite()) {
            return Err(TelemetryError::NonFinite("q_values"));
        }
        if !t.prediction.is_none_or(|p| p.iter().all(|v| v.is_finite())) {
            return Err(TelemetryError::NonFinite("prediction"));
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_sparse_encoding() {
        let t = Telemetry {
            tick: 7,
            reward: Some(-0.2),
            action: Some(2),
            q_values: vec![0.1, 0.2, 0.3],
            ..Telemetry::default()
        };
        let bytes = t.encode();
        assert_eq!(Telemetry::decode(&bytes).unwrap(), t);
        let text = String::from_utf8(bytes).unwrap();
        assert!(!text.contains("loss"), "absent fields are not sent: {text}");
    }

    #[test]
    fn bad_input_is_a_typed_error() {
        assert!(matches!(
            Telemetry::decode(b"{"),
            Err(TelemetryError::Json(_))
        ));
        assert!(matches!(
            Telemetry::decode(br#"{"tick":1,"nope":2}"#),
            Err(TelemetryError::Json(_))
        ));
        assert!(matches!(
            Telemetry::decode(&vec![b' '; MAX_TELEMETRY_BYTES + 1]),
            Err(TelemetryError::TooLong(_))
        ));
        // serde_json refuses NaN literals; a huge exponent overflows to an error too.
        assert!(Telemetry::decode(br#"{"tick":1,"reward":1e999}"#).is_err());
    }
}
