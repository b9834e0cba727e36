//! The mirror's names against independent implementations of rmw_zenoh's conventions:
//!
//! * RIHS01 hashes against `tests/rihs01.json`, which `agent-py/tests/test_ros2_hashes.py`
//!   checks against rosbags;
//! * key expressions and liveliness tokens against `hiroz-protocol` (its formatter builds the
//!   same strings, its parser reads ours back to the same entities);
//! * QoS strings against rmw_zenoh_cpp's own output (`tests/fixtures/qos_*.tsv`, copied from
//!   `hiroz-protocol` 0.2.1's golden vectors: see `tests/fixtures/README.md`).

use std::collections::BTreeMap;

use arena_ros2::names::{self, Durability, EndpointKind, NodeName, Qos, Reliability};
use arena_ros2::rihs::rihs01;
use arena_ros2::{CommandType, Ros2Topic};
use hiroz_protocol::entity::{
    EndpointEntity, EndpointKind as HirozKind, Entity, NodeEntity, TypeHash, TypeInfo,
};
use hiroz_protocol::qos::{QosDurability, QosHistory, QosProfile, QosReliability};
use hiroz_protocol::KeyExprFormat;
use zenoh::key_expr::KeyExpr;
use zenoh::session::ZenohId;

const ZID: &str = "1234567890abcdef1234567890abcdef";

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

fn hiroz_qos(qos: &Qos) -> QosProfile {
    QosProfile {
        reliability: match qos.reliability {
            Reliability::Reliable => QosReliability::Reliable,
            Reliability::BestEffort => QosReliability::BestEffort,
        },
        durability: match qos.durability {
            Durability::Volatile => QosDurability::Volatile,
            Durability::TransientLocal => QosDurability::TransientLocal,
        },
        history: QosHistory::KeepLast(qos.depth as usize),
        ..QosProfile::default()
    }
}

fn hiroz_node(domain_id: u32) -> NodeEntity {
    // The root namespace, as a parsed token gives it back (empty).
    NodeEntity {
        domain_id: domain_id as usize,
        z_id: ZID.parse::<ZenohId>().unwrap(),
        id: 0,
        name: "arena".to_string(),
        namespace: String::new(),
        enclave: String::new(),
    }
}

#[test]
fn the_node_token_is_hiroz_protocols() {
    let format = KeyExprFormat::default();
    for domain_id in [0, 7, 232] {
        let node = NodeName {
            domain_id,
            zid: ZID.into(),
            id: 0,
            name: "arena".into(),
        };
        let ours = node.token();
        let theirs = format
            .node_liveliness_key_expr(&hiroz_node(domain_id))
            .unwrap();
        assert_eq!(ours, theirs.as_str());
        let ke = KeyExpr::try_from(ours.as_str()).unwrap();
        match format.parse_liveliness(&ke).unwrap() {
            Entity::Node(n) => {
                assert_eq!(
                    (n.domain_id, n.name.as_str()),
                    (domain_id as usize, "arena")
                );
                assert_eq!(n.z_id.to_string(), ZID);
                assert!(n.namespace.is_empty() && n.enclave.is_empty());
            }
            other => panic!("a node token parsed as {other:?}"),
        }
    }
}

#[test]
fn data_keys_and_endpoint_tokens_are_hiroz_protocols() {
    let format = KeyExprFormat::default();
    let domain_id = 3;
    let node = NodeName {
        domain_id,
        zid: ZID.into(),
        id: 0,
        name: "arena".into(),
    };
    let mut endpoints: Vec<(String, &str, Qos, EndpointKind)> = Ros2Topic::all(2)
        .map(|t| (t.name(), t.type_name(), t.qos(), EndpointKind::Publisher))
        .collect();
    for ty in CommandType::ALL {
        endpoints.push((
            "/robot_1/cmd_vel".into(),
            ty.type_name(),
            Qos::DEFAULT,
            EndpointKind::Subscription,
        ));
    }
    for (i, (topic, ty, qos, kind)) in endpoints.iter().enumerate() {
        let id = i as u32 + 1;
        let hash = rihs01(ty).unwrap();
        let entity = EndpointEntity {
            id: id as usize,
            node: Some(hiroz_node(domain_id)),
            kind: match kind {
                EndpointKind::Publisher => HirozKind::Publisher,
                EndpointKind::Subscription => HirozKind::Subscription,
            },
            topic: topic.clone(),
            type_info: Some(TypeInfo::new(
                &names::dds_type_name(ty),
                TypeHash::from_rihs_string(&hash).unwrap(),
            )),
            qos: hiroz_qos(qos),
        };
        // The data key.
        let ours = names::data_key(domain_id, topic, ty, &hash);
        assert_eq!(ours, format.topic_key_expr(&entity).unwrap().as_str());
        assert!(ours.starts_with(&format!("3{topic}/")), "{ours}");
        // The token, built alike and parsed back.
        let ours = node.endpoint_token(id, *kind, topic, ty, &hash, qos);
        let zid: ZenohId = ZID.parse().unwrap();
        let theirs = format.liveliness_key_expr(&entity, &zid).unwrap();
        assert_eq!(ours, theirs.as_str());
        let ke = KeyExpr::try_from(ours.as_str()).unwrap();
        match format.parse_liveliness(&ke).unwrap() {
            Entity::Endpoint(e) => assert_eq!(e, entity),
            other => panic!("an endpoint token parsed as {other:?}"),
        }
        // And the server's own parser reads it back.
        let remote = names::parse_endpoint_token(domain_id, &ours).unwrap();
        assert_eq!(
            (remote.kind, remote.topic.as_str()),
            (*kind, topic.as_str())
        );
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
    // The mirror's own profiles are among them, and read back by hiroz as declared.
    for (qos, expected) in [
        (Qos::DEFAULT, "::,10:,:,:,,"),
        (Qos::SENSOR_DATA, "2::,5:,:,:,,"),
        (Qos::STATIC_TF, ":1:,1:,:,:,,"),
    ] {
        assert!(rows.iter().any(|(q, s)| q == &qos && s == expected));
        assert_eq!(QosProfile::decode(expected), Ok(hiroz_qos(&qos)));
    }
}
