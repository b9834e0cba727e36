"""The Python bindings' fuzzing campaign: every decoder a Python agent's network input reaches —
``Observation.decode`` (then every accessor, and the round trip through ``encode``),
``decode_to_json`` for each CDR type it knows, ``decode_telemetry``, and the status parser
``link.run_is_over`` — fed mutations of real messages (rosbags' golden fixtures) and random
bytes. Each input must decode or raise ``ValueError``; anything else (a Rust panic surfaces as
pyo3's ``PanicException``, a ``BaseException``) fails the campaign, as does resident memory
growing more than ``--max-rss-growth-mb`` over the campaign (the Rust allocations are invisible
to ``tracemalloc``; the process's peak RSS is not).

    .venv/bin/python agent-py/bench/fuzz_native.py [--inputs N] [--seed S]

``scripts/fuzz.sh`` runs it after the Rust campaign; ``tests/test_fuzz_native.py`` runs a short one.
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import struct
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from arena_agent._native import Observation, decode_telemetry, decode_to_json, encode_telemetry
from arena_agent.link import run_is_over

FIXTURES = Path(__file__).resolve().parents[2] / "protocol" / "tests" / "fixtures"

INTERESTING_U32 = [0, 1, 4, 255, 256, 360, 65535, 65536, 65537, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF]
INTERESTING_F64 = [float("nan"), float("inf"), float("-inf"), -0.0, 5e-324, 1.7976931348623157e308]
JSON_TOKENS = [b"{", b"}", b"[", b"]", b",", b":", b'"', b"null", b"1e999", b"-1", b'"tick":',
               b'"state":', b'"completed"', b'"reward":', b"[" * 200, b"\\ud800"]


def observation(data: bytes) -> bool:
    obs = Observation.decode(data)
    _ = (obs.tick, obs.stamp, obs.frame_id, obs.ranges, obs.range_limits, obs.odom_pose,
         obs.odom_twist, obs.poses)
    again = Observation.decode(obs.encode())
    assert again.encode() == obs.encode(), "a decoded observation round-trips"
    return True


def cdr_json(type_name: str) -> Callable[[bytes], bool]:
    def run(data: bytes) -> bool:
        json.loads(decode_to_json(type_name, data))
        return True
    return run


def telemetry(data: bytes) -> bool:
    json.loads(decode_telemetry(data))
    return True


def status(data: bytes) -> bool:
    return run_is_over(data) or True


def fixture(name: str) -> bytes:
    return (FIXTURES / name).read_bytes()


@dataclass
class Target:
    name: str
    run: Callable[[bytes], bool]
    seeds: list[bytes]


def targets() -> list[Target]:
    return [
        Target("observation", observation, [fixture("observation.cdr")]),
        Target("laser_scan", cdr_json("sensor_msgs/msg/LaserScan"),
               [fixture("laser_scan.cdr"), fixture("laser_scan_intensities.cdr")]),
        Target("odometry", cdr_json("nav_msgs/msg/Odometry"), [fixture("odometry.cdr")]),
        Target("pose_array", cdr_json("geometry_msgs/msg/PoseArray"), [fixture("pose_array.cdr")]),
        Target("twist_stamped", cdr_json("geometry_msgs/msg/TwistStamped"),
               [fixture("twist_stamped.cdr")]),
        Target("telemetry", telemetry, [
            encode_telemetry(tick=12, reward=-0.5, cr=0.25, action=2, q_values=[1.0, -2.0, 0.5]),
            b'{"tick":7}']),
        Target("status", status, [
            json.dumps({"tick": 10, "state": "running", "waiting_for": [1]}).encode(),
            b'{"state":"completed"}']),
    ]


def mutate(rng: random.Random, base: bytes, other: bytes) -> bytes:
    out = bytearray(base)
    for _ in range(rng.randint(1, 4)):
        kind = rng.randrange(9)
        if kind == 0 and out:
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
        elif kind == 1 and out:
            out[rng.randrange(len(out))] = rng.randrange(256)
        elif kind == 2 and len(out) >= 4:
            i = 4 * rng.randrange(len(out) // 4)
            out[i:i + 4] = struct.pack("<I", rng.choice(INTERESTING_U32))
        elif kind == 3 and len(out) >= 8:
            i = 8 * rng.randrange(len(out) // 8)
            out[i:i + 8] = struct.pack("<d", rng.choice(INTERESTING_F64))
        elif kind == 4 and out:
            del out[rng.randrange(len(out)):]
        elif kind == 5 and out:
            a = rng.randrange(len(out))
            del out[a:a + rng.randint(1, 16)]
        elif kind == 6:
            a = rng.randrange(len(out) + 1)
            out[a:a] = rng.randbytes(rng.randint(1, 16))
        elif kind == 7 and other:
            out = out[:rng.randrange(len(out) + 1)] + other[rng.randrange(len(other)):]
        elif kind == 8:
            a = rng.randrange(len(out) + 1)
            out[a:a] = rng.choice(JSON_TOKENS)
    return bytes(out[: 1 << 17])


@dataclass
class Report:
    name: str
    inputs: int = 0
    accepted: int = 0
    refused: int = 0
    failures: list[tuple[bytes, str]] = field(default_factory=list)


def fuzz(target: Target, inputs: int, seed: int) -> Report:
    rng = random.Random(f"{seed}/{target.name}")
    report = Report(target.name)
    for n in range(inputs):
        if n < len(target.seeds):
            data = target.seeds[n]
        elif rng.randrange(16) == 0:
            data = rng.randbytes(rng.randrange(1025))
        else:
            data = mutate(rng, rng.choice(target.seeds), rng.choice(target.seeds))
        report.inputs += 1
        try:
            target.run(data)
            report.accepted += 1
        except ValueError:
            report.refused += 1
        except BaseException as e:  # a Rust panic is pyo3's PanicException, a BaseException
            if isinstance(e, KeyboardInterrupt):
                raise
            if len(report.failures) < 16:
                report.failures.append((data, f"{type(e).__name__}: {e}"))
    return report


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def campaign(inputs: int, seed: int, max_rss_growth_mb: float, out=sys.stdout) -> bool:
    """Runs every target; prints one line each; whether all passed."""
    ok = True
    # Warm-up: the first decodes load what they need once (not growth).
    for target in targets():
        fuzz(target, 200, seed + 1)
    rss_before = peak_rss_mb()
    print(f"{'target':<15} {'inputs':>9} {'accepted':>9} {'refused':>9} {'failures':>8} {'secs':>6}",
          file=out)
    for target in targets():
        started = time.monotonic()
        report = fuzz(target, inputs, seed)
        print(f"{report.name:<15} {report.inputs:>9} {report.accepted:>9} {report.refused:>9} "
              f"{len(report.failures):>8} {time.monotonic() - started:>6.1f}", file=out)
        for data, message in report.failures[:3]:
            print(f"  {message}: {data[:64].hex()}…", file=out)
        ok = ok and not report.failures
    growth = peak_rss_mb() - rss_before
    print(f"peak RSS growth over the campaign: {growth:.1f} MB (bound {max_rss_growth_mb} MB)",
          file=out)
    return ok and growth <= max_rss_growth_mb


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--inputs", type=int, default=1_000_000, help="inputs per target")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-rss-growth-mb", type=float, default=64.0)
    args = parser.parse_args()
    print(f"fuzz_native: {args.inputs} inputs per target, seed {args.seed}")
    return 0 if campaign(args.inputs, args.seed, args.max_rss_growth_mb) else 1


if __name__ == "__main__":
    sys.exit(main())
