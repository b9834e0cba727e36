//! The mirror's names against independent references, without Zenoh or hiroz:
//!
//! * RIHS01 hashes against `tests/rihs01.json`, which `agent-py/tests/test_ros2_hashes.py`
//!   checks against rosbags;
//! * QoS strings against rmw_zenoh_cpp's own output (`tests/fixtures/qos_*.tsv`, copied from
//!   `hiroz-protocol` 0.2.1's golden vectors: see `tests/fixtures/README.md`).
//!
//! Key expressions and tokens are checked against `hiroz-protocol` in
//! `tests/hiroz-node/tests/hiroz_protocol.rs` (outside the workspace: hiroz-protocol needs
//! Zenoh's default features).

use std::collections::BTreeMap;

use arena_ros2::names::{Durability, Qos, Reliability};
use arena_ros2::rihs::rihs01;
use arena_ros2::{CommandType, Ros2Topic};

fn golden_hashes() -> BTreeMap<String, String> {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/rihs01.json")).unwrap();
    let table: BTreeMap<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
    table
        .into_iter()
        .filter(|(k, _)| !k.starts_with('_'))
        .map(|(k, v)| (k, v.as_str().unwrap().to_string()))
        .collect()
}

/// Every type of the mirror, published or subscribed to.
fn mirror_types() -> Vec<&'static str> {
    let mut types: Vec<&str> = Ros2Topic::all(1).map(Ros2Topic::type_name).collect();
    types.extend(CommandType::ALL.map(CommandType::type_name));
    types.sort_unstable();
    types.dedup();
    types
}

#[test]
fn rihs01_hashes_are_those_rosbags_computes() {
    let golden = golden_hashes();
    let types = mirror_types();
    assert_eq!(
        golden.keys().map(String::as_str).collect::<Vec<_>>(),
        types,
        "the table covers every type of the mirror"
    );
    for ty in types {
        assert_eq!(rihs01(ty).as_deref(), Some(golden[ty].as_str()), "{ty}");
    }
}

/// The rows of a golden QoS file of rmw_zenoh_cpp that Arena's profiles can express: keep
/// last, infinite deadline, lifespan and lease, automatic liveliness.
fn golden_rows(file: &str) -> Vec<(Qos, String)> {
    let path = format!("{}/tests/fixtures/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(path).unwrap();
    let infinite = ["9223372036", "854775807"];
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .filter_map(|line| {
            let (fields, qos) = line.split_once('\t')?;
            let f: Vec<&str> = fields.split(' ').collect();
            let expressible = f[2] == "1"
                && f[4..6] == infinite
                && f[6..8] == infinite
                && f[8] == "1"
                && f[9..11] == infinite;
            expressible.then(|| {
                let reliability = match f[0] {
                    "1" => Reliability::Reliable,
                    "2" => Reliability::BestEffort,
                    other => panic!("reliability {other}"),
                };
                let durability = match f[1] {
                    "1" => Durability::TransientLocal,
                    "2" => Durability::Volatile,
                    other => panic!("durability {other}"),
                };
                let depth = f[3].parse().unwrap();
                (
                    Qos {
                        reliability,
                        durability,
                        depth,
                    },
                    qos.to_string(),
                )
            })
        })
        .collect()
}

#[test]
fn qos_strings_are_rmw_zenoh_cpps() {
    let mut rows = golden_rows("qos_grid.tsv");
    rows.extend(golden_rows("qos_depths.tsv"));
    assert!(rows.len() > 400, "{} rows", rows.len());
    for (qos, expected) in &rows {
        assert_eq!(&qos.encode(), expected, "{qos:?}");
    }
    // The mirror's own profiles are among them.
    for (qos, expected) in [
        (Qos::DEFAULT, "::,10:,:,:,,"),
        (Qos::SENSOR_DATA, "2::,5:,:,:,,"),
        (Qos::STATIC_TF, ":1:,1:,:,:,,"),
    ] {
        assert!(
            rows.iter().any(|(q, s)| q == &qos && s == expected),
            "{expected}"
        );
    }
}
