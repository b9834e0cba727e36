"""Episodes with ``RobotEnv`` against a live server (docs/design.md §4.9): ``reset(seed=s)``
respawns the arena and, with the same actions, gives the same episode observation for
observation; fixed-length episodes end with ``truncated=True`` on their final observation and
the next ``reset()`` returns the first of the next one; ``arena_agent.control.reset`` refuses a
bad request with a clear error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from arena_agent import control
from arena_agent._native import derive_seed
from arena_agent.env import RobotEnv
from arena_agent.transport import ConnectArgs, Role
from harness import endpoint, free_port, read_csv, rust_agent, serve

ACTIONS = [0, 1, 2, 2, 1, 0, 0, 1, 2, 1, 1, 0]


def _episode(env: RobotEnv, seed: int) -> tuple[list[np.ndarray], list[float], dict]:
    obs, info = env.reset(seed=seed)
    states, rewards = [obs], []
    for a in ACTIONS:
        obs, reward, terminated, truncated, step_info = env.step(a)
        assert not terminated and not truncated
        assert step_info["arena_episode"] == info["arena_episode"]
        states.append(obs)
        rewards.append(reward)
    return states, rewards, info


def test_reset_with_a_seed_replays_the_episode(procs, tmp_path: Path) -> None:
    ep = endpoint(free_port())
    procs.append(serve(ep, tmp_path / "run", 200, 3, tmp_path / "serve.log", "--no-mcap"))
    # The other robot drives straight: the same commands in every episode.
    procs.append(rust_agent(0, ep, tmp_path / "agent0.log", "--policy", "straight"))
    connect = ConnectArgs.loopback(Role.AGENT, ep)
    env = RobotEnv(robot=1, connect=connect, wait_server_secs=20)
    try:
        a_states, a_rewards, a_info = _episode(env, 11)
        b_states, b_rewards, b_info = _episode(env, 11)
        c_states, _, _ = _episode(env, 12)
        assert (a_info["arena_episode"], b_info["arena_episode"]) == (1, 2)
        assert a_info["arena_tick"] == 1
        assert b_info["arena_tick"] == a_info["arena_tick"] + len(ACTIONS) + 1
        for i, (a, b) in enumerate(zip(a_states, b_states, strict=True)):
            assert np.array_equal(a, b), f"observation {i} differs between two episodes of seed 11"
        assert a_rewards == b_rewards
        assert not np.array_equal(a_states[0], c_states[0]), "seed 12 spawns elsewhere"
        # Bad requests get a clear refusal; the run goes on.
        with pytest.raises(ValueError, match="seed"):
            control.reset(connect, seed=-1)
        with pytest.raises(control.ControlError, match="payload"):
            control._query("reset", b'{"seed": "x"}', connect, None, None, 10.0)
        assert control.info(connect)["episode"] == 3
        obs, *_ = env.step(0)
        assert obs in env.observation_space
    finally:
        env.close()
    procs[0].kill()


def test_fixed_length_episodes_truncate_on_their_final_observation(procs, tmp_path: Path) -> None:
    ep = endpoint(free_port())
    server = serve(ep, tmp_path / "run", 12, 4, tmp_path / "serve.log", "--no-mcap",
                   "--episode-ticks", "6")
    procs.append(server)
    procs.append(rust_agent(0, ep, tmp_path / "agent0.log", "--policy", "dqn", "--seed", "1"))
    env = RobotEnv(robot=1, connect=ConnectArgs.loopback(Role.AGENT, ep), wait_server_secs=20)
    try:
        for episode in (0, 1):
            obs, info = env.reset()
            assert (info["arena_episode"], info["arena_tick"]) == (episode, 6 * episode)
            assert not info["arena_observation"].truncated
            for step in range(5):
                obs, reward, terminated, truncated, info = env.step(step % 3)
                assert not terminated
                assert truncated == (step == 4), f"step {step}"
                assert info["arena_episode"] == episode
            assert info["arena_tick"] == 6 * episode + 5 and info["arena_observation"].truncated
            with pytest.raises(RuntimeError, match="call reset"):
                env.step(0)
        # The run ends with that episode: no next one begins.
        with pytest.raises(RuntimeError, match="finished"):
            env.reset()
    finally:
        env.close()
    assert server.wait(30) == 0, server.log_text()
    rows = read_csv(tmp_path / "run" / "episodes.csv")
    assert [(r["episode"], r["seed"], r["first_tick"], r["last_tick"], r["end"]) for r in rows] == [
        ("0", "4", "0", "5", "truncated"),
        ("1", str(derive_seed(4, "episode", 1)), "6", "11", "truncated"),
    ]
