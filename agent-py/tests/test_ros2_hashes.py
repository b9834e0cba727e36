"""The RIHS01 type hashes of ``--ros2`` against rosbags' computation (REP 2011, its Jazzy type
store). ``ros2/tests/rihs01.json`` holds the hashes; the Rust crate checks that it computes the
same from Arena's own schema texts (``ros2/tests/rmw_zenoh.rs``), so a hash in a key expression
or liveliness token of the mirror is the one every rmw_zenoh node computes."""

from __future__ import annotations

import json

import pytest
from harness import ROOT
from rosbags.typesys import Stores, get_typestore

TABLE = {k: v for k, v in json.loads((ROOT / "ros2" / "tests" / "rihs01.json").read_text()).items()
         if not k.startswith("_")}


def test_the_table_covers_every_type_of_the_mirror() -> None:
    assert set(TABLE) == {
        "sensor_msgs/msg/LaserScan", "nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseArray",
        "tf2_msgs/msg/TFMessage", "rosgraph_msgs/msg/Clock", "geometry_msgs/msg/Twist",
        "geometry_msgs/msg/TwistStamped"}


@pytest.mark.parametrize("type_name", sorted(TABLE))
def test_rosbags_computes_the_same_hash(type_name: str) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    assert store.hash_rihs01(type_name) == TABLE[type_name]
