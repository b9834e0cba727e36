"""The examples of ``agent-py/examples/`` run, briefly, as a user would run them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run(script: str, *args: str) -> str:
    result = subprocess.run([sys.executable, str(EXAMPLES / script), *args], capture_output=True,
                            text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


def test_cleanrl_style_dqn_on_robot_env() -> None:
    out = run("dqn_robot_env.py", "--total-timesteps", "400", "--episode-ticks", "150",
              "--learning-starts", "100")
    assert "episode 2 return" in out, out
    assert "done: 400 steps" in out, out


def test_pettingzoo_loop() -> None:
    out = run("pettingzoo_loop.py", "--robots", "2", "--episodes", "2", "--episode-ticks", "100")
    # An episode of 100 ticks has 100 observations: 99 steps between them.
    assert "episode 0 (seed 0): 99 steps" in out, out
    assert "episode 1 (seed 1): 99 steps" in out, out


def test_sb3_ppo_over_subproc_vec_env() -> None:
    out = run("sb3_ppo_robot_env.py", "--arenas", "2", "--total-timesteps", "256",
              "--n-steps", "64", "--episode-ticks", "50")
    # SB3 counts the steps of both arenas; Monitor's episodes are 49 steps (50 observations).
    assert "done: 256 steps" in out and "episodes of mean length 49" in out, out


def test_sb3_ppo_supersuit_pettingzoo_in_two_processes() -> None:
    # num_cpus 2: SuperSuit forks a worker per copy, which unpickles it (starts its arena).
    out = run("sb3_ppo_pettingzoo.py", "--robots", "2", "--copies", "2", "--num-cpus", "2",
              "--total-timesteps", "512", "--n-steps", "64", "--episode-ticks", "50")
    assert "done: 512 steps of 4 robots" in out and "episodes of mean length 49" in out, out


def test_ppo_trained_batched_then_driving_a_networked_robot(tmp_path: Path) -> None:
    out = run("ppo_batched.py", "--arenas", "2", "--total-timesteps", "2048", "--n-steps",
              "256", "--batch-size", "256", "--episode-ticks", "100", "--eval-ticks", "200",
              "--out", str(tmp_path))
    assert "done: 2048 steps" in out and "networked eval: 200 steps" in out, out
    record = json.loads((tmp_path / "curve.json").read_text())
    # One point per rollout of 2 arenas × 2 robots × 256 steps; the networked run took its
    # 200 steps on a real server, with the exported policy.
    assert [p["timesteps"] for p in record["curve"]] == [1024, 2048]
    assert record["eval_networked"]["steps"] == 200
    assert -1.0 <= record["eval_networked"]["mean_reward"] <= 1.0
    assert (tmp_path / "policy.zip").stat().st_size > 0
    assert len(json.loads((tmp_path / "obs_norm.json").read_text())["mean"]) == 11
    assert (tmp_path / "curve.svg").read_text().startswith("<svg")
