"""``run.mcap`` read back by two decoders that share no code with ours: the ``mcap`` package with
its ROS 2 support (``mcap-ros2-support``, which builds its decoders from the schema texts in the
file) and ``rosbags`` (a type store built from the same schema texts, ``deserialize_cdr``).

A real ``arena run`` (lockstep, 2 robots, random policy): every message decodes with both; the
counts per topic are ticks × robots; ``/tf`` equals the poses of ``ticks.csv``, ``cmd_vel`` its
command columns, ``/clock`` and every log time the tick's simulated time. A real ``arena serve``
killed by SIGKILL mid-run leaves a file whose complete chunks a streaming reader recovers: at least
every tick that ``ticks.csv`` holds after the kill, each with all its messages.
"""

from __future__ import annotations

import math
import subprocess
import time
from collections import defaultdict
from pathlib import Path

import pytest
from harness import binary, endpoint, free_port, read_csv, rust_agent, serve
from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

TICKS = 300
ROBOTS = 2
NS = 1_000_000_000
MAGIC = b"\x89MCAP0\r\n"


def robot_topics(k: int) -> list[str]:
    return [f"/robot_{k}/{t}" for t in ("scan", "odom", "poses", "cmd_vel")]


def yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, math.tau))


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("mcap")
    out = d / "run"
    result = subprocess.run(
        [binary("arena"), "run", "--ticks", str(TICKS), "--robots", str(ROBOTS), "--seed", "4",
         "--policy", "random", "--quiet", "--out", out],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return out


def test_run_mcap_decodes_with_mcap_ros2_and_matches_ticks_csv(run_dir: Path) -> None:
    rows = {(int(r["tick"]), int(r["robot"])): r for r in read_csv(run_dir / "ticks.csv")}
    assert len(rows) == TICKS * ROBOTS
    yaml = YAML(typ="safe")
    with open(run_dir / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None, "a finished file has a summary"
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {t for k in range(ROBOTS) for t in robot_topics(k)} | {
            "/tf", "/tf_static", "/clock"}
        [arena] = [m for m in reader.iter_metadata() if m.name == "arena"]
        assert float(arena.metadata["arena_side_m"]) == 2.5
        assert int(arena.metadata["robot_count"]) == ROBOTS
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert summary.schemas[channel.schema_id].encoding == "ros2msg"
            qos = yaml.load(channel.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable" and qos[0]["history"] == "keep_last"
            durability = "transient_local" if channel.topic == "/tf_static" else "volatile"
            assert qos[0]["durability"] == durability
        counts: dict[str, int] = defaultdict(int)
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            assert message.log_time == message.publish_time
            assert message.log_time % NS == 0
            tick = message.log_time // NS
            assert message.sequence == tick
            topic = channel.topic
            if topic == "/clock":
                assert decoded.clock.sec == tick and decoded.clock.nanosec == 0
            elif topic == "/tf_static":
                # once, at the first tick: each robot's scan and footprint frames on its base
                assert tick == 0
                assert [(t.header.frame_id, t.child_frame_id) for t in decoded.transforms] == [
                    (f"robot_{k}/base_link", f"robot_{k}/base_{child}")
                    for k in range(ROBOTS) for child in ("scan", "footprint")]
            elif topic == "/tf":
                assert len(decoded.transforms) == ROBOTS
                for k, t in enumerate(decoded.transforms):
                    row = rows[(tick, k)]
                    assert t.header.frame_id == "arena"
                    assert t.child_frame_id == f"robot_{k}/base_link"
                    assert (t.header.stamp.sec, t.header.stamp.nanosec) == (tick, 0)
                    assert t.transform.translation.x == float(row["x_m"])
                    assert t.transform.translation.y == float(row["y_m"])
                    assert angle_diff(yaw(t.transform.rotation), float(row["heading_rad"])) < 1e-12
            else:
                k = int(topic.split("/")[1].removeprefix("robot_"))
                assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (tick, 0)
                kind = topic.split("/")[2]
                if kind == "cmd_vel":
                    row = rows[(tick, k)]
                    assert decoded.twist.linear.x == float(row["cmd_linear_mps"])
                    assert decoded.twist.angular.z == float(row["cmd_angular_radps"])
                elif kind == "scan":
                    assert decoded.header.frame_id == f"robot_{k}/base_scan"
                    assert len(decoded.ranges) == 360
                    assert all(decoded.range_min <= r <= decoded.range_max for r in decoded.ranges)
                elif kind == "odom":
                    assert decoded.child_frame_id == f"robot_{k}/base_footprint"
                else:
                    assert len(decoded.poses) == ROBOTS
    # lockstep: every robot drove every tick with a command it sent
    assert dict(counts) == {t: TICKS for k in range(ROBOTS) for t in robot_topics(k)} | {
        "/tf": TICKS, "/tf_static": 1, "/clock": TICKS}
    assert summary.statistics.message_count == TICKS * (4 * ROBOTS + 2) + 1


def test_run_mcap_decodes_with_rosbags(run_dir: Path) -> None:
    """rosbags, from the schema texts alone (an empty type store), decodes every message; its
    values agree with the ``mcap`` package's on every field this test compares."""
    rows = {(int(r["tick"]), int(r["robot"])): r for r in read_csv(run_dir / "ticks.csv")}
    typestore = get_typestore(Stores.EMPTY)
    registered: set[int] = set()
    counts: dict[str, int] = defaultdict(int)
    with open(run_dir / "run.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, theirs in reader.iter_decoded_messages():
            if schema.id not in registered:
                typestore.register(get_types_from_msg(schema.data.decode(), schema.name))
                registered.add(schema.id)
            ours = typestore.deserialize_cdr(message.data, schema.name)
            counts[channel.topic] += 1
            tick = message.log_time // NS
            if channel.topic == "/tf_static":
                assert [t.child_frame_id for t in ours.transforms] == [
                    t.child_frame_id for t in theirs.transforms]
            elif channel.topic == "/tf":
                for k, t in enumerate(ours.transforms):
                    assert t.transform.translation.x == float(rows[(tick, k)]["x_m"])
                    assert t.transform.rotation.w == theirs.transforms[k].transform.rotation.w
            elif channel.topic == "/clock":
                assert ours.clock.sec == tick
            elif channel.topic.endswith("/scan"):
                assert ours.ranges.tolist() == list(theirs.ranges)
                assert ours.angle_increment == theirs.angle_increment
            elif channel.topic.endswith("/odom"):
                assert ours.pose.pose.position.x == theirs.pose.pose.position.x
                assert ours.twist.twist.angular.z == theirs.twist.twist.angular.z
            elif channel.topic.endswith("/poses"):
                assert [p.position.y for p in ours.poses] == [p.position.y for p in theirs.poses]
            else:
                k = int(channel.topic.split("/")[1].removeprefix("robot_"))
                assert ours.twist.angular.z == float(rows[(tick, k)]["cmd_angular_radps"])
    assert sum(counts.values()) == TICKS * (4 * ROBOTS + 2) + 1
    assert len(registered) == 6


def ticks_on_disk(path: Path) -> int:
    """Ticks whose every row is in ``ticks.csv`` (complete lines only)."""
    lines = path.read_bytes().split(b"\n")[1:-1]  # header; the last element is b"" or torn
    return len(lines) // ROBOTS


def test_killed_server_leaves_an_mcap_recoverable_to_its_last_chunk(tmp_path: Path, procs) -> None:
    ep = endpoint(free_port())
    out = tmp_path / "run"
    server = serve(ep, out, 1_000_000, 2, tmp_path / "serve.log")
    procs.append(server)
    for k in range(ROBOTS):
        procs.append(rust_agent(k, ep, tmp_path / f"agent{k}.log", "--policy", "straight"))
    deadline = time.monotonic() + 120
    ticks_csv = out / "ticks.csv"
    while not (ticks_csv.exists() and ticks_on_disk(ticks_csv) >= 3000):
        assert time.monotonic() < deadline, f"no 3000 ticks in 120 s:\n{server.log_text()}"
        assert server.popen.poll() is None, server.log_text()
        time.sleep(0.05)
    server.kill()  # SIGKILL, by its PID
    recorded = ticks_on_disk(ticks_csv)
    assert recorded >= 3000 and recorded % 1000 == 0, recorded
    data = (out / "run.mcap").read_bytes()
    assert not data.endswith(MAGIC), "a killed server cannot have finished the file"

    per_tick: dict[int, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    recovered = 0
    with open(out / "run.mcap", "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                assert decoded is not None
                per_tick[message.log_time // NS][channel.topic] += 1
                recovered += 1
        except (EndOfFile, RecordLengthLimitExceeded):
            # The chunk after the last complete one: cut short, or still with the placeholder
            # length (2⁶⁴ − 1) the mcap crate writes before it seeks back to fill it in.
            pass
    topics = {t for k in range(ROBOTS) for t in robot_topics(k)} | {"/tf", "/clock"}
    # every tick that ticks.csv holds is in run.mcap, complete: one message per topic
    for tick in range(recorded):
        expected = {t: 1 for t in topics} | ({"/tf_static": 1} if tick == 0 else {})
        assert per_tick[tick] == expected, (tick, dict(per_tick[tick]))
    assert recovered >= recorded * len(topics) + 1
