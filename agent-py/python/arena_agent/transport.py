"""Zenoh session set-up, with the rules of the Rust ``arena-transport`` crate.

The same connection flags as every Arena binary (``--mode``, ``--listen``, ``--connect``,
``--zenoh-config``, ``--cfg``, ``--prefix``) become a :class:`zenoh.Config` in layers: an
optional JSON5 file, then the flags, then ``--cfg KEY:VALUE`` overrides. Whatever the layers
say, every session opened here has multicast scouting **off** and never listens on all
interfaces (``0.0.0.0``/``[::]`` is an error). Agents connect to ``tcp/127.0.0.1:7447`` and
listen nowhere unless told otherwise; ``transport/unicast/lowlatency = true`` with
``transport/unicast/qos/enabled = false`` is applied unless the file set it.

A session whose link breaks is re-connected by Zenoh itself (its closed session's ``connect``
endpoints are retried with ``connect/retry`` for as long as it is open, in every mode): the only
setting applied for it is the agents' ``connect/retry``; the lease stays Zenoh's 10 s
(``transport/src/lib.rs`` says more).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from enum import Enum

import zenoh

from arena_agent._native import DEFAULT_PREFIX, validate_prefix

log = logging.getLogger("arena_agent")

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""The endpoint the server listens on and agents connect to by default."""

MODES = ("peer", "client", "router")


class Role(Enum):
    """What a process does on the network, which decides its default endpoints."""

    SERVER = "server"
    """Listens on :data:`DEFAULT_ENDPOINT` unless told otherwise."""
    AGENT = "agent"
    """Connects to :data:`DEFAULT_ENDPOINT` unless told otherwise and listens nowhere."""


@dataclass
class ConnectArgs:
    """Connection flags shared by ``arena``, ``arena-agent`` and this agent."""

    mode: str | None = None
    """Zenoh mode: peer (default), client or router."""
    listen: list[str] = field(default_factory=list)
    """Endpoints to listen on. Default: a server listens on tcp/127.0.0.1:7447, an agent nowhere."""
    connect: list[str] = field(default_factory=list)
    """Endpoints to connect to. Default: an agent connects to tcp/127.0.0.1:7447."""
    zenoh_config: str | None = None
    """A Zenoh JSON5 configuration file, applied before the flags."""
    cfg: list[str] = field(default_factory=list)
    """Extra configuration as ``KEY:JSON5_VALUE``, applied last."""
    prefix: str = DEFAULT_PREFIX
    """Key prefix of the arena."""

    @staticmethod
    def loopback(role: Role, endpoint: str) -> ConnectArgs:
        """Arguments for a process of ``role`` that talks to ``endpoint``."""
        if role is Role.SERVER:
            return ConnectArgs(listen=[endpoint])
        return ConnectArgs(connect=[endpoint])

    def to_cli_args(self) -> list[str]:
        """The flags as command-line arguments (for a child process)."""
        out: list[str] = []
        if self.mode is not None:
            out += ["--mode", self.mode]
        for e in self.listen:
            out += ["--listen", e]
        for e in self.connect:
            out += ["--connect", e]
        if self.zenoh_config is not None:
            out += ["--zenoh-config", self.zenoh_config]
        for c in self.cfg:
            out += ["--cfg", c]
        return out + ["--prefix", self.prefix]

    def to_config(self, role: Role) -> zenoh.Config:
        """The Zenoh configuration of a process of ``role`` (see the module docs)."""
        try:
            validate_prefix(self.prefix)
        except ValueError as e:
            raise ValueError(f"invalid --prefix {self.prefix!r}: {e}") from None
        if self.mode is not None and self.mode not in MODES:
            raise ValueError(f"unknown --mode {self.mode!r}: expected one of {MODES}")
        pristine = zenoh.Config()
        config = (
            zenoh.Config.from_file(self.zenoh_config)
            if self.zenoh_config is not None
            else zenoh.Config()
        )

        def unchanged(key: str) -> bool:
            return _get(config, key) == _get(pristine, key)

        if self.mode is not None:
            config.insert_json5("mode", json.dumps(self.mode))
        if role is Role.SERVER and self.mode == "client":
            # A server that is a client of a router reaches its agents through it.
            default_listen, default_connect = [], []
        elif role is Role.SERVER:
            default_listen, default_connect = [DEFAULT_ENDPOINT], []
        else:
            default_listen, default_connect = [], [DEFAULT_ENDPOINT]
        listen = list(self.listen) or default_listen
        connect = list(self.connect) or default_connect
        if self.listen or unchanged("listen/endpoints"):
            config.insert_json5("listen/endpoints", json.dumps(listen))
        if self.connect or unchanged("connect/endpoints"):
            config.insert_json5("connect/endpoints", json.dumps(connect))
        if role is Role.AGENT and unchanged("connect/retry"):
            # An agent started before its server should notice the server within a second.
            config.insert_json5(
                "connect/retry",
                "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
            )
        if unchanged("transport/unicast/lowlatency"):
            config.insert_json5("transport/unicast/lowlatency", "true")
            config.insert_json5("transport/unicast/qos/enabled", "false")
        if unchanged("scouting/gossip/enabled"):
            # Explicit endpoints discover nothing by gossip, and zenoh 1.10's gossip can
            # deadlock a low-latency session when many peers join at once (transport/src/lib.rs).
            config.insert_json5("scouting/gossip/enabled", "false")
        for item in self.cfg:
            key, sep, value = item.partition(":")
            if not sep:
                raise ValueError(f"--cfg expects KEY:VALUE, got {item!r}")
            config.insert_json5(key, value)
        # The safety rules come last so that no layer can undo them.
        config.insert_json5("scouting/multicast/enabled", "false")
        _check_no_wildcard_listen(config)
        return config

    def open(self, role: Role) -> zenoh.Session:
        """Opens a session of ``role`` with :meth:`to_config`."""
        return zenoh.open(self.to_config(role))


def _get(config: zenoh.Config, key: str) -> str | None:
    try:
        return str(config.get_json(key))
    except zenoh.ZError:  # an absent key reads as None, as in the Rust crate
        return None


def _check_no_wildcard_listen(config: zenoh.Config) -> None:
    endpoints = _get(config, "listen/endpoints") or ""
    for bad in ("0.0.0.0", "[::]", "//:"):
        if bad in endpoints:
            raise ValueError(
                f"refusing to listen on all interfaces ({endpoints}): give explicit addresses, "
                f"e.g. --listen {DEFAULT_ENDPOINT}"
            )


def declare_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A publisher with the settings lockstep needs: Block congestion control (a dropped
    message would stall the lockstep loop) and express (no batching delay)."""
    return session.declare_publisher(
        key, congestion_control=zenoh.CongestionControl.BLOCK, express=True
    )


def token_alive(session: zenoh.Session, key: str, timeout_secs: float = 0.5) -> bool:
    """Whether a liveliness token matching ``key`` is alive (one bounded query)."""
    alive = False
    for reply in session.liveliness().get(key, timeout=timeout_secs):
        if reply.ok is not None:
            alive = True
    return alive


def wait_for_token(session: zenoh.Session, key: str, timeout_secs: float) -> None:
    """Waits until a liveliness token matching ``key`` is alive, for at most ``timeout_secs``,
    logging every few seconds; raises :class:`TimeoutError` naming the key when the time is up."""
    start = time.monotonic()
    next_report = 2.0
    while True:
        if token_alive(session, key):
            return
        waited = time.monotonic() - start
        if waited >= timeout_secs:
            raise TimeoutError(f"gave up after {waited:.1f} s waiting for {key}")
        if waited >= next_report:
            log.info("still waiting for %s (%.0f s)", key, waited)
            next_report += 5.0
        time.sleep(0.1)
