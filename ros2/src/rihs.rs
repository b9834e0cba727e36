//! RIHS01 type hashes (REP 2011): the sha256 of a type's canonical JSON type description,
//! computed from the `ros2msg` schema texts Arena already ships ([`arena_protocol::schema`]),
//! never typed in.
//!
//! The description is the one `rosidl_generator_type_description` hashes (and `rosbags`'
//! `hash_rihs01`): `{"type_description": <the type>, "referenced_type_descriptions": [<every
//! type it uses, transitively, sorted by name>]}`, each type `{"type_name": "pkg/msg/Type",
//! "fields": [{"name": …, "type": {"type_id": …, "capacity": …, "string_capacity": …,
//! "nested_type_name": …}}, …]}`, written as Python's `json.dumps` writes it (`", "` and `": "`
//! separators). Field type ids are those of `type_description_interfaces/msg/FieldType`; an
//! array adds 48, a bounded sequence 96, an unbounded sequence 144. Constants and default values
//! are not part of the hash (the schema texts carry none).
//!
//! `ros2/tests/rihs01.json` holds the hashes of every type the mirror uses; a unit test checks
//! this module against it and `agent-py/tests/test_ros2_hashes.py` checks rosbags against it.

use std::fmt::Write as _;

use sha2::{Digest, Sha256};

/// The separator line between two definitions in a `ros2msg` text.
const SEPARATOR: &str =
    "================================================================================\n";

/// `type_description_interfaces/msg/FieldType` ids of the primitive types.
fn primitive_id(name: &str) -> Option<u32> {
    Some(match name {
        "int8" => 2,
        "uint8" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "char" => 13,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        _ => return None,
    })
}

/// `FIELD_TYPE_NESTED_TYPE`.
const NESTED_TYPE_ID: u32 = 1;
/// `FIELD_TYPE_BOUNDED_STRING`.
const BOUNDED_STRING_ID: u32 = 21;

/// One field of a type description.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Field {
    name: String,
    type_id: u32,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

/// `pkg/Type` (a field's spelling) → `pkg/msg/Type`.
fn full_name(short: &str) -> Option<String> {
    let (pkg, ty) = short.split_once('/')?;
    Some(format!("{pkg}/msg/{ty}"))
}

/// Parses one field line (`type name`) of a definition.
fn parse_field(line: &str) -> Option<Field> {
    let mut words = line.split_whitespace();
    let ty = words.next()?;
    let name = words.next()?.to_string();
    // `T[]` (unbounded sequence), `T[<=N]` (bounded sequence), `T[N]` (array).
    let (base, increment, capacity) = match ty.split_once('[') {
        None => (ty, 0, 0),
        Some((base, rest)) => {
            let inner = rest.strip_suffix(']')?;
            if inner.is_empty() {
                (base, 144, 0)
            } else if let Some(bound) = inner.strip_prefix("<=") {
                (base, 96, bound.parse().ok()?)
            } else {
                (base, 48, inner.parse().ok()?)
            }
        }
    };
    let (type_id, string_capacity, nested_type_name) =
        if let Some(bound) = base.strip_prefix("string<=") {
            (BOUNDED_STRING_ID, bound.parse().ok()?, String::new())
        } else if let Some(id) = primitive_id(base) {
            (id, 0, String::new())
        } else {
            (NESTED_TYPE_ID, 0, full_name(base)?)
        };
    Some(Field {
        name,
        type_id: type_id + increment,
        capacity,
        string_capacity,
        nested_type_name,
    })
}

/// The type descriptions in a `ros2msg` text: the root's first, then each `MSG:` block's.
fn descriptions(type_name: &str, text: &str) -> Option<Vec<(String, Vec<Field>)>> {
    let mut out = Vec::new();
    for (i, block) in text.split(SEPARATOR).enumerate() {
        let (name, body) = if i == 0 {
            (type_name.to_string(), block)
        } else {
            let (first, body) = block.split_once('\n')?;
            (full_name(first.strip_prefix("MSG: ")?)?, body)
        };
        let fields = body
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .map(parse_field)
            .collect::<Option<Vec<_>>>()?;
        out.push((name, fields));
    }
    Some(out)
}

/// A JSON string as Python's `json.dumps` writes it (names here are ASCII identifiers and
/// slashes; anything else is escaped the same way).
fn json_string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (' '..='~').contains(&c) => out.push(c),
            c => {
                let mut buf = [0u16; 2];
                for unit in c.encode_utf16(&mut buf) {
                    let _ = write!(out, "\\u{unit:04x}");
                }
            }
        }
    }
    out.push('"');
}

fn write_type(out: &mut String, name: &str, fields: &[Field]) {
    out.push_str("{\"type_name\": ");
    json_string(out, name);
    out.push_str(", \"fields\": [");
    let placeholder = [Field {
        name: "structure_needs_at_least_one_member".into(),
        type_id: 3,
        capacity: 0,
        string_capacity: 0,
        nested_type_name: String::new(),
    }];
    let fields = if fields.is_empty() {
        &placeholder[..]
    } else {
        fields
    };
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str("{\"name\": ");
        json_string(out, &f.name);
        let _ = write!(
            out,
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \
             \"nested_type_name\": ",
            f.type_id, f.capacity, f.string_capacity
        );
        json_string(out, &f.nested_type_name);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// The canonical JSON type description of `type_name` (`pkg/msg/Type`), the text RIHS01
/// hashes. `None` for a type [`arena_protocol::schema`] does not define.
pub fn type_description_json(type_name: &str) -> Option<String> {
    let text = arena_protocol::schema::ros2msg(type_name)?;
    let mut types = descriptions(type_name, &text)?;
    let (root, root_fields) = types.remove(0);
    types.sort_by(|a, b| a.0.cmp(&b.0));
    let mut out = String::from("{\"type_description\": ");
    write_type(&mut out, &root, &root_fields);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, (name, fields)) in types.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        write_type(&mut out, name, fields);
    }
    out.push_str("]}");
    Some(out)
}

/// The RIHS01 hash of `type_name`, as rmw_zenoh writes it in keys and tokens:
/// `RIHS01_<64 lower-case hex digits>`. `None` for a type Arena does not define.
pub fn rihs01(type_name: &str) -> Option<String> {
    let json = type_description_json(type_name)?;
    let digest = Sha256::digest(json.as_bytes());
    let mut out = String::from("RIHS01_");
    for byte in digest {
        let _ = write!(out, "{byte:02x}");
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_lines_give_rep_2011_type_ids() {
        let f = parse_field("float32[] ranges").unwrap();
        assert_eq!((f.type_id, f.capacity), (10 + 144, 0));
        let f = parse_field("float64[36] covariance").unwrap();
        assert_eq!((f.type_id, f.capacity), (11 + 48, 36));
        let f = parse_field("geometry_msgs/Pose[] poses").unwrap();
        assert_eq!(
            (f.type_id, f.nested_type_name.as_str()),
            (1 + 144, "geometry_msgs/msg/Pose")
        );
        let f = parse_field("string<=8 name").unwrap();
        assert_eq!((f.type_id, f.string_capacity), (21, 8));
        let f = parse_field("int32[<=4] values").unwrap();
        assert_eq!((f.type_id, f.capacity), (6 + 96, 4));
        assert_eq!(parse_field("float32[ bad"), None);
    }

    #[test]
    fn the_description_is_written_as_python_json_dumps_writes_it() {
        let json = type_description_json("rosgraph_msgs/msg/Clock").unwrap();
        assert_eq!(
            json,
            "{\"type_description\": {\"type_name\": \"rosgraph_msgs/msg/Clock\", \"fields\": \
             [{\"name\": \"clock\", \"type\": {\"type_id\": 1, \"capacity\": 0, \
             \"string_capacity\": 0, \"nested_type_name\": \"builtin_interfaces/msg/Time\"}}]}, \
             \"referenced_type_descriptions\": [{\"type_name\": \"builtin_interfaces/msg/Time\", \
             \"fields\": [{\"name\": \"sec\", \"type\": {\"type_id\": 6, \"capacity\": 0, \
             \"string_capacity\": 0, \"nested_type_name\": \"\"}}, {\"name\": \"nanosec\", \
             \"type\": {\"type_id\": 7, \"capacity\": 0, \"string_capacity\": 0, \
             \"nested_type_name\": \"\"}}]}]}"
        );
        assert_eq!(rihs01("arena_msgs/msg/Observation"), None);
    }
}
