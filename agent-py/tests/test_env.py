"""``RobotEnv`` against a live server: Gymnasium's ``check_env`` passes, and stepping on to the
end of the run is truncated when the server finishes, with every tick recorded by the server."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from arena_agent.env import RobotEnv
from arena_agent.transport import ConnectArgs, Role
from gymnasium.utils.env_checker import check_env
from harness import endpoint, free_port, read_csv, rust_agent, serve

TICKS = 80


def test_check_env_against_a_live_server(procs, tmp_path: Path) -> None:
    ep = endpoint(free_port())
    server = serve(ep, tmp_path / "run", TICKS, 3, tmp_path / "serve.log")
    procs.append(server)
    procs.append(rust_agent(0, ep, tmp_path / "agent0.log", "--policy", "random", "--seed", "4"))
    env = RobotEnv(robot=1, connect=ConnectArgs.loopback(Role.AGENT, ep), wait_server_secs=20)
    try:
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=0)
        assert obs.dtype == np.float32 and obs in env.observation_space
        tick, rewards, truncated = info["arena_tick"], [], False
        for i in range(TICKS + 5):
            obs, reward, terminated, truncated, info = env.step(i % 3)
            assert not terminated
            if truncated:
                break
            assert info["arena_tick"] == tick + 1 and obs in env.observation_space
            tick = info["arena_tick"]
            rewards.append(reward)
        assert truncated, "the episode ends when the server finishes"
        assert tick == TICKS - 1
        assert set(rewards) <= {-1.0, -0.2, 1.0}
    finally:
        env.close()
    assert server.wait(30) == 0, server.log_text()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["ticks_completed"] == TICKS
    rows = [r for r in read_csv(tmp_path / "run" / "ticks.csv") if r["robot"] == "1"]
    assert len(rows) == TICKS
