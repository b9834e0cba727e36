"""The examples of ``agent-py/examples/`` run, briefly, as a user would run them."""

from __future__ import annotations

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
