//! rmw_zenoh's conventions (Jazzy ≥ 0.2.4, Kilted, Rolling ≥ 0.6.0), as strings and bytes:
//! data key expressions, liveliness tokens, the QoS string in them, and the attachment every
//! put carries. Pure functions, tested against rmw_zenoh_cpp's golden QoS strings
//! (`ros2/tests/rmw_zenoh.rs`) and `hiroz-protocol`'s formatter and parser
//! (`tests/hiroz-node/tests/hiroz_protocol.rs`).

use sha2::{Digest, Sha256};

/// The liveliness tokens' admin space.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// What rmw_zenoh writes for an empty enclave or namespace, and in place of every `/` of a
/// name inside a token.
pub const EMPTY: &str = "%";

/// rmw_zenoh's history depth when none is given (`RMW_ZENOH_DEFAULT_HISTORY_DEPTH`): a QoS string
/// leaves the depth out when it is this one.
pub const DEFAULT_DEPTH: u32 = 42;

/// `pkg/msg/Type` → the DDS name rmw_zenoh uses in keys and tokens, `pkg::msg::dds_::Type_`.
pub fn dds_type_name(type_name: &str) -> String {
    let mut parts = type_name.rsplitn(2, '/');
    let ty = parts.next().unwrap_or(type_name);
    let namespace = parts.next().unwrap_or("").replace('/', "::");
    format!("{namespace}::dds_::{ty}_")
}

/// A name with every `/` replaced by `%`, as in a token.
pub fn mangle(name: &str) -> String {
    name.replace('/', EMPTY)
}

/// The key expression of a topic's data: `<domain>/<topic without its leading and trailing
/// '/'>/<dds type>/<RIHS01 hash>`.
pub fn data_key(domain_id: u32, topic: &str, type_name: &str, hash: &str) -> String {
    let topic = topic.strip_prefix('/').unwrap_or(topic);
    let topic = topic.strip_suffix('/').unwrap_or(topic);
    format!("{domain_id}/{topic}/{}/{hash}", dds_type_name(type_name))
}

/// `rmw_qos_reliability_policy_t`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reliability {
    /// `RMW_QOS_POLICY_RELIABILITY_RELIABLE` (1), rmw_zenoh's default.
    Reliable,
    /// `RMW_QOS_POLICY_RELIABILITY_BEST_EFFORT` (2).
    BestEffort,
}

/// `rmw_qos_durability_policy_t`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Durability {
    /// `RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL` (1): late subscribers get the last samples.
    TransientLocal,
    /// `RMW_QOS_POLICY_DURABILITY_VOLATILE` (2), rmw_zenoh's default.
    Volatile,
}

/// The QoS of an endpoint as its token declares it: keep-last `depth`, no deadline, lifespan or
/// lease, automatic liveliness (what Arena's endpoints use; every other field is the default).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// Reliable or best effort.
    pub reliability: Reliability,
    /// Volatile or transient local.
    pub durability: Durability,
    /// Keep-last depth.
    pub depth: u32,
}

impl Qos {
    /// ROS 2's default profile: reliable, volatile, keep last 10.
    pub const DEFAULT: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        depth: 10,
    };

    /// rclcpp's `SensorDataQoS`: best effort, volatile, keep last 5.
    pub const SENSOR_DATA: Qos = Qos {
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
        depth: 5,
    };

    /// tf2's static broadcaster: reliable, transient local, keep last 1.
    pub const STATIC_TF: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::TransientLocal,
        depth: 1,
    };

    /// rmw_zenoh's compact QoS string: `<reliability>:<durability>:<history>,<depth>:<deadline
    /// s>,<ns>:<lifespan s>,<ns>:<liveliness>,<lease s>,<ns>`, each field empty where it equals
    /// rmw_zenoh's default (reliable, volatile, keep last, depth 42, infinite durations,
    /// automatic liveliness).
    pub fn encode(&self) -> String {
        let reliability = match self.reliability {
            Reliability::Reliable => "",
            Reliability::BestEffort => "2",
        };
        let durability = match self.durability {
            Durability::Volatile => "",
            Durability::TransientLocal => "1",
        };
        let depth = if self.depth == DEFAULT_DEPTH {
            String::new()
        } else {
            self.depth.to_string()
        };
        format!("{reliability}:{durability}:,{depth}:,:,:,,")
    }
}

/// An endpoint's kind in its token.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndpointKind {
    /// `MP`.
    Publisher,
    /// `MS`.
    Subscription,
}

impl EndpointKind {
    /// The two letters of the token.
    pub fn as_str(self) -> &'static str {
        match self {
            EndpointKind::Publisher => "MP",
            EndpointKind::Subscription => "MS",
        }
    }
}

/// A node of the root namespace, no enclave, as its session sees itself: `zid` the session's
/// Zenoh id (as Zenoh prints it), `id` the node's id in the session.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NodeName {
    /// ROS domain.
    pub domain_id: u32,
    /// The session's Zenoh id.
    pub zid: String,
    /// The node's entity id in its session.
    pub id: u32,
    /// The node's name (no namespace: the root one).
    pub name: String,
}

impl NodeName {
    /// The node's token: `@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/%/%/<name>`.
    pub fn token(&self) -> String {
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{}/NN/{EMPTY}/{EMPTY}/{}",
            self.domain_id,
            self.zid,
            self.id,
            self.id,
            mangle(&self.name)
        )
    }

    /// An endpoint's token: `@ros2_lv/<domain>/<zid>/<nid>/<eid>/<MP|MS>/%/%/<node>/<topic
    /// with '/' as '%'>/<dds type>/<hash>/<qos>`.
    pub fn endpoint_token(
        &self,
        id: u32,
        kind: EndpointKind,
        topic: &str,
        type_name: &str,
        hash: &str,
        qos: &Qos,
    ) -> String {
        let topic = topic.strip_suffix('/').unwrap_or(topic);
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{id}/{}/{EMPTY}/{EMPTY}/{}/{}/{}/{hash}/{}",
            self.domain_id,
            self.zid,
            self.id,
            kind.as_str(),
            mangle(&self.name),
            mangle(topic),
            mangle(&dds_type_name(type_name)),
            qos.encode()
        )
    }

    /// The GID of endpoint `id` of this node: the first 16 bytes of the sha256 of the session,
    /// node and endpoint ids — unique per endpoint of a session, the same for its whole life.
    pub fn gid(&self, id: u32) -> [u8; 16] {
        let digest = Sha256::digest(format!("{}/{}/{id}", self.zid, self.id).as_bytes());
        let mut gid = [0; 16];
        gid.copy_from_slice(&digest[..16]);
        gid
    }
}

/// What the server needs from another session's endpoint token: its session, kind and topic.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RemoteEndpoint {
    /// The Zenoh id of the session that declared it.
    pub zid: String,
    /// Publisher or subscription.
    pub kind: EndpointKind,
    /// The topic, with its leading `/` (`/robot_1/cmd_vel`).
    pub topic: String,
    /// Its DDS type name (`geometry_msgs::msg::dds_::Twist_`).
    pub dds_type: String,
}

/// Parses an endpoint token of `domain_id` (`None` for a node's token, another domain or a key
/// that is not a token).
pub fn parse_endpoint_token(domain_id: u32, key: &str) -> Option<RemoteEndpoint> {
    let mut parts = key.split('/');
    if parts.next()? != ADMIN_SPACE || parts.next()?.parse::<u32>().ok()? != domain_id {
        return None;
    }
    let zid = parts.next()?.to_string();
    let _node_id = parts.next()?;
    let _id = parts.next()?;
    let kind = match parts.next()? {
        "MP" => EndpointKind::Publisher,
        "MS" => EndpointKind::Subscription,
        _ => return None,
    };
    let _enclave = parts.next()?;
    let _namespace = parts.next()?;
    let _node = parts.next()?;
    let topic = parts.next()?.replace(EMPTY, "/");
    let dds_type = parts.next()?.to_string();
    Some(RemoteEndpoint {
        zid,
        kind,
        topic,
        dds_type,
    })
}

/// The attachment rmw_zenoh puts on every sample: zenoh-ext's serialization of `(i64 sequence
/// number, i64 source timestamp in ns, [u8; 16] GID)` — two little-endian `i64`s, then the
/// array's length as a varint (one byte, 0x10) and its bytes: 33 bytes.
pub fn attachment(sequence_number: i64, source_timestamp_ns: i64, gid: &[u8; 16]) -> [u8; 33] {
    let mut out = [0; 33];
    out[..8].copy_from_slice(&sequence_number.to_le_bytes());
    out[8..16].copy_from_slice(&source_timestamp_ns.to_le_bytes());
    out[16] = 16;
    out[17..].copy_from_slice(gid);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dds_names_and_data_keys() {
        assert_eq!(
            dds_type_name("sensor_msgs/msg/LaserScan"),
            "sensor_msgs::msg::dds_::LaserScan_"
        );
        assert_eq!(
            data_key(
                3,
                "/robot_0/scan/",
                "sensor_msgs/msg/LaserScan",
                "RIHS01_ab"
            ),
            "3/robot_0/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_ab"
        );
    }

    #[test]
    fn qos_strings_leave_defaults_out() {
        assert_eq!(Qos::DEFAULT.encode(), "::,10:,:,:,,");
        assert_eq!(Qos::SENSOR_DATA.encode(), "2::,5:,:,:,,");
        assert_eq!(Qos::STATIC_TF.encode(), ":1:,1:,:,:,,");
        let wire_default = Qos {
            depth: DEFAULT_DEPTH,
            ..Qos::DEFAULT
        };
        assert_eq!(wire_default.encode(), "::,:,:,:,,");
    }

    #[test]
    fn a_token_parses_back_and_gids_differ_per_endpoint() {
        let node = NodeName {
            domain_id: 0,
            zid: "1234567890abcdef".into(),
            id: 0,
            name: "arena".into(),
        };
        let token = node.endpoint_token(
            4,
            EndpointKind::Subscription,
            "/robot_1/cmd_vel",
            "geometry_msgs/msg/Twist",
            "RIHS01_00",
            &Qos::DEFAULT,
        );
        assert_eq!(
            parse_endpoint_token(0, &token),
            Some(RemoteEndpoint {
                zid: "1234567890abcdef".into(),
                kind: EndpointKind::Subscription,
                topic: "/robot_1/cmd_vel".into(),
                dds_type: "geometry_msgs::msg::dds_::Twist_".into(),
            })
        );
        assert_eq!(parse_endpoint_token(1, &token), None);
        assert_eq!(parse_endpoint_token(0, &node.token()), None);
        assert_ne!(node.gid(1), node.gid(2));
        assert_eq!(node.gid(1), node.gid(1));
    }

    #[test]
    fn the_attachment_is_33_bytes_with_a_varint_length() {
        let a = attachment(7, -2, &[0xab; 16]);
        assert_eq!(a.len(), 33);
        assert_eq!(&a[..8], &7i64.to_le_bytes());
        assert_eq!(&a[8..16], &(-2i64).to_le_bytes());
        assert_eq!(a[16], 0x10);
        assert!(a[17..].iter().all(|&b| b == 0xab));
    }
}
