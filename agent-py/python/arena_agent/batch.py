"""``BatchRobotEnv``: the batched in-process mode as a Gymnasium 1.x ``VectorEnv``.

N arenas of R robots, stepped by Rust in one call (:class:`arena_agent._native.Batch`, the GIL
released, arenas spread over threads), without a server or a network. Each arena is what
``arena serve --seed S --episode-ticks E`` serves in lockstep — the same world construction,
lidar noise stream, reflex, respawns and episode seeds, through the server's own tick code
(the Rust crate ``arena-step``) — and each robot gets what :class:`arena_agent.env.RobotEnv`
gives: the DQN's 11-variable state (self-identification included) and the reward R of its
action from the next scan. ``tests/e2e/batch.rs`` and ``tests/test_batch.py`` check it bit for
bit against a real lockstep ``arena serve``.

Sub-environment ``i·R + r`` is robot ``r`` of arena ``i`` (``num_envs = N·R``): one policy for
all of them is a shared policy; slicing rows ``r::R`` gives a per-robot policy.

* ``reset(seed=s)``: arena ``i`` starts as ``arena serve --seed s+i`` (a list: one seed per
  arena), and the env's generator (``np_random``) is seeded from ``s``. The first ``reset()``
  without a seed is ``reset(seed=seed)`` with the constructor's ``seed``; every later one
  continues the seeded stream, as Gymnasium expects: every arena starts again from a new seed
  drawn from ``np_random``, so successive resets give new worlds — the same ones for the same
  seeds and calls — and never restart the constructor's.
* ``step(actions)``: ``actions`` ``[N·R]`` ints (angular speed ``[-turn, 0, +turn][a]`` at
  ``linear_mps``), or ``[N·R, 2]`` floats (linear m/s, angular rad/s) with
  ``action_type="continuous"``. Every arena advances one tick.
* **Fixed-length episodes** (``episode_ticks`` ≥ 2): the observation of an episode's last tick
  comes with ``truncated=True``; the next ``step`` is Gymnasium's *next-step autoreset*: its
  actions are not applied (as the server does not apply the answers to that tick), the arena
  respawns from the next episode's seed and the step returns its first observation with reward
  0 and ``truncated=False``. ``terminated`` is always False (nothing ends the MDP: a collision
  only fires the reflex). With ``episode_ticks=0`` the episode never ends.
* ``info``: ``arena_tick`` and ``arena_episode`` (``[N·R]`` int arrays, with their ``_`` masks).

Deterministic: the same seeds and actions give the same arrays, bit for bit, whatever
``threads``.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from arena_agent._native import LINEAR_MPS, N_ACTIONS, STATE_LEN, TURN_RADPS, Batch
from arena_agent.env import _HIGH, _LOW


class BatchRobotEnv(VectorEnv):
    """``n_arenas`` arenas of ``robots`` robots as one vector env (see the module docs)."""

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        n_arenas: int,
        *,
        robots: int = 2,
        seed: int = 0,
        episode_ticks: int = 200,
        linear_mps: float = LINEAR_MPS,
        turn_radps: float = TURN_RADPS,
        action_type: str = "discrete",
        threads: int = 0,
        sim: dict[str, Any] | None = None,
        pose_order: str = "self_first",
    ):
        if n_arenas < 1:
            raise ValueError("n_arenas must be at least 1")
        if action_type not in ("discrete", "continuous"):
            raise ValueError("action_type must be 'discrete' or 'continuous'")
        sim = {**(sim or {}), "robot_count": robots}
        self.n_arenas = n_arenas
        self.robots = robots
        self.seed = seed
        self.linear_mps = linear_mps
        self.turn_radps = turn_radps
        self.action_type = action_type
        self.num_envs = n_arenas * robots
        self.render_mode = None
        self._np_random, self._np_random_seed = seeding.np_random(seed)
        self._reset_done = False
        self._batch = Batch(
            [seed + i for i in range(n_arenas)],
            episode_ticks=episode_ticks,
            threads=threads,
            sim_json=json.dumps(sim),
            pose_order=pose_order,
        )
        self.single_observation_space = spaces.Box(_LOW, _HIGH, shape=(STATE_LEN,), dtype=np.float32)
        self.observation_space = spaces.Box(
            np.tile(_LOW, (self.num_envs, 1)), np.tile(_HIGH, (self.num_envs, 1)), dtype=np.float32
        )
        if action_type == "discrete":
            self.single_action_space = spaces.Discrete(N_ACTIONS)
            self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, N_ACTIONS))
        else:
            high = np.array([0.26, 2.84], dtype=np.float64)
            self.single_action_space = spaces.Box(-high, high, dtype=np.float64)
            self.action_space = spaces.Box(
                np.tile(-high, (self.num_envs, 1)), np.tile(high, (self.num_envs, 1)), dtype=np.float64
            )

    def _info(self) -> dict[str, Any]:
        ticks = self._batch.ticks()
        tick = np.repeat(np.array([t for t, _ in ticks], dtype=np.int64), self.robots)
        episode = np.repeat(np.array([e for _, e in ticks], dtype=np.int64), self.robots)
        mask = np.ones(self.num_envs, dtype=bool)
        return {"arena_tick": tick, "_arena_tick": mask,
                "arena_episode": episode, "_arena_episode": mask.copy()}

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}")
        if seed is None and not self._reset_done:
            seed = self.seed
        self._reset_done = True
        if seed is None:
            # The seeded stream goes on: new arenas, drawn from the generator.
            seeds = [int(s) for s in self.np_random.integers(0, 2**63, size=self.n_arenas)]
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.n_arenas)]
            self._np_random, self._np_random_seed = seeding.np_random(seed)
        else:
            seeds = [int(s) for s in seed]
            if len(seeds) != self.n_arenas:
                raise ValueError(f"{len(seeds)} seeds for {self.n_arenas} arenas")
            self._np_random = np.random.Generator(np.random.PCG64(seeds))
            self._np_random_seed = seeds[0]
        states = self._batch.reset(seeds)
        return states, self._info()

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self.action_type == "discrete":
            a = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)
            states, rewards, truncated = self._batch.step_actions(
                a, linear_mps=self.linear_mps, turn_radps=self.turn_radps
            )
        else:
            a = np.ascontiguousarray(actions, dtype=np.float64).reshape(self.num_envs, 2)
            states, rewards, truncated = self._batch.step_commands(a)
        terminated = np.zeros(self.num_envs, dtype=bool)
        return states, rewards, terminated, truncated, self._info()

    def states(self) -> np.ndarray:
        """The current observations' states ``[N·R, 11]`` (what the last reset or step returned)."""
        return self._batch.states()

    def info(self) -> dict[str, Any]:
        """The current observations' ``info`` (what the last reset or step returned)."""
        return self._info()

    def poses(self) -> np.ndarray:
        """Ground-truth poses ``[N·R, 3]`` (x_m, y_m, heading_rad) of the current tick."""
        return self._batch.poses()

    def scans(self) -> np.ndarray:
        """The current observations' scans ``[N·R, rays]`` float32."""
        return self._batch.scans()

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to close: no process, no session."""
