"""A local ``arena serve`` for Python programs: started on a free loopback port, stopped (by its
PID, with Ctrl-C's signal, so its records are complete) when done; optionally with Rust agents
(``arena-agent`` processes) driving some of its robots.

    with LocalServer(robots=2, seed=0, episode_ticks=200, agents={1: "random"}) as server:
        env = RobotEnv(robot=0, connect=server.connect)   # robot 1 is driven by arena-agent

The executables are found by :func:`arena_agent.binaries.find`.
"""

from __future__ import annotations

import json
import signal
import subprocess
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

from arena_agent import binaries
from arena_agent._native import derive_seed, read_serve_ready
from arena_agent.transport import ConnectArgs

#: The most a started server may take to say where it listens.
START_SECS = 30.0


def agent_seed(seed: int, robot: int) -> int:
    """The seed of robot ``robot``'s agent under run seed ``seed``: ``derive_seed(seed, "agent",
    robot)``, as ``arena run`` seeds its agents (``arena_runner::run::agent_seed``)."""
    return derive_seed(seed, "agent", robot)


def serve_command(*, listen: str, out_dir: Path, ticks: int, seed: int,
                  robots: int | None = None, ready_file: Path | None = None,
                  extra: Sequence[object] = (), program: Path | None = None) -> list[str]:
    """The command line of ``arena serve`` as Python starts it — :class:`LocalServer` and the
    test harness alike: listening on ``listen`` (a loopback endpoint), records in ``out_dir``,
    ``ticks`` ticks of world seed ``seed``; ``ready_file``: where it says it listens
    (``--ready-file``); ``extra``: more flags; ``program``: the ``arena`` executable (default
    :func:`arena_agent.binaries.find`)."""
    args = [str(program or binaries.find("arena")), "serve", "--listen", listen, "--ticks",
            str(ticks), "--seed", str(seed), "--out", str(out_dir)]
    if robots is not None:
        args += ["--robots", str(robots)]
    if ready_file is not None:
        args += ["--ready-file", str(ready_file)]
    return args + [str(a) for a in extra]


class LocalServer:
    """A lockstep ``arena serve`` of ``robots`` robots on ``tcp/127.0.0.1:<free port>``.

    ``out_dir``: its records (default: a temporary directory, removed by :meth:`stop`);
    ``episode_ticks``: fixed-length episodes (``--episode-ticks``); ``agents``: robots driven
    by an ``arena-agent`` process of the given policy (``random``, ``straight``, ``avoid``,
    ``dqn``), seeded as ``arena run`` seeds its agents (:func:`agent_seed`); ``agent_args``: more
    flags of every such ``arena-agent`` (e.g. ``("--turn-radps", "0.5")``); ``extra_args``: more
    flags of ``arena serve``. The server says where it listens through its ready file
    (``arena serve --ready-file``), never through its log.
    :attr:`connect` is what a client passes to reach it."""

    def __init__(
        self,
        robots: int = 2,
        seed: int = 0,
        *,
        ticks: int = 10_000_000,
        episode_ticks: int | None = None,
        out_dir: Path | None = None,
        agents: dict[int, str] | None = None,
        agent_args: tuple[str, ...] = (),
        extra_args: tuple[str, ...] = (),
    ):
        self.agents: list[subprocess.Popen[bytes]] = []
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if out_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="arena-serve-")
            out_dir = Path(self._tmp.name) / "run"
        self.out_dir = out_dir
        out_dir.parent.mkdir(parents=True, exist_ok=True)
        self.log_path = out_dir.parent / f"{out_dir.name}.serve.log"
        self.ready_path = out_dir.parent / f"{out_dir.name}.ready.json"
        self.ready_path.unlink(missing_ok=True)
        flags = ["--no-mcap", *extra_args]
        if episode_ticks is not None:
            flags += ["--episode-ticks", str(episode_ticks)]
        args = serve_command(listen="tcp/127.0.0.1:0", out_dir=out_dir, ticks=ticks, seed=seed,
                             robots=robots, ready_file=self.ready_path, extra=flags)
        self._log = open(self.log_path, "wb")
        self.process: subprocess.Popen[bytes] | None = subprocess.Popen(
            args, stdout=self._log, stderr=subprocess.STDOUT)
        endpoint = self._endpoint()
        self.connect = ConnectArgs(connect=[endpoint])
        for robot, policy in sorted((agents or {}).items()):
            self.agents.append(subprocess.Popen(
                [str(binaries.find("arena-agent")), "--robot", str(robot), "--policy", policy,
                 "--seed", str(agent_seed(seed, robot)), "--connect", endpoint, *agent_args],
                stdout=self._log, stderr=subprocess.STDOUT))

    def _endpoint(self) -> str:
        """The endpoint of the server's ready file, once it is written (bounded by
        :data:`START_SECS`; a server that exits first is an error with its log)."""
        deadline = time.monotonic() + START_SECS
        while time.monotonic() < deadline:
            ready = read_serve_ready(self.ready_path)
            if ready is not None:
                return str(json.loads(ready)["endpoints"][0])
            if self.process is not None and self.process.poll() is not None:
                break
            time.sleep(0.02)
        self.stop()
        text = self.log_path.read_text(errors="replace") if self.log_path.exists() else ""
        raise RuntimeError(f"arena serve did not start ({self.log_path}):\n{text[-2000:]}")

    def stop(self, timeout_secs: float = 10.0) -> None:
        """Stops the server (SIGINT, then SIGKILL after ``timeout_secs``) and the agents it
        started (which leave when the server's final status says so, else are killed), and
        removes a temporary records directory. Idempotent."""
        if self.process is not None:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                try:
                    self.process.wait(timeout=timeout_secs)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait(timeout=timeout_secs)
            self.process = None
            for agent in self.agents:
                try:
                    agent.wait(timeout=timeout_secs)
                except subprocess.TimeoutExpired:
                    agent.kill()
                    agent.wait(timeout=timeout_secs)
            self.agents = []
            self._log.close()
            self.ready_path.unlink(missing_ok=True)
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> LocalServer:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def __del__(self) -> None:
        try:
            self.stop()
        except Exception:
            pass
