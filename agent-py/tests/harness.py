"""Helpers of the Python agent's tests: the workspace's binaries, free loopback ports, processes
killed by their PID, bounded waits, and a scripted stand-in for the server that replays recorded
observations to a real agent process over Zenoh (on loopback, multicast scouting off).
"""

from __future__ import annotations

import json
import os
import queue
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
from arena_agent import keys
from arena_agent._native import decode_to_json
from arena_agent.serve import serve_command
from arena_agent.transport import ConnectArgs, Role, declare_publisher, wait_for_token

ROOT = Path(__file__).resolve().parents[2]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
PYTHON = sys.executable


def binary(name: str) -> Path:
    """A release binary of the workspace (``cargo build --release --workspace`` makes them)."""
    path = TARGET / "release" / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: run `cargo build --release --workspace`")
    return path


def free_port() -> int:
    """A free TCP port on 127.0.0.1 (bound then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class Proc:
    """A child process writing to a log file, killed by its PID by :meth:`kill` (tests call it
    in a ``finally`` or through the ``procs`` fixture)."""

    def __init__(self, name: str, args: list[str], log: Path, env: dict | None = None):
        self.name = name
        self.log = log
        self._file = open(log, "wb")  # noqa: SIM115 - closed in kill()/wait()
        full_env = {**os.environ, "RUST_LOG": "info,zenoh=warn", **(env or {})}
        self.popen = subprocess.Popen(
            [str(a) for a in args],
            stdin=subprocess.DEVNULL,
            stdout=self._file,
            stderr=subprocess.STDOUT,
            env=full_env,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    def wait(self, timeout_secs: float) -> int:
        """The exit code; raises ``TimeoutError`` (with the log) if still running after the
        timeout."""
        try:
            code = self.popen.wait(timeout=timeout_secs)
        except subprocess.TimeoutExpired:
            raise TimeoutError(
                f"{self.name} still running after {timeout_secs} s:\n{self.log_text()}"
            ) from None
        self._file.close()
        return code

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()  # SIGKILL to this PID only
            self.popen.wait(timeout=10)
        self._file.close()

    def log_text(self) -> str:
        if not self._file.closed:
            self._file.flush()
        return self.log.read_text(errors="replace")


def agent_args(robot: int, ep: str, *extra: object) -> list[str]:
    return ["--robot", str(robot), "--connect", ep, "--wait-server-secs", "20", *map(str, extra)]


def rust_agent(robot: int, ep: str, log: Path, *extra: object) -> Proc:
    return Proc(f"arena-agent {robot}", [binary("arena-agent"), *agent_args(robot, ep, *extra)], log)


def python_agent(robot: int, ep: str, log: Path, *extra: object) -> Proc:
    return Proc(
        f"python agent {robot}",
        [PYTHON, "-m", "arena_agent", "run", *agent_args(robot, ep, *extra)],
        log,
    )


def serve(ep: str, out: Path, ticks: int, seed: int, log: Path, *extra: object) -> Proc:
    """``arena serve`` as ``LocalServer`` starts it (``arena_agent.serve.serve_command``)."""
    args = serve_command(listen=ep, out_dir=out, ticks=ticks, seed=seed, extra=extra,
                         program=binary("arena"))
    return Proc("arena serve", args, log)


def record_observations(d: Path, ticks: int, seed: int = 1) -> list[bytes]:
    """The observations robot 1 receives in a live lockstep run (real ``arena serve`` with world
    seed ``seed``; robot 0: a Rust agent, random; robot 1: ``RandomTurns`` in this process),
    CDR bytes in tick order. Lockstep and seeded: the same bytes every time."""
    from arena_agent import Observation
    from arena_agent.link import Link
    from arena_agent.scripted import RandomTurns

    ep = endpoint(free_port())
    procs = [serve(ep, d / "rec", ticks, seed, d / "rec.log"),
             rust_agent(0, ep, d / "rec0.log", "--policy", "random", "--seed", "1")]
    try:
        policy, out, last = RandomTurns(0.25, 2), [], None
        with Link(1, ConnectArgs.loopback(Role.AGENT, ep), 20) as link:
            while True:
                item = link.recv(30)
                if item is None:
                    raise TimeoutError("no observation within 30 s")
                if not isinstance(item, bytes):
                    break
                obs = Observation.decode(item)
                if last is not None and last[0] == obs.tick:
                    link.resend(last[1])
                    continue
                out.append(item)
                last = (obs.tick, link.send(obs, policy.decide(obs).action))
        for p in procs:
            assert p.wait(30) == 0, f"{p.name} failed:\n{p.log_text()}"
        return out
    finally:
        for p in procs:
            p.kill()


def read_csv(path: Path) -> list[dict[str, str]]:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    return [dict(zip(header, line.split(","), strict=True)) for line in lines[1:]]


@dataclass
class Reply:
    """What an agent answered to one observation."""

    cmd: dict
    telemetry: dict | None


@dataclass
class FakeServer:
    """Plays the server's part for one robot: holds the server's liveliness token, publishes the
    observations it is given and collects each answer (telemetry first, then ``cmd_vel``)."""

    ep: str
    robot: int
    prefix: str = "arena"
    session: zenoh.Session = field(init=False)

    def __post_init__(self) -> None:
        self.session = ConnectArgs.loopback(Role.SERVER, self.ep).open(Role.SERVER)
        self._cmds: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self._telemetry: dict[int, dict] = {}
        self._subs = [
            self.session.declare_subscriber(
                keys.cmd_vel(self.prefix, self.robot),
                lambda s: self._cmds.put(s.payload.to_bytes()),
            ),
            self.session.declare_subscriber(
                keys.telemetry(self.prefix, self.robot), self._on_telemetry
            ),
        ]
        self._obs_pub = declare_publisher(self.session, keys.obs(self.prefix, self.robot))
        self._status_pub = declare_publisher(self.session, keys.status(self.prefix))
        self._token: zenoh.LivelinessToken | None = self.session.liveliness().declare_token(
            keys.server_token(self.prefix)
        )

    def _on_telemetry(self, sample: zenoh.Sample) -> None:
        t = json.loads(sample.payload.to_bytes())
        self._telemetry[t["tick"]] = t

    def wait_agent(self, timeout_secs: float = 20.0) -> None:
        wait_for_token(self.session, keys.agent_token(self.prefix, self.robot), timeout_secs)

    def step(self, obs: bytes, timeout_secs: float = 20.0) -> Reply:
        """Publishes ``obs`` and waits for the command stamped like it."""
        from arena_agent import Observation

        decoded = Observation.decode(obs)
        tick, stamp = decoded.tick, decoded.stamp
        self._obs_pub.put(obs)
        deadline = time.monotonic() + timeout_secs
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no command for tick {tick} within {timeout_secs} s")
            try:
                raw = self._cmds.get(timeout=left)
            except queue.Empty:
                continue
            cmd = json.loads(decode_to_json("geometry_msgs/msg/TwistStamped", raw))
            got = cmd["header"]["stamp"]
            if (got["sec"], got["nanosec"]) == stamp:
                telemetry = self._telemetry.get(tick)
                if telemetry is None:  # published before the command: at most a moment late
                    time.sleep(0.05)
                    telemetry = self._telemetry.get(tick)
                return Reply(cmd, telemetry)

    def close(self) -> None:
        """Says the run is over (the agent then leaves, as from a real server), withdraws the
        server's token and closes the session."""
        if self._token is not None:
            self._status_pub.put(json.dumps({"tick": 0, "state": "completed"}))
            self._token.undeclare()
            self._token = None
            time.sleep(0.2)
            self.session.close()


def replay(agent: Proc, ep: str, robot: int, observations: list[bytes]) -> list[Reply]:
    """Replays ``observations`` (CDR bytes of consecutive ticks) to ``agent`` (started on ``ep``)
    and returns its answers; waits (bounded) for the agent to exit when the run is over."""
    server = FakeServer(ep, robot)
    try:
        server.wait_agent()
        replies = [server.step(raw) for raw in observations]
    finally:
        server.close()
    code = agent.wait(60)
    assert code == 0, f"{agent.name} failed:\n{agent.log_text()}"
    return replies
