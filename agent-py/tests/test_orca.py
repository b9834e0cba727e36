"""The ORCA baseline in Python is the shared core's (``arena_core::orca`` through
``arena_agent._native``): the same decisions as the Rust agent's, on the scenario the Rust unit
test pins (``core/src/orca/tests.rs``, ``pinned_scenario_decisions``) and, as real processes, on
a recorded live observation stream (the hidden ``twin`` subcommands of both agents).
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest
from arena_agent._native import Observation, OrcaPolicy, expected_scan
from arena_agent.cli import make_policy, run_parser
from arena_agent.scripted import Orca
from arena_agent.twin import write_observations
from harness import PYTHON, binary, record_observations

TICKS = 300

# What core/src/orca/tests.rs pins for robot 0 of its scenario with turn 0.5 rad/s.
PINNED_ACTIONS = [2, 1, 2, 2, 2, 0, 0, 0]
PINNED_STEERING = {
    2: (-0.15219035725218016, 0.1983383350728088),
    6: (-0.08176758220713136, -0.23625000000000004),
}


def scenario_poses(t: int) -> list[tuple[float, float, float]]:
    """The Rust test's ``scenario_poses``, with the same float operations."""
    s = float(t)
    return [(0.5 + 0.25 * s, 1.25, 0.0), (2.0 - 0.25 * s, 1.3, math.pi),
            (1.25, 0.3 + 0.2 * s, math.pi / 2)]


def test_native_orca_decides_the_rust_pinned_scenario() -> None:
    policy = OrcaPolicy(turn_radps=0.5)
    decisions = []
    for t in range(8):
        truth = scenario_poses(t)
        scan = expected_scan(truth[0], truth[1:], 360)
        k = t % 3
        poses = truth[k:] + truth[:k]  # Rust's rotate_left(t % 3)
        decisions.append(policy.decide_inputs(t, 0, float(t), (0.25 * t, 0.0, 0.0), scan, poses))
    assert [d.action for d in decisions] == PINNED_ACTIONS
    assert [d.self_index for d in decisions] == [(3 - t % 3) % 3 for t in range(8)]
    for t, v in PINNED_STEERING.items():
        assert decisions[t].steering_velocity == v
    assert decisions[0].own_velocity == (0.0, 0.0)
    assert all(d.own_velocity == (0.25, 0.0) for d in decisions[1:])
    config = json.loads(policy.config_json())
    assert config["turn_radps"] == 0.5 and config["arena_side_m"] == 2.5


def test_orca_settings_are_checked_and_the_cli_builds_it() -> None:
    with pytest.raises(ValueError, match="time_horizon_s"):
        OrcaPolicy(time_horizon_s=0.0)
    a = run_parser("x").parse_args(["--robot", "0", "--policy", "orca", "--turn-radps", "0.5",
                                    "--speed-mps", "0.2"])
    policy = make_policy(a)
    assert isinstance(policy, Orca)
    orca = policy.hyperparameters()["orca"]
    assert (orca["linear_mps"], orca["turn_radps"]) == (0.2, 0.5)
    bad = run_parser("x").parse_args(["--robot", "0", "--policy", "orca", "--speed-mps", "-1"])
    with pytest.raises(SystemExit, match="linear_mps"):
        make_policy(bad)


@pytest.fixture(scope="module")
def stream(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """What robot 1 receives in a live lockstep run (real ``arena serve``, world seed 5)."""
    d = tmp_path_factory.mktemp("orca")
    path = d / "observations.bin"
    write_observations(path, record_observations(d, TICKS, seed=5))
    return path


def twin_lines(stream: Path, command: list[object], *flags: object) -> list[dict]:
    args = [*command, "--robot", "1", "--observations", stream, *flags]
    p = subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=300,
                       check=False)
    assert p.returncode == 0, f"{command}: {p.stderr}"
    return [json.loads(line) for line in p.stdout.splitlines()]


@pytest.mark.parametrize("turn", ["0.15", "0.5"])
def test_orca_twins_choose_identical_actions(stream: Path, turn: str) -> None:
    flags = ("--policy", "orca", "--turn-radps", turn)
    rust = twin_lines(stream, [binary("arena-agent"), "twin"], *flags)
    python = twin_lines(stream, [PYTHON, "-m", "arena_agent", "twin"], *flags)
    assert len(rust) == len(python) == TICKS
    for r, p in zip(rust, python, strict=True):
        assert (r["tick"], r["linear_mps"], r["angular_radps"], r["telemetry"]) == (
            p["tick"], p["linear_mps"], p["angular_radps"], p["telemetry"]), (r, p)
    actions = [r["telemetry"]["action"] for r in rust]
    assert len(set(actions)) == 3, "every action must occur for the comparison to mean much"
    assert all(r["telemetry"]["self_index"] is not None for r in rust)
    # The Python scripted policy decides the same as its native core, observation by observation.
    from arena_agent.twin import read_observations

    scripted, core = Orca(0.25, float(turn)), OrcaPolicy(linear_mps=0.25, turn_radps=float(turn))
    for raw, r in zip(read_observations(stream), rust, strict=True):
        obs = Observation.decode(raw)
        d = core.decide(obs)
        assert scripted.decide(obs).action.angular_radps == d.angular_radps == r["angular_radps"]
