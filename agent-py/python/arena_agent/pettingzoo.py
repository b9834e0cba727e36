"""A PettingZoo ``ParallelEnv`` over every robot of one arena.

    from arena_agent.pettingzoo import parallel_env
    env = parallel_env(robots=2, seed=0)                 # starts its own `arena serve`
    observations, infos = env.reset(seed=42)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
    env.close()

Each agent (``robot_0`` …) is one :class:`~arena_agent.env.RobotEnv`, with **its own Zenoh
session and keys**: it receives only its own robot's observation, and the no-communication rule
of the paper holds on the wire as it does between separate agent processes. The robots step in
parallel, one thread each (in lockstep the server waits for every robot's command before it
sends anyone the next tick, so they cannot be stepped one after the other).

* ``parallel_env(robots, seed, episode_ticks=…)`` starts its own lockstep ``arena serve`` on a
  free loopback port (:class:`arena_agent.serve.LocalServer`; its records in ``out_dir``, a
  temporary directory by default, removed by ``close()``), or, given ``connect``, attaches to a
  running arena (its robot count from ``control/info``).
* ``reset(seed=s)`` asks the arena once (:func:`arena_agent.control.reset`) for a new episode
  from ``s`` (every robot respawns) and has every robot wait for it: two environments reset with
  the same seed and given the same actions return the same observations, rewards and infos, step
  for step. ``reset()`` without a seed continues the episode in progress, or, once an episode
  has ended, returns the first observation of the next one (the server's seed for it).
  ``options`` other than ``episode`` are ignored.
* ``step`` returns ``truncated`` for every agent at the end of a fixed-length episode
  (``episode_ticks``) — then ``agents`` is empty until the next ``reset`` — and ``terminated``
  never (nothing in this MDP ends an episode). Without ``episode_ticks``, the episode is the
  paper's continuing run.
* ``infos[agent]``: plain values under flat keys that start with ``arena_`` (as
  :class:`~arena_agent.env.RobotEnv`'s, so that none collides with the keys RL libraries reserve
  or add, e.g. ``episode`` for episode statistics, ``terminal_observation``): ``arena_episode``
  (int, the episode number), ``arena_episode_tick`` (int, the tick within the episode, 0 at its
  first observation), ``arena_self_index`` (int, the robot's place in the anonymous pose list)
  and ``arena_identification`` (str, how it was found) — the same in two environments of the same
  seed (the arena's absolute tick and the raw observation are not in them). :data:`INFO_KEYS`
  lists them.
* PettingZoo's attributes: ``possible_agents``, ``agents``, ``observation_space(agent)`` /
  ``action_space(agent)`` (the same objects every call; also as the dicts
  ``observation_spaces`` / ``action_spaces``), ``metadata``, ``render_mode`` (None: nothing to
  render; ``render()`` returns None).
* **Copies** (``pickle``, ``cloudpickle``, ``copy.deepcopy`` — SuperSuit's
  ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` copy the environment that way, once
  per copy asked for) are made from the constructor arguments: a copy of an environment that
  started its own server is a **new, independent arena** with the same arguments (robots, seed,
  ``episode_ticks``, ``ticks``) — its own ``arena serve`` on another free port, started in the
  process that unpickles it and stopped by the copy's ``close()``, with the same world seed;
  its records in a temporary directory or, when ``out_dir`` was given, in the first free
  ``<out_dir>-copy<k>`` (k = 1, 2, …) beside it, never the original's. Nothing of the original's
  state (episode, sessions) is copied, and the original keeps running until its own ``close()``
  (or its garbage collection): close it when only the copies are used. A copy of an environment
  that attached to a running arena (``connect``) attaches to that same arena and the same
  robots: there it is a way to move the environment (e.g. into a subprocess), and only one of
  the two may be stepped.

**Batched, in process.** :func:`batch_parallel_env` is the same ``ParallelEnv`` over one arena
of the batched in-process mode (:class:`BatchParallelEnv`, over
:class:`arena_agent.batch.BatchRobotEnv`): no server, no network, the same simulation and rules
(the server's tick code, ``arena-step``) and the same observations and rewards as
:class:`~arena_agent.env.RobotEnv`'s, robot by robot.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from arena_agent import control
from arena_agent.batch import BatchRobotEnv
from arena_agent.control import EpisodeInfo
from arena_agent.env import RobotEnv
from arena_agent.serve import LocalServer
from arena_agent.transport import ConnectArgs

#: The keys of every ``infos[agent]`` of :class:`ArenaParallelEnv` (see the module docs).
INFO_KEYS = ("arena_episode", "arena_episode_tick", "arena_self_index", "arena_identification")


def _fresh_sibling(out_dir: Path) -> Path:
    """The first ``<out_dir>-copy<k>`` (k = 1, 2, …) that does not exist yet, created (so that
    copies made at once, in several processes, never share one)."""
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    for k in range(1, 10_000):
        candidate = out_dir.with_name(f"{out_dir.name}-copy{k}")
        try:
            candidate.mkdir()
        except FileExistsError:
            continue
        return candidate
    raise RuntimeError(f"no free copy directory beside {out_dir}")



StepResult = tuple[
    dict[str, np.ndarray],
    dict[str, float],
    dict[str, bool],
    dict[str, bool],
    dict[str, dict[str, Any]],
]
"""What ``ParallelEnv.step`` returns: observations, rewards, terminations, truncations, infos."""


def _check_actions(agents: list[str], actions: dict[str, Any]) -> None:
    """Refuses a step after the episode ended or without an action for every live robot (in
    lockstep every robot acts each tick)."""
    if not agents:
        raise RuntimeError("the episode ended: call reset() before step()")
    missing = set(agents) - set(actions)
    if missing:
        raise ValueError(f"no action for {sorted(missing)}: in lockstep every robot acts each tick")


class ArenaParallelEnv(ParallelEnv[str, np.ndarray, np.int64]):
    """Every robot of one arena as a PettingZoo ``ParallelEnv`` (see the module docs, also for
    what a copy is)."""

    metadata: dict[str, Any] = {"name": "arena_v0", "render_modes": [], "is_parallelizable": True}
    render_mode: str | None = None

    def __init__(
        self,
        robots: int = 2,
        seed: int = 0,
        *,
        episode_ticks: int | None = None,
        connect: ConnectArgs | None = None,
        out_dir: Path | None = None,
        ticks: int = 10_000_000,
        obs_timeout_secs: float = 60.0,
    ):
        # What a copy is made from (__getstate__): the arguments as given.
        self._init_kwargs: dict[str, Any] = {
            "robots": robots,
            "seed": seed,
            "episode_ticks": episode_ticks,
            "connect": connect,
            "out_dir": out_dir,
            "ticks": ticks,
            "obs_timeout_secs": obs_timeout_secs,
        }
        # The process that owns the server and the sessions: a forked child that inherits this
        # object leaves them alone (close() there does nothing).
        self._owner_pid = os.getpid()
        self._server: LocalServer | None = None
        self._closed = False
        self.render_mode = None
        if connect is None:
            self._server = LocalServer(robots, seed, ticks=ticks, episode_ticks=episode_ticks,
                                       out_dir=out_dir)
            connect = self._server.connect
        else:
            robots = int(control.info(connect)["robot_count"])
        self.connect = connect
        self.possible_agents = [f"robot_{k}" for k in range(robots)]
        self.agents = list(self.possible_agents)
        self._envs = {
            agent: RobotEnv(robot=k, connect=connect, obs_timeout_secs=obs_timeout_secs)
            for k, agent in enumerate(self.possible_agents)
        }
        # One space object per agent, returned by every call (no lru_cache on the methods: its
        # cache would keep every environment, and so its server, alive).
        self.observation_spaces = {a: e.observation_space for a, e in self._envs.items()}
        self.action_spaces = {a: e.action_space for a, e in self._envs.items()}
        self._pool = ThreadPoolExecutor(max_workers=robots, thread_name_prefix="arena-robot")
        self._episode_ended = False
        self._first_ticks: dict[str, int] = {}

    # ------------------------------------------------------------------------- server, spaces

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self.action_spaces[agent]

    def render(self) -> None:
        """Nothing to render (``render_mode`` is None): returns None. Arena's own live view is
        ``arena serve --view``."""
        return None

    # ---------------------------------------------------------------------------------- copies

    def __getstate__(self) -> dict[str, Any]:
        """The constructor arguments: see "Copies" in the module docs."""
        return dict(self._init_kwargs)

    def __setstate__(self, state: dict[str, Any]) -> None:
        kwargs = dict(state)
        if kwargs["connect"] is None and kwargs["out_dir"] is not None:
            kwargs["out_dir"] = _fresh_sibling(Path(kwargs["out_dir"]))
        self.__init__(**kwargs)  # type: ignore[misc]

    # -------------------------------------------------------------------------------- the API

    @staticmethod
    def _info(info: dict[str, Any], first_tick: int) -> dict[str, Any]:
        return {
            "arena_episode": int(info["arena_episode"]),
            "arena_episode_tick": int(info["arena_tick"]) - first_tick,
            "arena_self_index": int(info["arena_self_index"]),
            "arena_identification": str(info["arena_identification"]),
        }

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        options = options or {}
        episode: EpisodeInfo | int | None = options.get("episode")
        if seed is not None:
            # One request for the whole arena; every robot then waits for that episode.
            episode = control.reset(self.connect, seed=seed)
        # (No seed after an episode ended: each robot's reset() moves on to the next one.)
        robot_options = {} if episode is None else {"episode": episode}
        envs = [self._envs[a] for a in self.possible_agents]
        results = list(self._pool.map(lambda env: env.reset(options=robot_options), envs))
        self.agents = list(self.possible_agents)
        self._episode_ended = False
        self._first_ticks = {}
        observations, infos = {}, {}
        for agent, (state, info) in zip(self.possible_agents, results, strict=True):
            self._first_ticks[agent] = int(info["arena_tick"])  # the episode's first, as seen here
            observations[agent] = state
            infos[agent] = self._info(info, self._first_ticks[agent])
        return observations, infos

    def step(self, actions: dict[str, Any]) -> StepResult:
        _check_actions(self.agents, actions)
        envs = [self._envs[a] for a in self.agents]
        results = list(self._pool.map(lambda e, a: e.step(actions[a]), envs, self.agents))
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent, (state, reward, terminated, truncated, info) in zip(self.agents, results, strict=True):
            observations[agent] = state
            rewards[agent] = float(reward)
            terminations[agent] = bool(terminated)
            truncations[agent] = bool(truncated)
            infos[agent] = self._info(info, self._first_ticks[agent])
        if any(terminations.values()) or any(truncations.values()):
            self.agents = []
            self._episode_ended = True
        return observations, rewards, terminations, truncations, infos

    def close(self) -> None:
        """Closes every robot's session, then stops the server this environment started (by its
        PID) and removes its temporary records. Idempotent. In a forked child that inherited this
        environment it does nothing: the server and the sessions are the parent's."""
        if self._closed:
            return
        self._closed = True
        if getattr(self, "_owner_pid", os.getpid()) != os.getpid():
            return
        for env in getattr(self, "_envs", {}).values():
            env.close()
        pool = getattr(self, "_pool", None)
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
        if self._server is not None:
            self._server.stop()
            self._server = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


def parallel_env(robots: int = 2, seed: int = 0, **kwargs: Any) -> ArenaParallelEnv:
    """An :class:`ArenaParallelEnv` of ``robots`` robots (see the module docs for ``kwargs``:
    ``episode_ticks``, ``connect``, ``out_dir``, ``ticks``, ``obs_timeout_secs``)."""
    return ArenaParallelEnv(robots, seed, **kwargs)


#: The keys of every ``infos[agent]`` of :class:`BatchParallelEnv`.
BATCH_INFO_KEYS = ("arena_episode", "arena_episode_tick")


class BatchParallelEnv(ParallelEnv[str, np.ndarray, np.int64]):
    """Every robot of one arena of the batched in-process mode as a PettingZoo ``ParallelEnv``.

    What :class:`ArenaParallelEnv` is, without a server: agents ``robot_0`` …, the DQN's
    11-variable state and the reward R per robot (the same as :class:`~arena_agent.env.RobotEnv`
    computes), ``terminated`` never, ``truncated`` for every agent at the end of a fixed-length
    episode (``episode_ticks``; None: one continuing episode), then no agents until ``reset``.

    * ``reset(seed=s)``: the arena starts as ``arena serve --seed s`` (tick 0, episode 0);
      ``reset()`` continues the episode in progress or, once it has ended, returns the first
      observation of the next one (spawned from the seed the server derives for it: the arena
      takes the step that respawns it). The same seed and actions give the same observations,
      rewards and infos. ``options`` are ignored.
    * ``infos[agent]``: ``arena_episode`` (int) and ``arena_episode_tick`` (int, 0 at the
      episode's first observation); :data:`BATCH_INFO_KEYS`.
    * **Copies** (``pickle``, ``copy.deepcopy``, as SuperSuit makes them) are new arenas built
      from the constructor arguments, at the constructor's seed; nothing of the original's
      episode is copied.
    * ``actions``: discrete (``[-turn, 0, +turn][a]`` at ``linear_mps``; ``turn_radps`` as in
      :class:`~arena_agent.batch.BatchRobotEnv`).
    """

    metadata: dict[str, Any] = {"name": "arena_batch_v0", "render_modes": [],
                                "is_parallelizable": True}
    render_mode: str | None = None

    def __init__(self, robots: int = 2, seed: int = 0, *, episode_ticks: int | None = None,
                 **batch_kwargs: Any):
        self._init_kwargs: dict[str, Any] = {"robots": robots, "seed": seed,
                                             "episode_ticks": episode_ticks, **batch_kwargs}
        if batch_kwargs.get("action_type", "discrete") != "discrete":
            raise ValueError("BatchParallelEnv's actions are discrete")
        self.render_mode = None
        self._env = BatchRobotEnv(1, robots=robots, seed=seed, episode_ticks=episode_ticks or 0,
                                  **batch_kwargs)
        self.possible_agents = [f"robot_{k}" for k in range(robots)]
        self.agents = list(self.possible_agents)
        self.observation_spaces = {a: self._env.single_observation_space
                                   for a in self.possible_agents}
        self.action_spaces = {a: spaces.Discrete(self._env.single_action_space.n)
                              for a in self.possible_agents}
        self._episode_ended = False
        self._first_tick = 0

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        return self.action_spaces[agent]

    def render(self) -> None:
        """Nothing to render (``render_mode`` is None): returns None."""
        return None

    def __getstate__(self) -> dict[str, Any]:
        """The constructor arguments: a copy is a new arena built from them."""
        return dict(self._init_kwargs)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)  # type: ignore[misc]

    def _out(self, states: np.ndarray, info: dict[str, Any]) -> tuple[
            dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        tick, episode = int(info["arena_tick"][0]), int(info["arena_episode"][0])
        observations = {a: states[k] for k, a in enumerate(self.possible_agents)}
        infos = {a: {"arena_episode": episode, "arena_episode_tick": tick - self._first_tick}
                 for a in self.possible_agents}
        return observations, infos

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            states, info = self._env.reset(seed=int(seed))
        elif self._episode_ended:
            # The batch's autoreset step: no action applied, the next episode's first tick.
            states, _, _, _, info = self._env.step(np.ones(self._env.num_envs, dtype=np.int64))
        else:
            states, info = self._env.states(), self._env.info()
        if seed is not None or self._episode_ended:
            self._first_tick = int(info["arena_tick"][0])
        self.agents = list(self.possible_agents)
        self._episode_ended = False
        return self._out(states, info)

    def step(self, actions: dict[str, Any]) -> StepResult:
        _check_actions(self.agents, actions)
        a = np.array([int(actions[agent]) for agent in self.possible_agents], dtype=np.int64)
        states, rewards, terminated, truncated, info = self._env.step(a)
        observations, infos = self._out(states, info)
        agents = self.possible_agents
        rewards_d = {agent: float(rewards[k]) for k, agent in enumerate(agents)}
        terminations = {agent: bool(terminated[k]) for k, agent in enumerate(agents)}
        truncations = {agent: bool(truncated[k]) for k, agent in enumerate(agents)}
        if truncated.any() or terminated.any():
            self.agents = []
            self._episode_ended = True
        return observations, rewards_d, terminations, truncations, infos

    def close(self) -> None:
        """Nothing to stop: no process, no session."""


def batch_parallel_env(robots: int = 2, seed: int = 0, **kwargs: Any) -> BatchParallelEnv:
    """A :class:`BatchParallelEnv` of ``robots`` robots (``episode_ticks``, and
    :class:`~arena_agent.batch.BatchRobotEnv`'s ``linear_mps``, ``turn_radps``, ``sim``,
    ``pose_order``, ``threads``)."""
    return BatchParallelEnv(robots, seed, **kwargs)
