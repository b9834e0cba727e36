"""The agent's Zenoh client loop, as ``agent-rs/src/link.rs`` runs it.

Subscribe to robot k's observations, answer each with a ``cmd_vel`` stamped like the
observation it answers, and leave when the server's status says the run is over:

* wait (bounded) for the server's token ``<prefix>/server``;
* declare the observation subscriber **before** the agent's token ``<prefix>/robot_<k>/agent``:
  the server re-sends the current tick when it sees the token, and declarations arrive in order,
  so that observation cannot be missed;
* publish tick n's telemetry before tick n's command, on the same session (the server records
  tick n when it has every tick-n command);
* answer a re-sent observation of a tick already decided with the same command, never deciding
  (or training) twice;
* when the server's token goes away before the run is over, wait for it to come back, for at
  most ``wait_server_secs``, and go on where it was.

The last point is how a broken link is survived (a dropped TCP connection, a lease expired while a
cable was out): Zenoh re-connects a session to its ``connect`` endpoints by itself (``connect/retry``:
every 0.1 s, doubling up to 1 s, for as long as the session is open, peer and client alike), and on
the new transport each side declares its subscribers before its tokens, so the server's "token
seen: re-send the current tick" holds as on the first attach. The server matches commands to ticks
by their stamp, so a command lost in the gap is re-sent when the tick is, and a late or duplicate
one changes nothing. Only a server that does not come back within ``wait_server_secs`` (it was
killed, say) ends the link without a final status (``agent-rs/src/link.rs`` says the same).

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
from typing import Any, Protocol

import numpy as np
import zenoh
from zenoh.handlers import Callback

from arena_agent import keys
from arena_agent._native import Observation, encode_cmd_vel, state_is_over, status_state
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
    server_losses: int = 0
    """Times the server's token went away before the run was over, each waited for."""


@dataclass
class LinkOptions:
    """How to attach an agent."""

    robot: int
    """The robot this agent drives."""
    connect: ConnectArgs = field(default_factory=ConnectArgs)
    """Zenoh connection flags."""
    wait_server_secs: float = 30.0
    """How long to wait for the server to appear before giving up, at the start and again
    whenever its token goes away before the run is over."""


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


def parse_status(status_json: bytes) -> dict[str, Any] | None:
    """A ``<prefix>/status`` message as a dict, or None if it is not a JSON object."""
    try:
        status = json.loads(status_json)
    except ValueError:
        return None
    return status if isinstance(status, dict) else None


def status_is_over(status: dict[str, Any]) -> bool:
    """Whether a parsed status says the run ended (the protocol's ``RunState::is_over``, through
    the native module)."""
    state = status.get("state")
    return isinstance(state, str) and state_is_over(state)


def run_is_over(status_json: bytes) -> bool:
    """Whether a ``<prefix>/status`` message says the run ended (``RunState::of_status`` and
    ``is_over``, as ``link.rs`` ``run_is_over``)."""
    state = status_state(status_json)
    return state is not None and state_is_over(state)


class ServerGone:
    """Marker returned by :meth:`Link.recv` once the server's status says the run is over, or its
    token has been gone for ``wait_server_secs``."""


SERVER_GONE = ServerGone()


class _Token:
    """What the server-token watcher queues: the token appeared (``alive``) or went away."""

    def __init__(self, alive: bool):
        self.alive = alive


class LostServer:
    """The server's token while the run is not over: since when it has been gone, if it is
    (``link.rs`` ``LostServer``)."""

    def __init__(self) -> None:
        self.since: float | None = None
        self.count = 0
        """How many times it went away."""

    def token(self, alive: bool, robot: int, wait_server_secs: float) -> None:
        """The server's token appeared (``alive``) or went away."""
        if not alive and self.since is None:
            self.since = time.monotonic()
            self.count += 1
            log.warning(
                "robot %d: lost the server before the run was over; waiting up to %.0f s for it "
                "to come back", robot, wait_server_secs,
            )
        elif alive and self.since is not None:
            log.info("robot %d: the server is back after %.1f s; re-attached", robot,
                     time.monotonic() - self.since)
            self.since = None

    def given_up(self, wait_server_secs: float) -> bool:
        """Whether the server has been gone for longer than ``wait_server_secs``."""
        return self.since is not None and time.monotonic() - self.since > wait_server_secs


class Link:
    """Robot k attached to a server: the session, the subscriptions, the publishers and the
    agent's liveliness token, declared in the order of the module docs."""

    def __init__(self, robot: int, connect: ConnectArgs, wait_server_secs: float = 30.0):
        self.robot = robot
        self.prefix = connect.prefix
        self.frame_id = f"robot_{robot}"
        self.wait_server_secs = wait_server_secs
        self.lost = LostServer()
        """The server's token, watched by :meth:`recv` (``lost.count``: times it went away)."""
        self._over = False
        self.status: dict[str, Any] | None = None
        """The server's latest ``<prefix>/status`` (set by Zenoh's thread; None before one)."""
        self._queue: queue.SimpleQueue[bytes | ServerGone | _Token] = queue.SimpleQueue()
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
                put(_Token(sample.kind == zenoh.SampleKind.PUT))

            self._server_sub = self.session.liveliness().declare_subscriber(
                server, direct(on_server)
            )

            def on_status(sample: zenoh.Sample) -> None:
                status = parse_status(sample.payload.to_bytes())
                if status is not None:
                    self.status = status
                    if status_is_over(status):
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
        """The next observation's bytes, :data:`SERVER_GONE` (the run is over, or the server has
        been gone for ``wait_server_secs``: module docs), or None after ``timeout_secs``."""
        if self._over:
            return SERVER_GONE
        deadline = time.monotonic() + timeout_secs
        while True:
            left = deadline - time.monotonic()
            try:
                item = self._queue.get(timeout=max(0.0, min(left, 0.2)))
            except queue.Empty:
                item = None
            if isinstance(item, _Token):
                self.lost.token(item.alive, self.robot, self.wait_server_secs)
                continue
            if item is None and self.lost.given_up(self.wait_server_secs):
                item = SERVER_GONE
            if isinstance(item, ServerGone):
                self._over = True
                return item
            if item is not None or left <= 0:
                return item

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
    """Runs ``policy`` for robot ``opts.robot`` until the server's status says the run is over
    (the server finished or stopped), or its token has been gone for ``opts.wait_server_secs``
    (module docs). Waits at most ``opts.wait_server_secs`` for the server to appear."""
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
        stats.server_losses = link.lost.count
        why = "the server is gone" if link.lost.since is not None else "the run is over"
        log.info(
            "robot %d: %s; %d decisions, %d repeats, %d undecodable, %d server losses",
            robot,
            why,
            stats.decisions,
            stats.repeats,
            stats.undecodable,
            stats.server_losses,
        )
    policy.finish()
    return stats
