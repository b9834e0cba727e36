//! Payloads of the control queryables (`<prefix>/control/<op>`, docs/design.md §4.4, §4.9).
//! Only `control/reset` takes one.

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
}
