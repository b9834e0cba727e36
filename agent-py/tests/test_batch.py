"""``BatchRobotEnv`` (the batched in-process mode) against a real lockstep ``arena serve``: a
``RobotEnv`` on robot 0 and a Rust ``straight`` agent on robot 1, episodes of 10 ticks, scripted
actions at turns of ±0.15 and ±0.5 rad/s (``turn_radps`` of both); the batch, given the same seed
and actions, returns the same states and rewards bit for bit, and respawns at the same ticks.
Then the vector env's own contract: shapes, next-step autoreset, seeds per arena, continuous
actions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from arena_agent.batch import BatchRobotEnv
from arena_agent.env import RobotEnv
from arena_agent.transport import ConnectArgs, Role
from gymnasium.utils.env_checker import data_equivalence
from harness import endpoint, free_port, rust_agent, serve

SEED = 11
EPISODE_TICKS = 10
TICKS = 31


def action_of(tick: int) -> int:
    return (tick * 7 + tick // 4) % 3


@pytest.mark.parametrize("turn_radps", [0.15, 0.5])
def test_the_batch_gives_what_robot_env_gives_against_a_lockstep_server(
        procs, tmp_path: Path, turn_radps: float) -> None:
    ep = endpoint(free_port())
    procs.append(serve(ep, tmp_path / "run", TICKS, SEED, tmp_path / "server.log",
                       "--episode-ticks", EPISODE_TICKS, "--no-mcap"))
    procs.append(rust_agent(1, ep, tmp_path / "agent1.log", "--policy", "straight",
                            "--speed-mps", 0.25))
    env = RobotEnv(robot=0, connect=ConnectArgs.loopback(Role.AGENT, ep), wait_server_secs=20,
                   linear_mps=0.25, turn_radps=turn_radps)
    batch = BatchRobotEnv(1, seed=SEED, episode_ticks=EPISODE_TICKS, linear_mps=0.25,
                          turn_radps=turn_radps)
    try:
        state, info = env.reset()
        bstate, binfo = batch.reset()
        assert info["arena_tick"] == 0 and binfo["arena_tick"].tolist() == [0, 0]
        compared = 0
        for tick in range(TICKS - 1):
            assert state.tobytes() == bstate[0].tobytes(), f"tick {tick}: states differ"
            actions = np.array([action_of(tick), 1])
            bstate, breward, bterm, btrunc, binfo = batch.step(actions)
            assert not bterm.any()
            if (tick + 1) % EPISODE_TICKS == 0:
                # The batch's next-step autoreset; RobotEnv's reset() after a truncation.
                state, info = env.reset()
                assert breward.tolist() == [0.0, 0.0] and not btrunc.any()
            else:
                state, reward, _, truncated, info = env.step(actions[0])
                assert np.float64(reward).tobytes() == breward[0].tobytes(), f"tick {tick}"
                assert truncated == bool(btrunc[0]) == ((tick + 2) % EPISODE_TICKS == 0)
            assert info["arena_tick"] == binfo["arena_tick"][0] == tick + 1
            assert info["arena_episode"] == binfo["arena_episode"][0]
            compared += 1
        assert state.tobytes() == bstate[0].tobytes()
        assert compared == TICKS - 1 and info["arena_episode"] == 3
        env.step(1)  # the server's last tick answered: it finishes
    finally:
        env.close()


def test_vector_env_contract() -> None:
    envs = BatchRobotEnv(3, seed=5, episode_ticks=4, threads=2)
    assert envs.num_envs == 6 and envs.metadata["autoreset_mode"].value == "NextStep"
    obs, info = envs.reset(seed=[5, 6, 7])
    assert obs.shape == (6, 11) and obs.dtype == np.float32 and obs in envs.observation_space
    alone = BatchRobotEnv(1, seed=6, episode_ticks=4)
    aobs, _ = alone.reset()
    assert aobs.tobytes() == obs[2:4].tobytes(), "arena 1 is the arena of seed 6"
    rng = np.random.default_rng(0)
    truncs = []
    for _ in range(9):
        actions = rng.integers(0, 3, size=6)
        obs, rewards, terminated, truncated, info = envs.step(actions)
        aobs, arew, _, _, _ = alone.step(actions[2:4])
        assert aobs.tobytes() == obs[2:4].tobytes() and arew.tobytes() == rewards[2:4].tobytes()
        assert rewards.dtype == np.float64 and not terminated.any()
        truncs.append(bool(truncated[0]))
    # Ticks 3 and 7 are the final ones of their episodes; the steps after them respawn.
    assert truncs == [False, False, True, False, False, False, True, False, False]
    assert info["arena_episode"].tolist() == [2] * 6
    # Same seeds, same actions: the same arrays.
    again = BatchRobotEnv(3, seed=5, episode_ticks=4, threads=1)
    first = [envs.reset(seed=9)[0], *envs.step(np.ones(6, dtype=np.int64))[:4]]
    second = [again.reset(seed=9)[0], *again.step(np.ones(6, dtype=np.int64))[:4]]
    assert data_equivalence(first, second, exact=True)
    cont = BatchRobotEnv(1, action_type="continuous", episode_ticks=0)
    cont.reset(seed=1)
    obs, *_ = cont.step(np.array([[0.2, 0.3], [0.0, -0.3]]))
    assert obs.shape == (2, 11)
    with pytest.raises(ValueError, match="off the limits"):
        cont.step(np.array([[1.0, 0.0], [0.0, 0.0]]))


def test_reset_without_a_seed_continues_the_seeded_stream() -> None:
    def first_obs(env: BatchRobotEnv, **kwargs: object) -> bytes:
        return env.reset(**kwargs)[0].tobytes()

    env = BatchRobotEnv(2, seed=3, episode_ticks=0)
    built = BatchRobotEnv(2, seed=3, episode_ticks=0)
    # The first reset() is the constructor's seed: reset(seed=3).
    assert first_obs(env) == first_obs(built, seed=3)
    # Later ones draw new arenas (never the constructor's again), each reset another world…
    later = [first_obs(env) for _ in range(3)]
    assert len({first_obs(built, seed=3), *later}) == 4
    # …from a stream the seed determines: after reset(seed=s), the same resets follow.
    a, b = BatchRobotEnv(2, seed=0, episode_ticks=0), BatchRobotEnv(2, seed=1, episode_ticks=0)
    assert first_obs(a, seed=8) == first_obs(b, seed=8)
    assert [first_obs(a) for _ in range(2)] == [first_obs(b) for _ in range(2)]
    assert first_obs(a, seed=9) != first_obs(b, seed=8)
