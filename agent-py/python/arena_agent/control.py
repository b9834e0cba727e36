"""The server's control plane from Python (docs/design.md §4.4, §4.9).

:func:`reset` asks ``<prefix>/control/reset`` for a new episode of the **whole arena** (every
robot's world respawns: one arena has one world) and returns its :class:`EpisodeInfo`; the
episode in progress ends at the tick being served, whose answers are not applied, and the new one
starts at the next tick. Several callers asking in the same tick with the same seed (or none) get
the same episode; another seed in that tick is refused. A PettingZoo ``ParallelEnv`` calls it
once for every robot, then lets each robot's :class:`~arena_agent.env.RobotEnv` wait for that
episode (``reset(options={"episode": info})``).

:func:`info` returns ``control/info``. Both are Zenoh queries, on a session of their own (from
``connect``) or on one given. In the secure profile no robot may ask them (the access-control
list allows a robot only its own keys), so they time out with a :class:`ControlError`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import zenoh

from arena_agent import keys
from arena_agent.transport import ConnectArgs, Role, wait_for_token


class ControlError(RuntimeError):
    """The server refused a control query (its error reply), or none answered in time."""


@dataclass(frozen=True)
class EpisodeInfo:
    """What ``control/reset`` answers: the episode that starts."""

    episode: int
    """Its number (the ``episode`` of its observations)."""
    seed: int
    """The world seed it spawns from."""
    first_tick: int
    """Its first tick: the first observation of the episode."""
    last_tick: int
    """The last tick of the episode it ends (answers to it are not applied)."""


def _query(
    op: str,
    payload: bytes | None,
    connect: ConnectArgs | None,
    session: zenoh.Session | None,
    prefix: str | None,
    timeout_secs: float,
) -> dict[str, Any]:
    args = connect or ConnectArgs()
    prefix = prefix if prefix is not None else args.prefix
    own = session is None
    s = args.open(Role.AGENT) if session is None else session
    try:
        if own:
            # A fresh session may not be connected yet: a query now could reach no one.
            wait_for_token(s, keys.server_token(prefix), timeout_secs)
        for reply in s.get(keys.control(prefix, op), payload=payload, timeout=timeout_secs):
            if reply.ok is not None:
                answer: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
                return answer
            raise ControlError(f"control/{op} refused: {reply.err.payload.to_string()}")
    finally:
        if own:
            s.close()
    raise ControlError(
        f"control/{op}: no answer within {timeout_secs} s (is the server up under prefix "
        f"{prefix!r}? In the secure profile robots may not ask it)"
    )


def reset(
    connect: ConnectArgs | None = None,
    seed: int | None = None,
    *,
    session: zenoh.Session | None = None,
    prefix: str | None = None,
    timeout_secs: float = 10.0,
) -> EpisodeInfo:
    """Asks the arena for a new episode from ``seed`` (None: the seed the server derives from
    the run seed and the episode number) and returns it. ``session``: an open session to use
    (with ``prefix``, default ``connect``'s); else one is opened from ``connect`` and closed.
    Raises :class:`ControlError` if the server refuses (a seed out of 0..2**64, the run's last
    tick, another seed already asked for this tick) or does not answer."""
    if seed is not None and not (isinstance(seed, int) and 0 <= seed < 2**64):
        raise ValueError(f"seed must be an integer in 0..2**64, got {seed!r}")
    payload = json.dumps({} if seed is None else {"seed": int(seed)}).encode()
    answer = _query("reset", payload, connect, session, prefix, timeout_secs)
    return EpisodeInfo(
        episode=int(answer["episode"]),
        seed=int(answer["seed"]),
        first_tick=int(answer["first_tick"]),
        last_tick=int(answer["last_tick"]),
    )


def info(
    connect: ConnectArgs | None = None,
    *,
    session: zenoh.Session | None = None,
    prefix: str | None = None,
    timeout_secs: float = 10.0,
) -> dict[str, Any]:
    """``control/info``: the run's settings and state (tick, episode, attached robots, …)."""
    return _query("info", None, connect, session, prefix, timeout_secs)
