"""The agent's Zenoh client loop, as ``agent-rs/src/link.rs`` runs it.

Subscribe to robot k's observations, answer each with a ``cmd_vel`` stamped like the
observation it answers, and leave when the server's liveliness token goes away or its status
says the run is over (a client whose router is the server never sees the token go):

* wait (bounded) for the server's token ``<prefix>/server``;
* declare the observation subscriber **before** the agent's token ``<prefix>/robot_<k>/agent``:
  the server re-sends the current tick when it sees the token, and declarations arrive in order,
  so that observation cannot be missed;
* publish tick n's telemetry before tick n's command, on the same session (the server records
  tick n when it has every tick-n command);
* answer a re-sent observation of a tick already decided with the same command, never deciding
  (or training) twice.

A :class:`Link` never keeps a process alive. zenoh-python runs a Python callback, by default, in a
non-daemon Python thread of its own that lives until its subscriber is undeclared, and the
interpreter's exit joins such threads *before* it runs ``atexit`` hooks: a process that forgot
to close its session (or died of an exception while it was open) would then never end. So every
callback here runs on Zenoh's own thread (:func:`direct`; they only put bytes on a queue), no
Python thread is started, and a link that is not closed by hand is closed when it is garbage
collected or, at the latest, when the interpreter exits (``weakref.finalize``).
"""

from __future__ import annotations

import json
import logging
import queue
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import zenoh
from zenoh.handlers import Callback

from arena_agent import keys
from arena_agent._native import Observation, encode_cmd_vel
from arena_agent.transport import ConnectArgs, Role, declare_publisher, wait_for_token

log = logging.getLogger("arena_agent")


@dataclass(frozen=True)
class Action:
    """A velocity command in the robot's frame."""

    linear_mps: float
    """Forward speed in m/s."""
    angular_radps: float
    """Turn rate in rad/s, counter-clockwise positive."""


@dataclass
class Decision:
    """What a policy decided for one observation."""

    action: Action
    """The command to send."""
    telemetry: bytes | None = None
    """Telemetry JSON to publish before the command (None: nothing)."""


class Policy(Protocol):
    """Chooses one action per observation, called once per tick in tick order."""

    def decide(self, obs: Observation) -> Decision:
        """The decision for this observation; an exception ends the agent."""
        ...

    def finish(self) -> None:
        """Called once when the run ends: flush records, save models."""
        ...

    def hyperparameters(self) -> dict[str, object]:
        """Every learner setting the policy uses, by name (``agent.json``'s
        ``hyperparameters``); empty for scripted policies."""
        ...

    def last_inputs(self) -> tuple[np.ndarray, list[float], float] | None:
        """(s_t, π(·|s_t), the draw that picked the action) of the last decision, for
        ``python -m arena_agent twin``; None for scripted policies."""
        ...


@dataclass
class LinkStats:
    """What an agent did, reported when it leaves."""

    decisions: int = 0
    """Observations answered with a fresh decision."""
    repeats: int = 0
    """Re-sent observations of a tick already decided (answered with the same command)."""
    undecodable: int = 0
    """Observations that failed to decode (dropped)."""


@dataclass
class LinkOptions:
    """How to attach an agent."""

    robot: int
    """The robot this agent drives."""
    connect: ConnectArgs = field(default_factory=ConnectArgs)
    """Zenoh connection flags."""
    wait_server_secs: float = 30.0
    """How long to wait for the server to appear before giving up."""


def direct(callback: Callable[[zenoh.Sample], object]) -> Callback[zenoh.Sample]:
    """``callback`` as a Zenoh handler run on Zenoh's own receiving thread (``indirect=False``),
    not in a Python thread of its own, which would keep the interpreter from exiting while the
    subscriber is declared (module docs). It must be quick and must not block: ours put on a
    queue."""
    return Callback(callback, indirect=False)


def _release(token: zenoh.LivelinessToken, session: zenoh.Session) -> None:
    """Withdraws the agent's token and closes its session (a link's finalizer: it must not refer
    to the link itself)."""
    try:
        token.undeclare()
    finally:
        session.close()


def open_before(connect: ConnectArgs, deadline: float, robot: int) -> zenoh.Session:
    """Opens the agent's session, retrying (0.1 s, doubling up to 1 s) until the monotonic
    ``deadline``: a client's open fails at once while its router (possibly the server itself) is
    not up yet (``link.rs`` ``open_before``)."""
    backoff, attempts = 0.1, 0
    while True:
        attempts += 1
        try:
            return connect.open(Role.AGENT)
        except Exception as e:  # zenoh raises its own ZError
            if time.monotonic() + backoff >= deadline:
                raise RuntimeError(
                    f"robot {robot}: no Zenoh session after {attempts} attempts; is the server "
                    f"(or its router) up at {connect.connect or 'the default endpoint'}?"
                ) from e
            if attempts == 1:
                log.info("robot %d: no router yet (%s); retrying", robot, e)
            time.sleep(backoff)
            backoff = min(2 * backoff, 1.0)


def run_is_over(status_json: bytes) -> bool:
    """Whether a ``<prefix>/status`` message says the run ended (``link.rs`` ``run_is_over``)."""
    try:
        state = json.loads(status_json).get("state")
    except (ValueError, AttributeError):
        return False
    return state in ("completed", "stopped", "failed")


class ServerGone:
    """Marker returned by :meth:`Link.recv` once the server's token is deleted or its status says
    the run is over."""


SERVER_GONE = ServerGone()


class Link:
    """Robot k attached to a server: the session, the subscriptions, the publishers and the
    agent's liveliness token, declared in the order of the module docs."""

    def __init__(self, robot: int, connect: ConnectArgs, wait_server_secs: float = 30.0):
        self.robot = robot
        self.prefix = connect.prefix
        self.frame_id = f"robot_{robot}"
        self._queue: queue.SimpleQueue[bytes | ServerGone] = queue.SimpleQueue()
        deadline = time.monotonic() + wait_server_secs
        self.session = open_before(connect, deadline, robot)
        try:
            server = keys.server_token(self.prefix)
            log.info("robot %d: waiting for the server (%s)", robot, server)
            wait_for_token(self.session, server, max(deadline - time.monotonic(), 0.0))
            put = self._queue.put
            self._obs_sub = self.session.declare_subscriber(
                keys.obs(self.prefix, robot), direct(lambda sample: put(sample.payload.to_bytes()))
            )

            def on_server(sample: zenoh.Sample) -> None:
                if sample.kind == zenoh.SampleKind.DELETE:
                    put(SERVER_GONE)

            self._server_sub = self.session.liveliness().declare_subscriber(
                server, direct(on_server)
            )

            def on_status(sample: zenoh.Sample) -> None:
                if run_is_over(sample.payload.to_bytes()):
                    put(SERVER_GONE)

            self._status_sub = self.session.declare_subscriber(
                keys.status(self.prefix), direct(on_status)
            )
            self._cmd_pub = declare_publisher(self.session, keys.cmd_vel(self.prefix, robot))
            self._telemetry_pub = declare_publisher(
                self.session, keys.telemetry(self.prefix, robot)
            )
            token = self.session.liveliness().declare_token(keys.agent_token(self.prefix, robot))
        except BaseException:
            self.session.close()
            raise
        # Closes the session once: by close(), when the link is collected, or at exit.
        self._finalizer = weakref.finalize(self, _release, token, self.session)
        log.info("robot %d: attached", robot)

    def recv(self, timeout_secs: float) -> bytes | ServerGone | None:
        """The next observation's bytes, :data:`SERVER_GONE`, or None after ``timeout_secs``."""
        try:
            return self._queue.get(timeout=timeout_secs)
        except queue.Empty:
            return None

    def send(self, obs: Observation, action: Action, telemetry: bytes | None = None) -> bytes:
        """Publishes the telemetry (if any), then the command answering ``obs``; returns the
        command's bytes (for answering a re-sent observation)."""
        if telemetry is not None:
            self._telemetry_pub.put(telemetry)
        cmd = encode_cmd_vel(obs.stamp, self.frame_id, action.linear_mps, action.angular_radps)
        self._cmd_pub.put(cmd)
        return cmd

    def resend(self, cmd: bytes) -> None:
        """Publishes an already sent command again."""
        self._cmd_pub.put(cmd)

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` (or the finalizer) has run."""
        return not self._finalizer.alive

    def close(self) -> None:
        """Withdraws the agent's token and closes the session (idempotent; also done when the
        link is garbage collected or the interpreter exits)."""
        self._finalizer()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run(opts: LinkOptions, policy: Policy) -> LinkStats:
    """Runs ``policy`` for robot ``opts.robot`` until the server's liveliness token disappears
    (the server finished or stopped). Waits at most ``opts.wait_server_secs`` for the server."""
    robot = opts.robot
    stats = LinkStats()
    with Link(robot, opts.connect, opts.wait_server_secs) as link:
        last: tuple[int, bytes] | None = None
        while True:
            item = link.recv(1.0)
            if item is None:
                continue
            if isinstance(item, ServerGone):
                break
            try:
                obs = Observation.decode(item)
            except ValueError as e:
                stats.undecodable += 1
                log.warning("robot %d: undecodable observation dropped: %s", robot, e)
                continue
            if last is not None and last[0] == obs.tick:
                stats.repeats += 1
                link.resend(last[1])
                continue
            try:
                decision = policy.decide(obs)
            except BaseException:
                log.error("robot %d: decision at tick %d failed", robot, obs.tick)
                policy.finish()  # keep the records made so far
                raise
            cmd = link.send(obs, decision.action, decision.telemetry)
            stats.decisions += 1
            last = (obs.tick, cmd)
        log.info(
            "robot %d: server gone; %d decisions, %d repeats, %d undecodable",
            robot,
            stats.decisions,
            stats.repeats,
            stats.undecodable,
        )
    policy.finish()
    return stats
