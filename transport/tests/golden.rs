//! The golden table `golden_config.json`: connection flags → the Zenoh configuration they give
//! (or the refusal), shared with the Python agent's tests, which check its own implementation
//! of these rules (`agent-py/python/arena_agent/transport.py`) against the same table.

use arena_transport::{ConnectArgs, Role};
use serde_json::Value;

fn strings(args: &Value, key: &str) -> Vec<String> {
    args.get(key)
        .and_then(Value::as_array)
        .map(|a| a.iter().map(|v| v.as_str().unwrap().to_string()).collect())
        .unwrap_or_default()
}

/// Whether `actual` has `expected`: equal, numbers compared as numbers, an object matching
/// when it has the expected fields with the expected values.
fn matches(expected: &Value, actual: &Value) -> bool {
    match (expected, actual) {
        (Value::Object(e), Value::Object(a)) => e
            .iter()
            .all(|(k, v)| a.get(k).is_some_and(|x| matches(v, x))),
        (Value::Number(e), Value::Number(a)) => e.as_f64() == a.as_f64(),
        _ => expected == actual,
    }
}

#[test]
fn the_golden_table_holds() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden_config.json");
    let table: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let cases = table["cases"].as_array().unwrap();
    assert!(cases.len() >= 10);
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let name = case["name"].as_str().unwrap();
        let args = &case["args"];
        let zenoh_config = args
            .get("zenoh_config")
            .and_then(Value::as_str)
            .map(|text| {
                let file = dir.path().join(format!("case_{i}.json5"));
                std::fs::write(&file, text).unwrap();
                file
            });
        let connect = ConnectArgs {
            mode: args.get("mode").and_then(Value::as_str).map(|m| match m {
                "peer" => arena_transport::Mode::Peer,
                "client" => arena_transport::Mode::Client,
                "router" => arena_transport::Mode::Router,
                other => panic!("{name}: mode {other}"),
            }),
            listen: strings(args, "listen"),
            connect: strings(args, "connect"),
            zenoh_config,
            cfg: strings(args, "cfg"),
            prefix: args
                .get("prefix")
                .and_then(Value::as_str)
                .unwrap_or("arena")
                .to_string(),
        };
        let role = match case["role"].as_str().unwrap() {
            "server" => Role::Server,
            "agent" => Role::Agent,
            other => panic!("{name}: role {other}"),
        };
        match (connect.to_config(role), case.get("error")) {
            (Ok(config), None) => {
                for (key, expected) in case["expect"].as_object().unwrap() {
                    let actual: Value = config
                        .get_json(key)
                        .ok()
                        .and_then(|j| serde_json::from_str(&j).ok())
                        .unwrap_or(Value::Null);
                    if !matches(expected, &actual) {
                        failures.push(format!("{name}: {key} = {actual}, expected {expected}"));
                    }
                }
            }
            (Err(e), Some(error)) => {
                let error = error.as_str().unwrap();
                if !format!("{e:#}").contains(error) {
                    failures.push(format!("{name}: error {e:#}, expected {error:?}"));
                }
            }
            (Ok(_), Some(error)) => failures.push(format!("{name}: accepted, expected {error}")),
            (Err(e), None) => failures.push(format!("{name}: refused: {e:#}")),
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
