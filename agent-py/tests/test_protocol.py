"""The protocol through the binding against the external reference, ``rosbags`` (ROS 2 Jazzy
type store with our ``Observation.msg`` registered): bytes from the Rust encoder decode with
rosbags to the same values, and rosbags' bytes decode with ours to the same values."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import arena_agent as aa
import numpy as np
import pytest
from arena_agent import keys
from harness import ROOT
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

FIXTURES = ROOT / "protocol" / "tests" / "fixtures"
TYPES = {
    "twist_stamped": "geometry_msgs/msg/TwistStamped",
    "pose_array": "geometry_msgs/msg/PoseArray",
    "laser_scan": "sensor_msgs/msg/LaserScan",
    "laser_scan_intensities": "sensor_msgs/msg/LaserScan",
    "odometry": "nav_msgs/msg/Odometry",
    "observation": "arena_msgs/msg/Observation",
}


@pytest.fixture(scope="module")
def store():
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg(aa.OBSERVATION_MSG, "arena_msgs/msg/Observation"))
    return ts


def assert_same(ours, theirs, path: str = "msg") -> None:
    """Our JSON value equals rosbags' message, field by field. float32 fields (numpy arrays
    of float32, or floats that are exactly float32 in a float32 field) compare as float32:
    our JSON prints them in their shortest float32 form."""
    if dataclasses.is_dataclass(theirs):
        names = [f.name for f in dataclasses.fields(theirs) if f.name != "__msgtype__"]
        assert sorted(ours) == sorted(names), f"{path}: fields {sorted(ours)} vs {sorted(names)}"
        for name in names:
            assert_same(ours[name], getattr(theirs, name), f"{path}.{name}")
    elif isinstance(theirs, list):
        assert len(ours) == len(theirs), f"{path}: {len(ours)} vs {len(theirs)} items"
        for i, (o, t) in enumerate(zip(ours, theirs, strict=True)):
            assert_same(o, t, f"{path}[{i}]")
    elif isinstance(theirs, np.ndarray):
        got = np.asarray(ours, dtype=theirs.dtype)
        assert got.shape == theirs.shape, f"{path}: shape {got.shape} vs {theirs.shape}"
        assert np.array_equal(got, theirs), f"{path}: {got} vs {theirs}"
    elif isinstance(theirs, float):
        same = ours == theirs or (
            float(np.float32(theirs)) == theirs and np.float32(ours) == np.float32(theirs)
        )
        assert same, f"{path}: {ours!r} vs {theirs!r}"
    else:
        assert ours == theirs, f"{path}: {ours!r} vs {theirs!r}"


@pytest.mark.parametrize("name", sorted(TYPES))
def test_golden_fixtures_both_ways(store, name: str) -> None:
    doc = json.loads((FIXTURES / f"{name}.json").read_text())
    typename = TYPES[name]
    assert doc["type"] == typename
    rosbags_bytes = (FIXTURES / f"{name}.cdr").read_bytes()
    # The Rust encoder, from the values rosbags encoded, gives rosbags' bytes ...
    ours = aa.encode_from_json(typename, json.dumps(doc["value"]))
    assert ours == rosbags_bytes
    # ... which rosbags decodes to the values we decode from them.
    theirs = store.deserialize_cdr(ours, typename)
    assert_same(json.loads(aa.decode_to_json(typename, rosbags_bytes)), theirs)


def test_rosbags_messages_decode_with_ours(store) -> None:
    """Messages built and encoded by rosbags (values not in the fixtures) decode with ours."""
    t = store.types
    rng = np.random.default_rng(7)
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=41, nanosec=123_456_789), frame_id="robot_9"
    )
    poses = [
        t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=math.sin(h / 2), w=math.cos(h / 2)
            ),
        )
        for x, y, h in rng.uniform(-3, 3, size=(5, 3))
    ]
    twist = t["geometry_msgs/msg/Twist"](
        linear=t["geometry_msgs/msg/Vector3"](x=0.21, y=0.0, z=0.0),
        angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=-0.15),
    )
    scan = t["sensor_msgs/msg/LaserScan"](
        header=header, angle_min=0.0, angle_max=float(np.float32(2 * math.pi - math.pi / 180)),
        angle_increment=float(np.float32(math.pi / 180)), time_increment=0.0, scan_time=0.2,
        range_min=0.12, range_max=3.5,
        ranges=rng.uniform(0.12, 3.5, 360).astype(np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )
    odom = t["nav_msgs/msg/Odometry"](
        header=header, child_frame_id="robot_9/base_link",
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=poses[0], covariance=rng.random(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
    obs = t["arena_msgs/msg/Observation"](
        header=header, tick=41, episode=6, truncated=True, scan=scan, odom=odom,
        poses=t["geometry_msgs/msg/PoseArray"](header=header, poses=poses),
    )
    cases = [
        ("arena_msgs/msg/Observation", obs),
        ("geometry_msgs/msg/TwistStamped", t["geometry_msgs/msg/TwistStamped"](header, twist)),
    ]
    for typename, msg in cases:
        raw = bytes(store.serialize_cdr(msg, typename))
        assert_same(json.loads(aa.decode_to_json(typename, raw)), msg)
        assert aa.encode_from_json(typename, aa.decode_to_json(typename, raw)) == raw
    decoded = aa.Observation.decode(bytes(store.serialize_cdr(obs, "arena_msgs/msg/Observation")))
    assert decoded.tick == 41 and decoded.stamp == (41, 123_456_789)
    assert (decoded.episode, decoded.truncated) == (6, True)
    assert decoded.ranges.dtype == np.float32
    assert np.array_equal(decoded.ranges, scan.ranges)
    assert decoded.odom_twist == (0.21, -0.15)
    assert np.allclose(decoded.poses[:, :2], [[p.position.x, p.position.y] for p in poses])


def test_live_server_observations_decode_with_rosbags(store, live_run) -> None:
    """What a real `arena serve` published decodes with rosbags to what we decode."""
    for raw in live_run.observations[:3] + live_run.observations[-2:]:
        theirs = store.deserialize_cdr(raw, "arena_msgs/msg/Observation")
        obs = aa.Observation.decode(raw)
        assert_same(json.loads(obs.to_json()), theirs)
        assert obs.encode() == raw
        assert np.array_equal(obs.ranges, theirs.scan.ranges)
        assert obs.frame_id == "robot_1"


def test_cmd_vel_from_the_rust_encoder_decodes_with_rosbags(store) -> None:
    raw = aa.encode_cmd_vel((17, 250_000_000), "robot_2", 0.25, -0.15)
    msg = store.deserialize_cdr(raw, "geometry_msgs/msg/TwistStamped")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (17, 250_000_000)
    assert msg.header.frame_id == "robot_2"
    assert (msg.twist.linear.x, msg.twist.angular.z) == (0.25, -0.15)
    assert (msg.twist.linear.y, msg.twist.linear.z, msg.twist.angular.x) == (0.0, 0.0, 0.0)


def test_decoding_refuses_garbage() -> None:
    with pytest.raises(ValueError):
        aa.Observation.decode(b"\x00\x01\x00\x00garbage")
    with pytest.raises(ValueError):
        aa.decode_to_json("geometry_msgs/msg/TwistStamped", b"")
    with pytest.raises(ValueError, match="unknown type"):
        aa.decode_to_json("std_msgs/msg/String", b"")


def test_telemetry_is_the_rust_json() -> None:
    # The Rust unit test's case: absent fields are not sent.
    raw = aa.encode_telemetry(7, reward=-0.2, action=2, q_values=[0.1, 0.2, 0.3])
    assert raw == b'{"tick":7,"reward":-0.2,"action":2,"q_values":[0.1,0.2,0.3]}'
    assert json.loads(aa.decode_telemetry(raw)) == json.loads(raw)
    for bad in (b"{", b'{"tick":1,"nope":2}', b" " * (aa.MAX_TELEMETRY_BYTES + 1),
                b'{"tick":1,"reward":1e999}'):
        with pytest.raises(ValueError):
            aa.decode_telemetry(bad)


def test_keys_are_the_rust_keys() -> None:
    assert keys.obs("arena", 0) == "arena/robot_0/obs"
    assert keys.cmd_vel("arena", 12) == "arena/robot_12/cmd_vel"
    assert keys.telemetry("lab/a1", 3) == "lab/a1/robot_3/telemetry"
    assert keys.agent_token("arena", 7) == "arena/robot_7/agent"
    assert keys.server_token("arena") == "arena/server"
    assert keys.status("arena") == "arena/status"
    assert keys.truth("arena") == "arena/truth"
    assert keys.control("arena", "resume") == "arena/control/resume"
    assert keys.robot_of("arena", "arena/robot_12/obs") == 12
    assert keys.robot_of("arena", "arena/robot_01/obs") is None
    with pytest.raises(ValueError):
        keys.validate_prefix("a//b")
    assert aa.PROTOCOL_VERSION == 2


def test_the_stub_declares_every_native_name() -> None:
    import ast

    import arena_agent._native as native

    stub = ast.parse((Path(aa.__file__).parent / "_native.pyi").read_text())
    declared = set()
    for node in stub.body:
        if isinstance(node, ast.FunctionDef | ast.ClassDef):
            declared.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            declared.add(node.target.id)
    public = {n for n in dir(native) if not n.startswith("_")}
    assert public - declared == set(), "missing from _native.pyi"
    assert {n for n in declared if not n.startswith("_")} - public == set(), "not in _native"
    assert (Path(aa.__file__).parent / "py.typed").is_file()
