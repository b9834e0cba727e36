//! `arena serve --ready-file FILE`: the declared way to learn that a server is up and where it
//! listens (a port 0 has become a real port), for programs that start one (Python's
//! `LocalServer`, scripts): written atomically once every listener is bound, before the server
//! waits for its agents. Nobody parses a log line.

use serde::{Deserialize, Serialize};

use crate::JsonRecord;

/// The ready file's record.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServeReady {
    /// [`crate::SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The endpoints agents connect to, in the order of `--listen`, each with the port the
    /// listener was given (`tcp/127.0.0.1:41234`).
    pub endpoints: Vec<String>,
    /// The key prefix of the arena (`--prefix`).
    pub prefix: String,
    /// The server's process id.
    pub pid: u32,
    /// The run directory, as given.
    pub out_dir: String,
}

impl JsonRecord for ServeReady {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_refuses_what_is_not_it() {
        let ready = ServeReady {
            schema_version: crate::SCHEMA_VERSION,
            endpoints: vec!["tcp/127.0.0.1:41234".into()],
            prefix: "arena".into(),
            pid: 7,
            out_dir: "runs/x".into(),
        };
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ready.json");
        crate::write_json_atomic(&path, &ready).unwrap();
        assert_eq!(crate::read_json::<ServeReady>(&path).unwrap(), ready);
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("\"pid\"", "\"pod\"");
        assert!(crate::parse_json::<ServeReady>(&path, &text).is_err());
    }
}
