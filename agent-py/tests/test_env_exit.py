"""A script that uses ``RobotEnv`` and then raises, is interrupted (SIGINT) or simply ends without
``close()`` exits at once, and the server sees its agent leave.

One real ``arena serve --robots 2`` (robot 0: a Rust agent), and each script, a real Python
process, drives robot 1 for a few ticks and stops in its own way. For each: the script says when
it has stepped, the server lists robot 1 as ``attached`` (``control/info``), the script exits by
itself within :data:`EXIT_SECS` with the exit status of its ending (1, killed by SIGINT, 0), and
``attached`` no longer lists robot 1. Then this test attaches robot 1 again and runs the server to
its end, which it reaches with every tick recorded: nobody waited for an agent timeout.
"""

from __future__ import annotations

import json
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import zenoh
from arena_agent import keys
from arena_agent.env import RobotEnv
from arena_agent.transport import ConnectArgs, Role
from harness import PYTHON, endpoint, free_port, read_csv, rust_agent, serve

TICKS = 300
STEPS = 10
"""Ticks each script steps before it stops."""
EXIT_SECS = 5.0
"""How long a script may take to exit once it stopped (it took seconds of hanging before)."""

SCRIPT = textwrap.dedent(
    """
    import os, sys, time
    from arena_agent.env import RobotEnv
    from arena_agent.transport import ConnectArgs, Role

    ending, ep = sys.argv[1], sys.argv[2]
    env = RobotEnv(robot=1, connect=ConnectArgs.loopback(Role.AGENT, ep), wait_server_secs=20)
    env.reset()
    for i in range({steps}):
        env.step(i % 3)
    print("stepped", flush=True)
    if ending == "raise":
        raise RuntimeError("user code failed mid-episode")
    if ending == "sigint":
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:  # an episode that goes on until Ctrl-C
            env.step(1)
            time.sleep(0.01)
        sys.exit(3)  # not interrupted: the test fails on this status
    # "end": the script just ends, without env.close()
    """
).format(steps=STEPS)


def attached(session: zenoh.Session) -> list[int]:
    """The robots the server lists as attached (``control/info``; one bounded query)."""
    for reply in session.get(keys.control("arena", "info"), timeout=5.0):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())["attached"]
    raise TimeoutError("no reply to control/info within 5 s")


def wait_attached(session: zenoh.Session, robot: int, want: bool, secs: float) -> None:
    """Waits (bounded) until ``robot`` is (or is no longer) attached."""
    deadline = time.monotonic() + secs
    while (robot in attached(session)) != want:
        if time.monotonic() > deadline:
            raise AssertionError(
                f"robot {robot} still {'not ' if want else ''}attached after {secs} s"
            )
        time.sleep(0.05)


def run_script(
    script: Path, ending: str, ep: str, session: zenoh.Session, log: Path
) -> tuple[int, float]:
    """Runs the script to its ending; returns its exit status and the seconds it took to exit
    after it stopped stepping. The process is killed by its PID if anything fails."""
    with open(log, "wb") as out:
        p = subprocess.Popen(
            [PYTHON, str(script), ending, ep],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=out,
            # SIGINT as a terminal gives it, whatever this suite was started from: a shell runs
            # background jobs (`cmd &`) with SIGINT ignored, a child inherits that, and Python
            # then installs no KeyboardInterrupt handler (the `sigint` ending failed that way).
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
    try:
        assert p.stdout is not None
        ready, _, _ = select.select([p.stdout], [], [], 30.0)
        assert ready, f"{ending}: did not step within 30 s:\n{log.read_text()}"
        line = p.stdout.readline()
        assert line == b"stepped\n", f"{ending}: {line!r}\n{log.read_text()}"
        stopped = time.monotonic()
        if ending == "sigint":
            wait_attached(session, 1, True, 5.0)  # still in its episode
            p.send_signal(signal.SIGINT)
        try:
            code = p.wait(timeout=EXIT_SECS)
        except subprocess.TimeoutExpired:
            raise AssertionError(
                f"{ending}: still running {EXIT_SECS} s after it stopped:\n{log.read_text()}"
            ) from None
        return code, time.monotonic() - stopped
    finally:
        if p.poll() is None:
            p.kill()  # SIGKILL to this PID only
            p.wait(timeout=10)
        p.stdout.close()


def test_scripts_exit_and_the_server_sees_the_agent_leave(procs, tmp_path: Path) -> None:
    ep = endpoint(free_port())
    server = serve(ep, tmp_path / "run", TICKS, 7, tmp_path / "serve.log", "--robots", 2)
    procs.append(server)
    procs.append(rust_agent(0, ep, tmp_path / "agent0.log", "--policy", "random", "--seed", "1"))
    script = tmp_path / "script.py"
    script.write_text(SCRIPT)
    session = ConnectArgs.loopback(Role.AGENT, ep).open(Role.AGENT)
    try:
        expected = {"raise": 1, "sigint": -signal.SIGINT, "end": 0}
        for ending, status in expected.items():
            log = tmp_path / f"{ending}.log"
            code, secs = run_script(script, ending, ep, session, log)
            print(f"{ending}: exited with {code} {secs:.2f} s after it stopped", file=sys.stderr)
            assert code == status, f"{ending}: exit status {code}:\n{log.read_text()}"
            if ending == "raise":
                assert "user code failed mid-episode" in log.read_text()
            wait_attached(session, 1, False, 5.0)
        # Robot 1 is free again: attach and step to the end of the run.
        env = RobotEnv(robot=1, connect=ConnectArgs.loopback(Role.AGENT, ep), wait_server_secs=20)
        try:
            env.reset()
            for i in range(TICKS + 5):
                *_, truncated, _ = env.step(i % 3)
                if truncated:
                    break
            else:
                pytest.fail("the run did not end")
        finally:
            env.close()
            env.close()  # idempotent
    finally:
        session.close()
    assert server.wait(30) == 0, server.log_text()
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["ticks_completed"] == TICKS
    assert len([r for r in read_csv(tmp_path / "run" / "ticks.csv") if r["robot"] == "1"]) == TICKS
    log = server.log_text()
    assert log.count("agent of robot 1 left") >= 3, log
