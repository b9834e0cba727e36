"""Arena's environments under the RL libraries' conventions (issue 29), against real ``arena
serve`` and ``arena-agent`` processes: stable-baselines3's PPO and A2C over a ``SubprocVecEnv``
of two arenas and DQN on one, Gymnasium's ``RecordEpisodeStatistics`` + ``TimeLimit``, SuperSuit's
PettingZoo-to-SB3 recipe with PPO on ``parallel_env``; info keys that collide with none the
libraries reserve; the Gym/PettingZoo attributes; pickled copies (new, unattached environments;
for ``parallel_env``, a new arena)."""

from __future__ import annotations

import copy
import functools
import gc
import os
import pickle
import warnings
import weakref
from pathlib import Path

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
import torch
from arena_agent import pettingzoo as arena_pz
from arena_agent.env import INFO_KEYS, RobotEnv
from arena_agent.pettingzoo import parallel_env
from arena_agent.serve import LocalServer
from arena_agent.transport import ConnectArgs
from harness import read_csv

#: Keys that Gymnasium (RecordEpisodeStatistics, vector autoreset), SB3 (Monitor, VecEnv) and
#: CleanRL read or write in an ``info``; and the ``_<key>`` masks of Gymnasium's vector envs.
RESERVED = {"episode", "final_obs", "final_info", "final_observation", "terminal_observation",
            "TimeLimit.truncated", "is_success", "r", "l", "t"}

EPISODE_TICKS = 50  # 50 observations, 49 steps between them: SB3's episode length


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def monitored_robot_env(connect: ConnectArgs) -> gym.Env:
    """Robot 0 of the arena at ``connect``, wrapped in SB3's ``Monitor`` (as ``make_vec_env``
    does): a factory SB3's ``SubprocVecEnv`` sends to its worker (it pickles the factory)."""
    from stable_baselines3.common.monitor import Monitor

    return Monitor(RobotEnv(robot=0, connect=connect, wait_server_secs=20))


def arenas(tmp_path: Path, seeds: tuple[int, ...]) -> list[LocalServer]:
    """A lockstep arena of two robots per seed, fixed-length episodes, robot 1 driven by a Rust
    agent (random policy), records in ``tmp_path/run<seed>``."""
    return [LocalServer(robots=2, seed=s, episode_ticks=EPISODE_TICKS, out_dir=tmp_path / f"run{s}",
                        agents={1: "random"}) for s in seeds]


def stop_cleanly(servers: list[LocalServer]) -> None:
    """Stops the servers (SIGINT, as Ctrl-C) and checks that they and their Rust agents exit
    with 0."""
    procs = [(s.process, list(s.agents)) for s in servers]
    for s in servers:
        s.stop()
    for server, agents in procs:
        assert server is not None and server.returncode == 0, server.returncode
        assert [a.returncode for a in agents] == [0] * len(agents)


def parameters(model) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def changed(before: list[torch.Tensor], model) -> bool:
    return any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))


def check_sb3_episodes(model, expected: int) -> None:
    """SB3's episode statistics (from ``Monitor``/``VecMonitor`` through ``info["episode"]``):
    ``expected`` episodes, each the arena's fixed length."""
    episodes = list(model.ep_info_buffer)
    assert len(episodes) == expected, episodes
    for e in episodes:
        assert set(e) == {"r", "l", "t"}, e
        assert e["l"] == EPISODE_TICKS - 1, e
        assert -1.0 * e["l"] <= e["r"] <= 1.0 * e["l"], e


def truncated_episodes(run: Path, robot_rows_at_least: int) -> int:
    """The fixed-length episodes the server recorded; checks that robot 0 answered at least
    ``robot_rows_at_least`` ticks."""
    ticks = [r for r in read_csv(run / "ticks.csv") if r["robot"] == "0"]
    assert len(ticks) >= robot_rows_at_least, len(ticks)
    return sum(r["end"] == "truncated" for r in read_csv(run / "episodes.csv"))


# ------------------------------------------------------------------------------- info keys


def test_info_keys_collide_with_none_the_libraries_reserve() -> None:
    for keys in (INFO_KEYS, arena_pz.INFO_KEYS):
        assert all(k.startswith("arena_") for k in keys), keys
        assert not set(keys) & RESERVED and len(set(keys)) == len(keys)


# ---------------------------------------------------------------------- stable-baselines3


@pytest.mark.timeout(240)
@pytest.mark.parametrize("algo", ["PPO", "A2C"])
def test_sb3_on_policy_over_subproc_vec_env_of_two_arenas(algo: str, tmp_path: Path) -> None:
    """The setting of issue 29: robot 0 of each of two arenas in SB3's ``SubprocVecEnv`` (one
    worker process each), a Rust agent on robot 1; ``log_interval=1`` dumps the logs after
    every rollout, where an int ``info["episode"]`` crashed (``object of type 'int' has no
    len()``)."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.vec_env import SubprocVecEnv

    servers = arenas(tmp_path, (1, 2))
    try:
        venv = SubprocVecEnv([functools.partial(monitored_robot_env, s.connect) for s in servers])
        try:
            assert venv.render_mode is None
            # Rollouts of 64 (PPO) or 16 (A2C) steps of both environments.
            kwargs = {"n_steps": 64, "batch_size": 64, "n_epochs": 2} if algo == "PPO" else {
                "n_steps": 16}
            model = getattr(sb3, algo)("MlpPolicy", venv, seed=0, device="cpu", **kwargs)
            before = parameters(model)
            total = 512  # 4 rollouts of PPO, 16 of A2C
            model.learn(total_timesteps=total, log_interval=1)
            assert model.num_timesteps == total
            assert changed(before, model), "the policy was trained"
            # 256 steps per arena: five episodes of 49 steps each.
            check_sb3_episodes(model, 2 * ((total // 2) // (EPISODE_TICKS - 1)))
        finally:
            venv.close()
        assert [p.exitcode for p in venv.processes] == [0, 0], "the workers exited cleanly"
    finally:
        stop_cleanly(servers)
    for s in (1, 2):
        assert truncated_episodes(tmp_path / f"run{s}", total // 2) >= 5


@pytest.mark.timeout(180)
def test_sb3_dqn_on_one_arena(tmp_path: Path) -> None:
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.monitor import Monitor

    servers = arenas(tmp_path, (3,))
    try:
        robot = RobotEnv(robot=0, connect=servers[0].connect, wait_server_secs=20)
        env = Monitor(robot)
        try:
            check_env(robot)  # SB3's own checks (warnings are errors here)
            total = 600
            model = DQN("MlpPolicy", env, learning_starts=100, train_freq=4, buffer_size=5_000,
                        target_update_interval=100, batch_size=32, seed=0, device="cpu")
            before = parameters(model)
            model.learn(total_timesteps=total, log_interval=1)
            assert model.num_timesteps == total
            assert model.replay_buffer.size() == total
            assert model._n_updates == (total - 100) // 4  # noqa: SLF001
            assert changed(before, model), "the Q-network was trained"
            check_sb3_episodes(model, total // (EPISODE_TICKS - 1))
        finally:
            env.close()
    finally:
        stop_cleanly(servers)
    # check_env's resets began new episodes too; then twelve of the 49 steps each.
    assert truncated_episodes(tmp_path / "run3", total) >= total // EPISODE_TICKS


# -------------------------------------------------------------------------------- Gymnasium


@pytest.mark.timeout(120)
def test_record_episode_statistics_and_time_limit(tmp_path: Path) -> None:
    """``info["episode"]`` is the wrapper's ``{"r", "l", "t"}``; Arena's own keys are beside it.
    Episodes of 25 ticks (24 steps) under a 10-step ``TimeLimit``: the limit ends the first two
    pieces of each arena episode, after which ``reset()`` continues it (the same tick: one
    robot cannot end the arena's episode), and the arena ends the third, 4 steps long."""
    from gymnasium.wrappers import RecordEpisodeStatistics, TimeLimit

    with LocalServer(robots=2, seed=4, episode_ticks=25, out_dir=tmp_path / "run",
                     agents={1: "avoid"}) as server:
        env = RecordEpisodeStatistics(
            TimeLimit(RobotEnv(robot=0, connect=server.connect, wait_server_secs=20),
                      max_episode_steps=10))
        try:
            env.action_space.seed(0)
            _, info = env.reset(seed=7)
            assert set(info) == set(INFO_KEYS)
            ends, steps, ret = [], 0, 0.0
            for _ in range(70):
                _, reward, terminated, truncated, info = env.step(env.action_space.sample())
                steps, ret = steps + 1, ret + reward
                assert not terminated
                if not truncated:
                    assert set(info) == set(INFO_KEYS)
                    continue
                assert set(info) == {*INFO_KEYS, "episode"}
                stats = info["episode"]
                assert set(stats) == {"r", "l", "t"} and stats["t"] >= 0
                assert stats["l"] == steps and stats["r"] == pytest.approx(ret)
                ends.append((steps, info["arena_episode"], info["arena_observation"].truncated))
                steps, ret = 0, 0.0
                tick = info["arena_tick"]
                _, info = env.reset()
                # After the time limit the same tick again; after the arena's end, the next
                # episode's first.
                assert info["arena_tick"] == (tick + 1 if ends[-1][2] else tick)
        finally:
            env.close()
    assert ends == [(10, 1, False), (10, 1, False), (4, 1, True),
                    (10, 2, False), (10, 2, False), (4, 2, True),
                    (10, 3, False), (10, 3, False)]


# ------------------------------------------------------------------------- PettingZoo, SuperSuit


@pytest.mark.timeout(240)
def test_supersuit_pettingzoo_to_sb3_recipe_with_ppo(tmp_path: Path) -> None:
    """PettingZoo's recipe for one SB3 policy shared by every agent: SuperSuit's
    ``pettingzoo_env_to_vec_env_v1`` then ``concat_vec_envs_v1(..., base_class=
    "stable_baselines3")``, which copies the environment by pickling it: each copy is a new
    arena (its own ``arena serve``), the original one stays until closed or collected."""
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor

    env = parallel_env(robots=2, seed=0, episode_ticks=EPISODE_TICKS, out_dir=tmp_path / "run")
    assert env.render_mode is None and env.metadata["name"] == "arena_v0"
    original = env._server  # noqa: SLF001
    assert original is not None
    venv = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=1,
                                 base_class="stable_baselines3")
    copies = [v.par_env for v in venv.venv.vec_envs]
    servers = [c._server for c in copies]  # noqa: SLF001
    pids = [s.process.pid for s in servers]
    try:
        assert len({original.connect.connect[0], *(s.connect.connect[0] for s in servers)}) == 3
        assert [s.out_dir for s in servers] == [tmp_path / "run-copy1", tmp_path / "run-copy2"]
        # The original, no longer used, is stopped when collected (nothing keeps it alive).
        original_pid, ref = original.process.pid, weakref.ref(env)
        del env, original
        gc.collect()
        assert ref() is None and not alive(original_pid)
        with warnings.catch_warnings():
            # SuperSuit's ConcatVecEnv has no get_attr(), so SB3's VecEnvWrapper cannot read
            # render_mode from it and warns; the environments do have it (None, above).
            warnings.filterwarnings("ignore", "The `render_mode` attribute is not defined")
            venv = VecMonitor(venv)
        assert venv.num_envs == 4 and venv.render_mode is None
        # SuperSuit's SB3 wrapper has no seed(): seed SB3's generators, not the model.
        set_random_seed(0)
        model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=2, device="cpu")
        before = parameters(model)
        total = 2 * 4 * 64  # two rollouts of 64 steps of the four agents (two per arena)
        model.learn(total_timesteps=total, log_interval=1)
        assert model.num_timesteps == total
        assert changed(before, model)
        # 128 steps per agent: two episodes of 49 steps each.
        check_sb3_episodes(model, 4 * ((total // 4) // (EPISODE_TICKS - 1)))
    finally:
        venv.close()
    assert not any(alive(p) for p in pids), "close() stopped the copies' servers"
    for s in (1, 2):
        assert truncated_episodes(tmp_path / f"run-copy{s}", total // 4) >= 2


# ----------------------------------------------------------------------------------- copies


@pytest.mark.timeout(120)
def test_pickled_copies_are_new_environments(tmp_path: Path) -> None:
    with LocalServer(robots=2, seed=5, agents={1: "straight"}) as server:
        env = RobotEnv(robot=0, connect=server.connect, wait_server_secs=20)
        assert env.render_mode is None and env.render() is None
        assert env.metadata == {"render_modes": []}
        try:
            _, info = env.reset()
            env.step(1)
            for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env),
                          cloudpickle.loads(cloudpickle.dumps(env))):
                assert isinstance(clone, RobotEnv) and clone is not env
                assert clone._link is None, "a copy is not attached"  # noqa: SLF001
                assert (clone.robot, clone.connect) == (0, server.connect)
                assert clone.observation_space == env.observation_space
                assert clone.action_space == env.action_space and clone.spec == env.spec
                assert clone.render_mode is None
            wrapped = pickle.loads(pickle.dumps(gym.wrappers.TimeLimit(env, 5)))
            assert wrapped.unwrapped._link is None  # noqa: SLF001
        finally:
            env.close()
        # The copy drives the same robot of the same arena once the original is closed.
        _, again = clone.reset()
        try:
            assert again["arena_episode"] == info["arena_episode"]
            assert again["arena_tick"] == info["arena_tick"] + 1
            _, _, _, _, stepped = clone.step(0)
            assert stepped["arena_tick"] == again["arena_tick"] + 1
        finally:
            clone.close()

    # A parallel_env that started its server: its copy is a new arena from the same arguments.
    env = parallel_env(robots=2, seed=3, episode_ticks=30, out_dir=tmp_path / "run")
    clone = pickle.loads(pickle.dumps(env))
    try:
        assert clone is not env and clone.possible_agents == env.possible_agents
        assert clone.render_mode is None and clone.metadata == env.metadata
        assert clone.observation_spaces.keys() == env.observation_spaces.keys()
        assert all(clone.observation_space(a) == env.observation_space(a)
                   and clone.action_space(a) is clone.action_spaces[a] for a in env.agents)
        assert clone.connect != env.connect
        assert clone._server.out_dir == tmp_path / "run-copy1"  # noqa: SLF001
        # Independent, same world: reset with one seed and given the same actions, the same
        # observations.
        rng = np.random.default_rng(0)
        a_obs, _ = env.reset(seed=11)
        b_obs, _ = clone.reset(seed=11)
        for _ in range(10):
            actions = {agent: int(rng.integers(3)) for agent in env.agents}
            a_obs, a_rew, _, _, a_info = env.step(actions)
            b_obs, b_rew, _, _, b_info = clone.step(actions)
            assert all(np.array_equal(a_obs[k], b_obs[k]) for k in a_obs)
            assert a_rew == b_rew and a_info == b_info
        assert all(set(i) == set(arena_pz.INFO_KEYS) for i in a_info.values())
        clone_pid = clone._server.process.pid  # noqa: SLF001
        clone.close()
        assert not alive(clone_pid)
        assert env._server is not None and env._server.process.poll() is None  # noqa: SLF001
    finally:
        clone.close()
        env.close()
    # Both wrote their records, each in its own directory.
    assert (tmp_path / "run" / "summary.json").exists()
    assert (tmp_path / "run-copy1" / "summary.json").exists()
