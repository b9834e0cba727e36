"""The PettingZoo ``ParallelEnv`` (``arena_agent.pettingzoo``) against real ``arena serve``
processes: PettingZoo's own API and seeding tests, one Zenoh session per robot, attaching to a
running arena, and a clean close."""

from __future__ import annotations

import os
import warnings

import numpy as np
from arena_agent import control
from arena_agent.pettingzoo import INFO_KEYS, parallel_env
from arena_agent.serve import LocalServer
from pettingzoo.test import parallel_api_test, parallel_seed_test


def test_passes_pettingzoos_parallel_api_test() -> None:
    env = parallel_env(robots=2, seed=0, episode_ticks=40)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # PettingZoo reports API slips as warnings
            parallel_api_test(env, num_cycles=100)
    finally:
        env.close()


def test_passes_pettingzoos_parallel_seed_test() -> None:
    # Two arenas, each reset with seed 42 and given the same actions: the same observations,
    # rewards, truncations and infos, step for step.
    parallel_seed_test(lambda: parallel_env(robots=2, seed=0, episode_ticks=60), num_cycles=50)


def test_each_robot_has_its_own_session_and_observation() -> None:
    env = parallel_env(robots=3, seed=5)
    try:
        observations, infos = env.reset(seed=9)
        sessions = {str(e._link.session.zid()) for e in env._envs.values()}  # noqa: SLF001
        assert len(sessions) == 3, "one Zenoh session per robot"
        # Each robot found itself in the anonymous pose list, at different places of the arena.
        assert len({tuple(np.round(o[4:6], 6)) for o in observations.values()}) == 3
        for _ in range(5):
            observations, rewards, _, truncations, infos = env.step(
                {a: env.action_space(a).sample() for a in env.agents})
        assert set(observations) == {"robot_0", "robot_1", "robot_2"}
        assert all(info["arena_episode"] == 1 and info["arena_episode_tick"] == 5
                   for info in infos.values())
        assert all(set(info) == set(INFO_KEYS) for info in infos.values())
        assert not any(truncations.values()), "no episode length: the paper's continuing run"
    finally:
        env.close()


def test_attaches_to_a_running_arena_and_leaves_it_running() -> None:
    with LocalServer(robots=2, seed=3) as server:
        env = parallel_env(connect=server.connect)
        assert env.possible_agents == ["robot_0", "robot_1"]
        env.reset()
        env.step({a: 0 for a in env.agents})
        env.close()
        env.close()  # idempotent
        assert server.process is not None and server.process.poll() is None
        assert control.info(server.connect)["tick"] >= 1


def test_close_stops_the_server_it_started() -> None:
    env = parallel_env(robots=2, seed=1)
    assert env._server is not None  # noqa: SLF001
    pid = env._server.process.pid  # noqa: SLF001
    env.reset()
    env.close()
    try:
        os.kill(pid, 0)
        alive = True
    except ProcessLookupError:
        alive = False
    assert not alive, "the server this environment started was stopped"
