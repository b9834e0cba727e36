"""``batch_parallel_env``: PettingZoo's ``ParallelEnv`` over one arena of the batched in-process
mode — PettingZoo's own API and seed tests, copies, and the observations and rewards of the
vector env over the same arena (which ``test_batch.py`` checks bit for bit against a lockstep
``arena serve``)."""

from __future__ import annotations

import copy
import pickle
import warnings

import cloudpickle
import numpy as np
from arena_agent.batch import BatchRobotEnv
from arena_agent.pettingzoo import BATCH_INFO_KEYS, batch_parallel_env
from pettingzoo.test import parallel_api_test, parallel_seed_test


def test_passes_pettingzoos_parallel_api_and_seed_tests() -> None:
    env = batch_parallel_env(robots=3, seed=0, episode_ticks=40, turn_radps=0.5)
    assert env.render_mode is None and env.metadata["render_modes"] == []
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # PettingZoo reports API slips as warnings
        parallel_api_test(env, num_cycles=100)
    parallel_seed_test(lambda: batch_parallel_env(robots=2, seed=0, episode_ticks=30),
                       num_cycles=70)


def test_same_observations_and_rewards_as_the_vector_env_and_copies() -> None:
    env = batch_parallel_env(robots=2, seed=0, episode_ticks=5)
    vec = BatchRobotEnv(1, seed=7, episode_ticks=5)
    obs, infos = env.reset(seed=7)
    vobs, _ = vec.reset(seed=7)
    rng = np.random.default_rng(1)
    episodes = set()
    for step in range(12):
        assert all(obs[f"robot_{k}"].tobytes() == vobs[k].tobytes() for k in range(2)), step
        assert all(set(i) == set(BATCH_INFO_KEYS) for i in infos.values())
        episodes.add(infos["robot_0"]["arena_episode"])
        if not env.agents:
            # After a truncation: reset() is the vector env's autoreset step.
            obs, infos = env.reset()
            vobs, vrew, *_ = vec.step(np.ones(2, dtype=np.int64))
            assert infos["robot_1"]["arena_episode_tick"] == 0 and vrew.tolist() == [0.0, 0.0]
            continue
        actions = rng.integers(0, 3, size=2)
        obs, rewards, terms, truncs, infos = env.step({"robot_0": actions[0],
                                                       "robot_1": actions[1]})
        vobs, vrew, _, vtrunc, _ = vec.step(actions)
        assert [rewards["robot_0"], rewards["robot_1"]] == vrew.tolist()
        assert list(truncs.values()) == vtrunc.tolist() and not any(terms.values())
    assert episodes == {0, 1, 2}
    # A copy is a new arena from the constructor's arguments.
    for clone in (pickle.loads(pickle.dumps(env)), cloudpickle.loads(cloudpickle.dumps(env)),
                  copy.deepcopy(env)):
        a, _ = clone.reset(seed=3)
        b, _ = env.reset(seed=3)
        assert all(a[k].tobytes() == b[k].tobytes() for k in env.possible_agents)
        assert clone.possible_agents == env.possible_agents
