"""``RobotEnv``: a Gymnasium environment for *one* robot of a live Arena server.

The other robots are other processes (Rust or Python agents), as in the paper; the server runs
the world in lockstep and waits for this robot's command every tick. Over the Zenoh link of
:mod:`arena_agent.link`:

* ``reset()`` attaches (the first time) and returns the observation of the tick that awaits a
  command — the same tick again if no step was made since: in the paper's continuing protocol
  the episode is the run, and one robot cannot end the arena's episode by itself;
* ``reset(seed=s)`` (or ``options={"reset_arena": True}``, with the seed the server derives)
  asks the server for a new episode of the **whole arena** (:func:`arena_agent.control.reset`:
  every robot respawns) and returns its first observation; with the same seed and the same
  actions of every robot the episode is the same, observation for observation, in lockstep;
* ``reset(options={"episode": info})`` waits for an episode someone else asked for (``info``, an
  :class:`~arena_agent.control.EpisodeInfo`: a ParallelEnv asks once for every robot);
* after a ``step`` that returned ``truncated=True`` at the end of a fixed-length episode
  (``arena serve --episode-ticks N``), ``reset()`` returns the first observation of the next
  episode (the server's seed for it, unless a seed is given);
* ``step(action)`` answers the current tick with angular speed ``[-turn, 0, +turn][action]``
  (``turn_radps``: the paper's 0.15 rad/s, :data:`ACTIONS_RADPS`, by default) at the linear
  speed, waits for the next tick and returns its state, the reward R of the action (from the new
  scan), ``terminated=False`` (nothing inside this MDP ends it: a robot never leaves the
  arena, a collision only fires its reflex) and ``truncated=True`` when that observation is the
  final one of a fixed-length episode (its time limit) or the server has finished; then call
  ``reset()``.

The observation is the DQN's 11-variable normalised state, and the reward the paper's R, both
computed by the Rust core (self-identification in the anonymous pose list included), exactly as
the Rust agent computes them.

**Info.** ``info`` holds only values that deep-copy and pickle (vector environments copy it, and
``AsyncVectorEnv`` / SB3's ``SubprocVecEnv`` send it between processes), under flat keys that all
start with ``arena_``, so that none collides with what the RL libraries reserve or add
(``episode`` — Gymnasium's ``RecordEpisodeStatistics`` and SB3's ``Monitor`` put their
``{"r", "l", "t"}`` episode statistics there —, ``final_obs``/``final_info``,
``final_observation``, ``terminal_observation``, ``TimeLimit.truncated``, ``is_success``, and the
``_<key>`` masks of Gymnasium's vector envs), and each is a scalar that vector envs merge into an
array of one value per sub-environment:

==========================  ==================================================================
key                         value
==========================  ==================================================================
``arena_tick``              int: the arena's tick of the observation (absolute, not reset per
                            episode)
``arena_episode``           int: the arena's episode number (the protocol's, 0 first)
``arena_self_index``        int: my index in the anonymous pose list
``arena_self_pose``         ``(x_m, y_m, heading_rad)`` floats: my pose, arena frame
``arena_identification``    str: how the index was found (``bootstrap``, ``tracking``, …)
``arena_observation``       the raw :class:`~arena_agent._native.Observation`, which pickles and
                            deep-copies as its CDR bytes (``Observation.decode(obs.encode())``, an
                            equal message) — the wire form, so nothing of the message is lost or
                            written again in Python
==========================  ==================================================================

:data:`INFO_KEYS` lists them. (The option ``reset(options={"episode": …})`` is an option, not an
info key, and keeps its name.)

**Copies.** A ``RobotEnv`` pickles (``pickle``, ``cloudpickle``, ``copy.deepcopy``: how vector
wrappers and multiprocessing copy environments) as its constructor arguments: the copy is a new
environment built from them, for the same robot of the same arena (``connect``), *not attached*
— it attaches at its first ``reset()`` — and without the original's episode state or random
generator. Copying is meant to create the environment elsewhere (a subprocess, a vector env);
two environments attached to one robot would both answer its observations, so step the original
or its copy, not both.

**Vector environments.** One sub-environment per robot of one arena works with
``gymnasium.vector.AsyncVectorEnv`` (one process per robot, as the paper's agents; use
``context="spawn"`` or ``"forkserver"`` if the parent has a Zenoh session open, since a fork
does not copy Zenoh's threads). ``SyncVectorEnv`` steps its sub-environments one after the other,
so in lockstep it must not hold two robots of one arena (the first would wait for a tick that
waits for the second's command): it vectorises over arenas (one robot of each). A wait that
cannot end is refused: when an observation has been awaited 2 s, the server's latest status (in
lockstep) waits for another robot, and that robot's environment is in this process, idle, not yet
answering and last reset or stepped by this same — now waiting — thread, the step raises a
``RuntimeError`` saying so instead of timing out after ``obs_timeout_secs``; an environment only
created on this thread and never called yet gets a warning (another thread may be about to drive
it). A vector env
over robots of one arena resets it with one seed for every robot, ``envs.reset(seed=[s] * n)``:
an int seed gives sub-environment i the seed s + i, and the server refuses two seeds for one
tick. See ``tests/test_env_vector.py``.

**Closing.** :meth:`RobotEnv.close` is idempotent, and a forgotten one happens by itself: the
link's Zenoh session is closed when the environment is garbage collected or, at the latest, when
the interpreter exits, and it starts no Python thread that could keep the interpreter alive
(:mod:`arena_agent.link`). An exception in user code, Ctrl-C or the end of a script without
``close()`` therefore ends the process at once, and the server sees the agent's token go.

The environment is registered as ``arena_agent/Robot-v0`` with ``nondeterministic=True``: what it
returns depends on the other agents and on when the call is made, not only on the seed.
"""

from __future__ import annotations

import logging
import threading
import time
import weakref
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from arena_agent import control
from arena_agent._native import (
    LINEAR_MPS,
    N_ACTIONS,
    STATE_LEN,
    TURN_RADPS,
    Observation,
    RewardConfig,
    SelfIdentifier,
    StateConfig,
    action_angular_radps,
    build_state,
)
from arena_agent.control import EpisodeInfo
from arena_agent.link import Action, Link, ServerGone
from arena_agent.transport import ConnectArgs

ENV_ID = "arena_agent/Robot-v0"

#: The keys of every ``info`` of :class:`RobotEnv` (see the module docs).
INFO_KEYS = (
    "arena_tick",
    "arena_episode",
    "arena_self_index",
    "arena_self_pose",
    "arena_identification",
    "arena_observation",
)

log = logging.getLogger(__name__)

# Every RobotEnv of this process, to recognise a wait that cannot end ("Vector environments").
_ENVS: weakref.WeakSet[RobotEnv] = weakref.WeakSet()
# How long an observation is awaited before the wait looks for such a sibling.
_SIBLING_CHECK_SECS = 2.0

# Bounds of the normalised state (speed / v_max, three zone minima / range_max, x / side,
# y / side, θ / π for both poses, distance / range_max), with room for measured speeds above
# v_max and poses slightly outside the walls.
_LOW = np.array([-2, 0, 0, 0, -0.5, -0.5, -1, -0.5, -0.5, -1, 0], dtype=np.float32)
_HIGH = np.array([2, 1, 1, 1, 1.5, 1.5, 1, 1.5, 1.5, 1, 2], dtype=np.float32)


class RobotEnv(gym.Env[np.ndarray, np.int64]):
    """One robot of a live arena as a Gymnasium environment (see the module docs).

    Gymnasium's attributes: ``action_space`` (``Discrete(N_ACTIONS)``), ``observation_space``
    (the 11-variable ``Box``), ``metadata`` (no render modes), ``render_mode`` (None: nothing to
    render; :meth:`render` returns None) and ``spec``. Pickling and ``copy.deepcopy`` make a new,
    unattached environment from the same constructor arguments ("Copies" in the module docs).
    """

    metadata: dict[str, Any] = {"render_modes": []}
    render_mode: str | None = None

    def __init__(
        self,
        robot: int = 0,
        connect: ConnectArgs | None = None,
        wait_server_secs: float = 30.0,
        obs_timeout_secs: float = 60.0,
        linear_mps: float = LINEAR_MPS,
        pose_order: str = "self_first",
        turn_radps: float = TURN_RADPS,
    ):
        # What a copy is made from (__getstate__).
        self._init_kwargs: dict[str, Any] = {
            "robot": robot,
            "connect": connect,
            "wait_server_secs": wait_server_secs,
            "obs_timeout_secs": obs_timeout_secs,
            "linear_mps": linear_mps,
            "pose_order": pose_order,
            "turn_radps": turn_radps,
        }
        self.render_mode = None
        self.robot = robot
        self.connect = connect or ConnectArgs()
        self.wait_server_secs = wait_server_secs
        self.obs_timeout_secs = obs_timeout_secs
        self.linear_mps = linear_mps
        self.turn_radps = turn_radps
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.Box(_LOW, _HIGH, shape=(STATE_LEN,), dtype=np.float32)
        self.spec = EnvSpec(
            ENV_ID,
            entry_point="arena_agent.env:RobotEnv",
            nondeterministic=True,
            kwargs={
                "robot": robot,
                "connect": self.connect,
                "wait_server_secs": wait_server_secs,
                "obs_timeout_secs": obs_timeout_secs,
                "linear_mps": linear_mps,
                "pose_order": pose_order,
                "turn_radps": turn_radps,
            },
        )
        self._state_config = StateConfig(order=pose_order)
        self._reward = RewardConfig()
        self._identifier = SelfIdentifier(
            arena_side_m=self._state_config.arena_side_m,
            range_max_m=self._state_config.range_max_m,
        )
        self._link: Link | None = None
        self._pending: tuple[Observation, np.ndarray, dict[str, Any]] | None = None
        self._last_cmd: tuple[int, bytes] | None = None
        self._server_gone = False
        self._episode: int | None = None
        # The episode that ended (its final observation was returned by step()): step() is
        # refused until reset() returns the first observation of the next one.
        self._ended_episode: int | None = None
        # The thread of the last reset()/step() (until the first: of the constructor), whether
        # one is running, and whether there was one: see _siblings_only_this_thread_can_step.
        self._thread = threading.get_ident()
        self._busy = False
        self._called = False
        self._warned_maybe = False
        _ENVS.add(self)

    # ------------------------------------------------------------------------------ internals

    def _perceive(self, obs: Observation) -> tuple[np.ndarray, dict[str, Any]]:
        if self._episode is not None and obs.episode != self._episode:
            # A respawn: the odometry restarted from the new spawn pose.
            self._identifier.reset()
        self._episode = obs.episode
        scan, poses = obs.ranges, obs.poses
        me = self._identifier.identify(obs.odom_pose, scan, poses)
        v_mps, _ = obs.odom_twist
        state = build_state(self._state_config, v_mps, scan, poses, me.self_index)
        info = {
            "arena_tick": obs.tick,
            "arena_episode": obs.episode,
            "arena_self_index": me.self_index,
            "arena_self_pose": me.self_pose,
            "arena_identification": me.method,
        }
        return state, info

    def _next_observation(self, after_tick: int | None) -> Observation | None:
        """The next observation of a tick after ``after_tick`` (re-sent ticks already answered
        get the same command again), or None once the server is gone."""
        assert self._link is not None
        remaining = self.obs_timeout_secs
        started = time.monotonic()
        while remaining > 0:
            item = self._link.recv(min(1.0, remaining))
            remaining -= 1.0
            if item is None:
                if after_tick is not None and time.monotonic() - started >= _SIBLING_CHECK_SECS:
                    self._refuse_a_wait_that_cannot_end(after_tick)
                continue
            if isinstance(item, ServerGone):
                self._server_gone = True
                return None
            obs = Observation.decode(item)
            if after_tick is not None and obs.tick <= after_tick:
                if self._last_cmd is not None and self._last_cmd[0] == obs.tick:
                    self._link.resend(self._last_cmd[1])
                continue
            return obs
        hint = ""
        if after_tick is not None and self._siblings_only_this_thread_can_step(after_tick)[1]:
            hint = (
                " — the arena waits for robots whose environments this thread created and never "
                "stepped: one thread cannot step two robots of one lockstep arena (SyncVectorEnv)"
            )
        raise TimeoutError(
            f"robot {self.robot}: no observation within {self.obs_timeout_secs} s{hint}"
        )

    def _siblings_only_this_thread_can_step(self, answered_tick: int) -> tuple[list[int], list[int]]:
        """Robots the server waits for (its latest status, in lockstep) before the tick after
        ``answered_tick``, whose environments are in this process, idle and not yet answering
        it: (those last called on this thread, which is waiting here, so they cannot answer:
        certain; those never called yet but created on this thread: maybe)."""
        status = self._link.status if self._link is not None else None
        if not status or status.get("clock") != "lockstep":
            return [], []
        waited_for = set(status.get("waiting_for") or [])
        me = threading.get_ident()
        certain, maybe = [], []
        for other in list(_ENVS):
            if (
                other is self
                or other._busy
                or other._thread != me
                or other.robot not in waited_for
                or other.connect != self.connect
                or (other._last_cmd is not None and other._last_cmd[0] >= answered_tick)
                or (other._called and other._link is None)
            ):
                continue
            (certain if other._called else maybe).append(other.robot)
        return sorted(certain), sorted(maybe)

    def _refuse_a_wait_that_cannot_end(self, answered_tick: int) -> None:
        """Raises when the next tick needs a robot whose environment only this (waiting) thread
        could step — SyncVectorEnv over two robots of one lockstep arena — instead of waiting
        ``obs_timeout_secs`` for nothing; warns once when that is only likely."""
        certain, maybe = self._siblings_only_this_thread_can_step(answered_tick)
        advice = (
            "one thread cannot step two robots of one lockstep arena (Gymnasium's SyncVectorEnv "
            "steps its sub-environments one after the other): use AsyncVectorEnv (a process per "
            "robot), a thread per robot, or arena_agent.pettingzoo.parallel_env"
        )
        if certain:
            raise RuntimeError(
                f"robot {self.robot}: the arena waits for robot(s) {certain} before the next "
                f"tick, and their environments are in this process, last stepped by this thread, "
                f"which is waiting here: the wait cannot end; {advice}"
            )
        if maybe and not self._warned_maybe:
            self._warned_maybe = True
            log.warning(
                "robot %d: the arena waits for robot(s) %s, whose environments were created by "
                "this thread and never reset or stepped; if this thread is to drive them too, "
                "the wait cannot end: %s",
                self.robot,
                maybe,
                advice,
            )

    # -------------------------------------------------------------------------------- the API

    def _answer_unapplied(self, obs: Observation) -> None:
        """Answers ``obs`` with a standstill: an observation whose episode is ending (its answer
        is not applied) still needs one, as every tick does in lockstep."""
        assert self._link is not None
        cmd = self._link.send(obs, Action(0.0, 0.0))
        self._last_cmd = (obs.tick, cmd)

    def _await_episode(self, episode: int) -> Observation:
        """Answers the pending observation and those of earlier episodes with standstills until
        the first observation of ``episode`` (or a later one) arrives, and returns it."""
        assert self._pending is not None
        obs = self._pending[0]
        while obs.episode < episode:
            self._answer_unapplied(obs)
            nxt = self._next_observation(obs.tick)
            if nxt is None:
                raise RuntimeError(
                    f"robot {self.robot}: the server finished before episode {episode} began"
                )
            obs = nxt
        return obs

    def _enter(self) -> None:
        self._thread = threading.get_ident()
        self._called = True
        self._busy = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """See the module docs. ``options``: ``reset_arena`` (bool, default ``seed is not
        None``): ask the server for a new episode of the whole arena; ``episode``
        (:class:`~arena_agent.control.EpisodeInfo`, or its number): wait for that one, asked by
        someone else.
        """
        self._enter()
        try:
            return self._reset(seed, options)
        finally:
            self._busy = False

    def _reset(
        self, seed: int | None, options: dict[str, Any] | None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"reset_arena", "episode"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)} (reset_arena, episode)")
        if self._link is None:
            self._link = Link(self.robot, self.connect, self.wait_server_secs)
        if self._pending is None:
            obs = self._next_observation(None)
            if obs is None:
                raise RuntimeError(f"robot {self.robot}: the server finished before reset")
            state, info = self._perceive(obs)
            self._pending = (obs, state, info)
        target: int | None = None
        if "episode" in options:
            asked_for = options["episode"]
            target = asked_for.episode if isinstance(asked_for, EpisodeInfo) else int(asked_for)
        elif options.get("reset_arena", seed is not None):
            asked = control.reset(seed=seed, session=self._link.session, prefix=self.connect.prefix)
            target = asked.episode
        elif self._ended_episode is not None:
            target = self._ended_episode + 1
        if target is not None and self._pending[0].episode < target:
            obs = self._await_episode(target)
            state, info = self._perceive(obs)
            self._pending = (obs, state, info)
        self._ended_episode = None
        obs, state, info = self._pending
        return state.copy(), {**info, "arena_observation": obs}

    def step(self, action: np.int64 | int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._enter()
        try:
            return self._step(action)
        finally:
            self._busy = False

    def _step(
        self, action: np.int64 | int
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._pending is None or self._link is None:
            raise RuntimeError("call reset() before step()")
        if self._ended_episode is not None:
            raise RuntimeError(
                f"robot {self.robot}: the episode ended (truncated); call reset() before step()"
            )
        obs, state, info = self._pending
        if self._server_gone:
            return state.copy(), 0.0, False, True, {**info, "arena_observation": obs}
        angular = action_angular_radps(int(action), self.turn_radps)
        if angular is None:
            raise ValueError(f"action {action} out of range 0..{N_ACTIONS}")
        cmd = self._link.send(obs, Action(self.linear_mps, angular))
        self._last_cmd = (obs.tick, cmd)
        nxt = self._next_observation(obs.tick)
        if nxt is None:
            return state.copy(), 0.0, False, True, {**info, "arena_observation": obs}
        if nxt.episode != obs.episode:
            # The arena was reset by someone else at this tick: obs was the final observation of
            # its episode (our action was not applied) and nxt is the first of the next one,
            # which reset() returns.
            nxt_state, nxt_info = self._perceive(nxt)
            self._pending = (nxt, nxt_state, nxt_info)
            self._ended_episode = obs.episode
            return state.copy(), 0.0, False, True, {**info, "arena_observation": obs}
        reward = self._reward.reward_for_scan(nxt.ranges)
        state, info = self._perceive(nxt)
        self._pending = (nxt, state, info)
        # The final observation of a fixed-length episode: Gymnasium's time-limit truncation.
        if nxt.truncated:
            self._ended_episode = nxt.episode
        return (state.copy(), float(reward), False, nxt.truncated,
                {**info, "arena_observation": nxt})

    def render(self) -> None:
        """Nothing to render (``render_mode`` is None): returns None. Arena's own live view is
        ``arena serve --view``."""
        return None

    def __getstate__(self) -> dict[str, Any]:
        """The constructor arguments: a copy is a new, unattached environment ("Copies" in the
        module docs); the link, the episode state and the random generator are not copied."""
        return dict(self._init_kwargs)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)  # type: ignore[misc]

    def close(self) -> None:
        """Withdraws this robot's agent token and closes the Zenoh session (idempotent; a later
        :meth:`reset` attaches again)."""
        link, self._link = self._link, None
        self._pending = None
        self._ended_episode = None
        if link is not None:
            link.close()


gym.register(ENV_ID, entry_point="arena_agent.env:RobotEnv", nondeterministic=True)
