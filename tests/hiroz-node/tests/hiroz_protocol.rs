//! arena-ros2's key expressions and liveliness tokens against `hiroz-protocol` 0.2.1, an
//! independent implementation of rmw_zenoh's conventions: its formatter builds the same strings
//! from the same entities, its parser reads ours back to them, and it decodes the mirror's QoS
//! strings to the profiles they declare. (Here, outside Arena's workspace, because
//! hiroz-protocol needs Zenoh's default features; `scripts/build-hiroz-node.sh` runs it.)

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

#[test]
fn hiroz_reads_the_mirrors_qos_strings_as_declared() {
    for qos in [Qos::DEFAULT, Qos::SENSOR_DATA, Qos::STATIC_TF] {
        assert_eq!(
            QosProfile::decode(&qos.encode()),
            Ok(hiroz_qos(&qos)),
            "{qos:?}"
        );
    }
}
