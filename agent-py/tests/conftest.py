"""Shared fixtures: one short live run (real ``arena serve``, a Rust agent as robot 0, a Python
agent as robot 1 whose received observations are kept) that several tests replay or train on."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch
from arena_agent import Observation
from arena_agent.learner import Learner, LearnerConfig
from arena_agent.link import Link
from arena_agent.models import set_threads
from arena_agent.transport import ConnectArgs, Role
from harness import Proc, endpoint, free_port, rust_agent, serve

LIVE_TICKS = 300

set_threads(1)


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    """Processes a test starts; every one still running at the end is killed by its PID."""
    started: list[Proc] = []
    yield started
    for p in started:
        p.kill()


@dataclass
class LiveRun:
    dir: Path
    observations: list[bytes]
    """Every observation robot 1 received, CDR bytes, in tick order."""
    rust_history: Path
    """Robot 0's history, recorded by the Rust agent."""
    python_history: Path
    """Robot 1's history, recorded by the Python agent."""
    python_dqn: Path
    """Robot 1's DQN at the end of the run, trained by the Python agent (PyTorch)."""


@pytest.fixture(scope="session")
def live_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveRun]:
    d = tmp_path_factory.mktemp("live")
    ep = endpoint(free_port())
    procs = [serve(ep, d / "run", LIVE_TICKS, 5, d / "serve.log")]
    try:
        procs.append(
            rust_agent(0, ep, d / "agent0.log", "--policy", "dqn", "--seed", "1",
                       "--warmup-steps", "100", "--record", d / "rust_history.csv")
        )
        learner = Learner(
            LearnerConfig(seed=2, warmup_steps=100, record=d / "python_history.csv",
                          save_model=d / "python_dqn.safetensors")
        )
        observations: list[bytes] = []
        last: tuple[int, bytes] | None = None
        with Link(1, ConnectArgs.loopback(Role.AGENT, ep), wait_server_secs=20) as link:
            while True:
                item = link.recv(30.0)
                assert item is not None, "no observation within 30 s"
                if not isinstance(item, bytes):
                    break  # the server finished
                obs = Observation.decode(item)
                if last is not None and last[0] == obs.tick:
                    link.resend(last[1])  # a re-sent tick, already decided
                    continue
                observations.append(item)
                decision = learner.decide(obs)
                last = (obs.tick, link.send(obs, decision.action, decision.telemetry))
        learner.finish()
        for p in procs:
            assert p.wait(30) == 0, f"{p.name} failed:\n{p.log_text()}"
        assert len(observations) == LIVE_TICKS
        torch.manual_seed(0)
        yield LiveRun(d / "run", observations, d / "rust_history.csv", d / "python_history.csv",
                      d / "python_dqn.safetensors")
    finally:
        for p in procs:
            p.kill()
