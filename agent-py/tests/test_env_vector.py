"""``RobotEnv`` in Gymnasium's vector environments, against real servers: ``AsyncVectorEnv`` with
one sub-environment per robot of one arena, ``SyncVectorEnv`` over two arenas (and refused, not
hung, over two robots of one); and ``info`` deep-copies and pickles."""

from __future__ import annotations

import copy
import json
import pickle
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from arena_agent import Observation
from arena_agent.env import RobotEnv
from arena_agent.transport import ConnectArgs, Role
from harness import endpoint, free_port, read_csv, rust_agent, serve

TICKS = 40


def robot_env(robot: int, ep: str) -> RobotEnv:
    return RobotEnv(robot=robot, connect=ConnectArgs.loopback(Role.AGENT, ep), wait_server_secs=20)


def run_to_the_end(envs: gym.vector.VectorEnv, seed: int | list[int]) -> dict:
    """Resets with ``seed`` (a new episode of each arena), then steps every sub-environment until
    all are truncated (the servers finished); returns the last info of a step that was not."""
    obs, info = envs.reset(seed=seed)
    assert obs.shape == (envs.num_envs, 11) and obs.dtype == np.float32
    last = info
    for i in range(TICKS + 5):
        actions = np.array([(i + k) % 3 for k in range(envs.num_envs)])
        obs, rewards, terminated, truncated, info = envs.step(actions)
        assert not terminated.any()
        if truncated.all():
            return last
        assert not truncated.any(), "the sub-environments' servers end together"
        assert obs in envs.observation_space
        assert set(rewards.tolist()) <= {-1.0, -0.2, 1.0}
        last = info
    raise AssertionError(f"not truncated after {TICKS + 5} steps")


def check_vector_info(info: dict, num_envs: int) -> None:
    """The merged info of a vector step: every sub-environment's values, observations that
    crossed (Async) or were copied into (Sync) object arrays, and the whole deep-copies and
    pickles."""
    assert info["_arena_tick"].all() and info["arena_tick"].shape == (num_envs,)
    assert all(isinstance(o, Observation) for o in info["arena_observation"])
    assert [o.tick for o in info["arena_observation"]] == info["arena_tick"].tolist()
    again = pickle.loads(pickle.dumps(info))
    assert list(again["arena_observation"]) == list(info["arena_observation"])
    copied = copy.deepcopy(info)
    assert copied["arena_observation"][0] == info["arena_observation"][0]
    assert copied["arena_observation"][0] is not info["arena_observation"][0]


def test_info_deep_copies_and_pickles(procs, tmp_path: Path) -> None:
    ep = endpoint(free_port())
    server = serve(ep, tmp_path / "run", TICKS, 3, tmp_path / "serve.log")
    procs += [server, rust_agent(0, ep, tmp_path / "agent0.log", "--policy", "random")]
    env = robot_env(1, ep)
    try:
        _, info = env.reset()
        *_, info = env.step(0)
        for other in (copy.deepcopy(info), pickle.loads(pickle.dumps(info))):
            assert other.keys() == info.keys()
            assert other["arena_observation"] == info["arena_observation"]
            assert other["arena_observation"].encode() == info["arena_observation"].encode()
            assert {k: v for k, v in other.items() if k != "arena_observation"} == {
                k: v for k, v in info.items() if k != "arena_observation"
            }
        assert info["arena_observation"].tick == info["arena_tick"]
        assert type(info["arena_tick"]) is int and type(info["arena_self_index"]) is int
        assert type(info["arena_identification"]) is str
        assert all(type(v) is float for v in info["arena_self_pose"])
        for i in range(TICKS + 5):  # on to the end of the run
            if env.step(i % 3)[3]:
                break
    finally:
        env.close()
    assert server.wait(30) == 0, server.log_text()


def test_async_vector_env_one_sub_environment_per_robot(procs, tmp_path: Path) -> None:
    ep = endpoint(free_port())
    server = serve(ep, tmp_path / "run", TICKS, 4, tmp_path / "serve.log", "--robots", 2)
    procs.append(server)
    # spawn: this process may hold Zenoh sessions (other tests), whose threads a fork loses.
    envs = gym.vector.AsyncVectorEnv(
        [lambda k=k: robot_env(k, ep) for k in range(2)], context="spawn"
    )
    try:
        # One arena: every robot asks for the same episode (an int seed would give sub-env i
        # the seed s + i, two requests for one tick that the server refuses as conflicting).
        check_vector_info(run_to_the_end(envs, [7, 7]), 2)
    finally:
        envs.close()
    assert server.wait(30) == 0, server.log_text()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["ticks_completed"] == TICKS
    rows = read_csv(tmp_path / "run" / "ticks.csv")
    assert {r["robot"] for r in rows} == {"0", "1"} and len(rows) == 2 * TICKS


def test_sync_vector_env_over_two_arenas(procs, tmp_path: Path) -> None:
    eps = [endpoint(free_port()) for _ in range(2)]
    servers = []
    for i, ep in enumerate(eps):
        servers.append(serve(ep, tmp_path / f"run{i}", TICKS, 5 + i, tmp_path / f"serve{i}.log"))
        procs += [servers[-1], rust_agent(0, ep, tmp_path / f"agent{i}.log", "--policy", "avoid")]
    envs = gym.vector.SyncVectorEnv([lambda ep=ep: robot_env(1, ep) for ep in eps])
    try:
        check_vector_info(run_to_the_end(envs, 0), 2)
    finally:
        envs.close()
    for i, server in enumerate(servers):
        assert server.wait(30) == 0, server.log_text()
        rows = read_csv(tmp_path / f"run{i}" / "ticks.csv")
        assert len([r for r in rows if r["robot"] == "1"]) == TICKS


def test_sync_vector_env_over_two_robots_of_one_arena_is_refused_not_hung(
    procs, tmp_path: Path
) -> None:
    """One thread cannot step two robots of one lockstep arena: the first robot's wait for the
    next tick needs the second's command, which only that (waiting) thread could send. The
    environment says so within seconds — from the server's status (it waits for robot 1) and
    where robot 1's environment was last called — instead of timing out after a minute."""
    ep = endpoint(free_port())
    procs.append(serve(ep, tmp_path / "run", TICKS, 3, tmp_path / "serve.log"))
    timeout_secs = 30.0

    def env(robot: int) -> RobotEnv:
        return RobotEnv(
            robot=robot,
            connect=ConnectArgs.loopback(Role.AGENT, ep),
            wait_server_secs=20,
            obs_timeout_secs=timeout_secs,
        )

    envs = gym.vector.SyncVectorEnv([lambda k=k: env(k) for k in range(2)])
    try:
        envs.reset()  # both get tick 0: nothing is awaited yet
        started = time.monotonic()
        with pytest.raises(RuntimeError, match="AsyncVectorEnv") as refused:
            envs.step(np.array([0, 1]))
        waited = time.monotonic() - started
    finally:
        envs.close()
    assert "robot(s) [1]" in str(refused.value), refused.value
    # Found by the check (after 2 s, at the first status naming robot 1), not the timeout.
    assert waited < timeout_secs / 2, waited
