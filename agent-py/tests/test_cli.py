"""``python -m arena_agent`` takes exactly the options of ``arena-agent`` (so that ``arena run``
can start either with the same flags), with the same defaults where they are printed."""

from __future__ import annotations

import re
import subprocess

import pytest

from arena_agent.cli import make_policy, run_parser, train_parser
from harness import PYTHON, binary


def rust_options(*sub: str) -> set[str]:
    out = subprocess.run([binary("arena-agent"), *sub, "--help"], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    options = re.findall(r"^\s+(?:-\w, )?(--[a-z][a-z0-9-]*)", out, flags=re.MULTILINE)
    return set(options) - {"--help", "--version"}


def python_options(parser) -> set[str]:
    return {o for a in parser._actions for o in a.option_strings if o.startswith("--")} - {
        "--help"}


def test_run_options_are_the_rust_options() -> None:
    assert python_options(run_parser("x")) == rust_options()


def test_train_lstm_options_are_the_rust_options() -> None:
    assert python_options(train_parser("x")) == rust_options("train-lstm")


def test_defaults() -> None:
    a = run_parser("x").parse_args(["--robot", "3"])
    assert (a.policy, a.seed, a.speed_mps, a.anticipation, a.metric, a.k, a.pose_order) == (
        "random", 0, 0.25, "none", "euclidean", 1.0, "self_first")
    assert (a.warmup_steps, a.target_sync_steps, a.buffer_capacity, a.wait_server_secs) == (
        1000, 1000, 10_000, 30.0)
    assert (a.prefix, a.connect, a.listen) == ("arena", [], [])
    a = run_parser("x").parse_args(["--robot=1", "--connect", "tcp/127.0.0.1:1", "--connect=x",
                                    "--cfg", "a:1", "--k=0.5"])
    assert a.robot == 1 and a.connect == ["tcp/127.0.0.1:1", "x"] and a.k == 0.5
    t = train_parser("x").parse_args(["--data", "a.csv", "b.csv", "--out", "m.safetensors"])
    assert (t.epochs, t.batch_size, t.lr, t.weight_decay, t.val_fraction, t.seed) == (
        50, 32, 5e-4, 1e-5, 0.2, 0)


def test_bad_combinations_are_refused() -> None:
    with pytest.raises(SystemExit, match="needs --model"):
        make_policy(run_parser("x").parse_args(["--policy", "dqn", "--anticipation", "lstm"]))
    with pytest.raises(SystemExit, match="need --policy dqn"):
        make_policy(run_parser("x").parse_args(["--record", "x.csv"]))
    with pytest.raises(SystemExit, match="unknown --policy"):
        make_policy(run_parser("x").parse_args(["--policy", "greedy"]))
    out = subprocess.run([PYTHON, "-m", "arena_agent", "run", "--policy", "random"],
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode != 0 and "--robot K is required" in out.stderr


def test_agent_without_server_gives_up_in_time() -> None:
    out = subprocess.run(
        [PYTHON, "-m", "arena_agent", "--robot", "0", "--connect", "tcp/127.0.0.1:9",
         "--wait-server-secs", "1"], capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 1 and "gave up after" in out.stderr


def test_wildcard_listen_is_refused() -> None:
    out = subprocess.run(
        [PYTHON, "-m", "arena_agent", "--robot", "0", "--listen", "tcp/0.0.0.0:7447",
         "--wait-server-secs", "1"], capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 1 and "refusing to listen on all interfaces" in out.stderr


def test_only_a_final_status_ends_the_link() -> None:
    """link.rs `only_a_final_status_ends_the_link`."""
    from arena_agent.link import run_is_over

    for state in ("completed", "stopped", "failed"):
        assert run_is_over(f'{{"tick":3,"state":"{state}","waiting_for":[]}}'.encode())
    for text in ('{"tick":3,"state":"waiting"}', '{"state":"running"}', '{"state":"paused"}',
                 '{"state":7}', "[1]", "not json", ""):
        assert not run_is_over(text.encode()), text
