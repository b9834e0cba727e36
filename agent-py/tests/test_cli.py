"""``python -m arena_agent`` takes exactly the options of ``arena-agent`` (so that ``arena run``
can start either with the same flags), with the same defaults where they are printed, and for
the same flags both describe themselves (``--agent-record``) with the same options and
hyper-parameters."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import time
from pathlib import Path

import pytest
from arena_agent import SCHEMA_VERSION
from arena_agent.cli import MULTI_ROBOT_OPTIONS, SCHEMA, make_policy, run_parser, train_parser
from harness import PYTHON, ROOT, Proc, binary, free_port

NN_FIXTURES = ROOT / "agent-rs" / "nn" / "tests" / "fixtures"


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


def test_every_option_has_the_rust_default() -> None:
    """The defaults, types and repeatable flags of both parsers, read from Rust's own help:
    what `arena-agent --help` prints as `[default: …]` is the value Python's parser gives."""
    out = subprocess.run([binary("arena-agent"), "--help"], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    blocks = re.split(r"^\s{2,6}(?=--[a-z])", out, flags=re.MULTILINE)[1:]
    rust = {}
    for block in blocks:
        flag = block.split()[0]
        default = re.search(r"\[default: ([^\]]+)\]", block)
        if default:
            rust[flag] = default.group(1)
    parsed = vars(run_parser("x").parse_args([]))
    assert len(rust) >= 15 and "--robot" not in rust, rust
    for flag, default in rust.items():
        option = next(o for o in SCHEMA["run"]["options"] if o["flag"] == flag)
        value = parsed[option["name"]]
        assert value == type(value)(default), (flag, default, value)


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
        make_policy(argparse.Namespace(**{**vars(run_parser("x").parse_args([])),
                                          "policy": "greedy"}))
    out = subprocess.run([PYTHON, "-m", "arena_agent", "run", "--policy", "random"],
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode != 0 and "--robot K is required" in out.stderr
    # Several robots per process is the Rust agent's: refused with why.
    out = subprocess.run([PYTHON, "-m", "arena_agent", "run", "--robots", "0-1", "--run-seed",
                          "1"], capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode != 0 and "drives one robot per process" in out.stderr


@pytest.mark.parametrize(("flag", "value"), [
    ("--policy", "greedy"), ("--anticipation", "oracle"), ("--metric", "cosine"),
    ("--pose-order", "random"), ("--mode", "mesh"),
])
def test_a_value_outside_the_choices_is_refused_by_both_parsers(flag, value) -> None:
    """The choices come from the schema: both command lines refuse the value before anything
    starts, and both name the allowed ones."""
    choices = next(o["choices"] for o in SCHEMA["run"]["options"] if o["flag"] == flag)
    for command in ([binary("arena-agent")], [PYTHON, "-m", "arena_agent", "run"]):
        out = subprocess.run([*command, "--robot", "1", flag, value],
                             capture_output=True, text=True, timeout=60, check=False)
        assert out.returncode == 2 and value in out.stderr, (command, out.stderr)
        assert all(c in out.stderr for c in choices), (command, out.stderr)


@pytest.mark.parametrize(("flags", "message"), [
    (("--anticipation", "hindsight", "--danger-threshold", "0.5"),
     "danger_threshold (0.5) must not exceed caution_threshold (0.45)"),
    (("--anticipation", "hindsight", "--clear-cr", "nan"), "clear_cr must be finite"),
    (("--anticipation", "hindsight", "--k", "inf"), "k must be finite"),
], ids=["threshold-order", "nan", "inf"])
def test_bad_anticipation_flags_are_refused_in_both_languages(flags, message) -> None:
    with pytest.raises(SystemExit, match=re.escape(message)):
        make_policy(run_parser("x").parse_args(["--policy", "dqn", *flags]))
    out = subprocess.run([binary("arena-agent"), "--robot", "1", "--policy", "dqn", *flags],
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode != 0 and message in out.stderr, out.stderr
    for command in ([binary("arena-agent")], [PYTHON, "-m", "arena_agent", "run"]):
        out = subprocess.run([*command, "--robot", "1", "--cr-credit", "chosen"],
                             capture_output=True, text=True, timeout=60, check=False)
        assert out.returncode != 0 and "chosen_action" in out.stderr, out.stderr
    out = subprocess.run([binary("arena-agent"), "train-lstm", "--data", "x.csv", "--out", "m",
                          "--inputs", "commanded"],
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode != 0 and "observed" in out.stderr, out.stderr
    with pytest.raises(SystemExit):
        train_parser("x").parse_args(["--data", "x", "--out", "m", "--inputs", "commanded"])


def test_variant_defaults() -> None:
    a = run_parser("x").parse_args([])
    assert (a.cr_credit, a.danger_threshold, a.caution_threshold, a.danger_cr, a.caution_cr,
            a.clear_cr) == ("previous_action", 0.225, 0.45, -0.2, 0.0, 0.2)
    assert train_parser("x").parse_args(["--data", "x", "--out", "m"]).inputs == "observed"


def test_a_scripted_agent_starts_without_pytorch(tmp_path: Path) -> None:
    """`--policy avoid|random|straight` never imports torch (seconds of start-up per process):
    the agent's record is written, it waits for a server that is not there, and torch is still
    not loaded; `--policy dqn` does load it."""
    script = (
        "import sys\n"
        "from arena_agent.cli import main\n"
        "code = main(sys.argv[1:])\n"
        "print('torch loaded' if 'torch' in sys.modules else 'torch not loaded')\n"
        "sys.exit(code)\n"
    )
    ep = f"tcp/127.0.0.1:{free_port()}"
    for policy, expected in [("avoid", "torch not loaded"), ("dqn", "torch loaded")]:
        record = tmp_path / f"{policy}.json"
        out = subprocess.run(
            [PYTHON, "-c", script, "--robot", "0", "--policy", policy, "--connect", ep,
             "--wait-server-secs", "0.2", "--agent-record", record],
            capture_output=True, text=True, timeout=60, check=False,
        )
        assert out.returncode == 1 and "gave up after" in out.stderr, out.stderr
        assert out.stdout.strip() == expected, (policy, out.stdout)
        assert json.loads(record.read_text())["options"]["policy"] == policy


def test_a_password_given_with_cfg_is_redacted_in_both_agents_records(tmp_path: Path) -> None:
    """`--cfg transport/auth/usrpwd/password:...` (and `--cfg=`) reach the session but not
    `agent.json`: both languages write `"<redacted>"` in argv and options (the user name stays)."""
    password = 'transport/auth/usrpwd/password:"s3cret-pw"'
    user = 'transport/auth/usrpwd/user:"robot_0"'
    ep = f"tcp/127.0.0.1:{free_port()}"
    for language, command in (
        ("rust", [binary("arena-agent")]),
        ("python", [PYTHON, "-m", "arena_agent", "run"]),
    ):
        record = tmp_path / f"{language}.json"
        out = subprocess.run(
            [*command, "--robot", "0", "--policy", "avoid", "--cfg", password,
             f"--cfg={password}", "--cfg", user, "--connect", ep, "--wait-server-secs", "0.2",
             "--agent-record", record],
            capture_output=True, text=True, timeout=60, check=False,
        )
        assert out.returncode == 1 and "gave up after" in out.stderr, (language, out.stderr)
        text = record.read_text()
        assert "s3cret-pw" not in text, (language, text)
        written = json.loads(text)
        redacted = 'transport/auth/usrpwd/password:"<redacted>"'
        assert written["options"]["cfg"] == [redacted, redacted, user], (language, written)
        assert redacted in written["argv"] and f"--cfg={redacted}" in written["argv"], written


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


def test_a_lost_server_is_waited_for_and_forgiven_when_it_comes_back() -> None:
    """link.rs `a_lost_server_is_waited_for_and_forgiven_when_it_comes_back`."""
    import time

    from arena_agent.link import LostServer

    lost, wait = LostServer(), 0.03
    assert not lost.given_up(0.0), "never lost"
    lost.token(False, 0, wait)
    lost.token(False, 0, wait)
    assert lost.count == 1, "one loss, however many deletes"
    assert not lost.given_up(wait)
    lost.token(True, 0, wait)
    time.sleep(2 * wait)
    assert not lost.given_up(wait), "it came back"
    lost.token(False, 0, wait)
    assert lost.count == 2
    time.sleep(2 * wait)
    assert lost.given_up(wait)


# ------------------------------------------------------------------------ --agent-record


def same_json(a: object, b: object, path: str = "") -> list[str]:
    """Where two JSON values differ, in type (int vs float too) or value."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}.{k}: only in the first" for k in sorted(set(a) - set(b))]
        out += [f"{path}.{k}: only in the second" for k in sorted(set(b) - set(a))]
        for k in sorted(set(a) & set(b)):
            out += same_json(a[k], b[k], f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in same_json(x, y, f"{path}[{i}]")]
    if type(a) is not type(b) or a != b:
        return [f"{path}: {a!r} vs {b!r}"]
    return []


def agent_records(tmp_path: Path, *flags: object) -> dict[str, dict]:
    """Starts both agents with `flags` (`{tmp}` is `tmp_path`) and `--agent-record`, no server
    anywhere: each must have written its record while it still waits for the server (then it is
    killed by PID)."""
    flags = tuple(str(f).replace("{tmp}", str(tmp_path)) for f in flags)
    port = free_port()
    procs, records = {}, {}
    for language, command in (
        ("rust", [binary("arena-agent")]),
        ("python", [PYTHON, "-m", "arena_agent", "run"]),
    ):
        record = tmp_path / language / "robot_1" / "agent.json"
        args = [*command, "--robot", "1", *flags, "--connect",
                f"tcp/127.0.0.1:{port}", "--wait-server-secs", "60", "--agent-record", record]
        procs[language] = (Proc(language, args, tmp_path / f"{language}.log"), record)
    try:
        deadline = time.monotonic() + 60
        for language, (proc, record) in procs.items():
            while not record.is_file():
                assert proc.popen.poll() is None, f"{language} exited:\n{proc.log_text()}"
                assert time.monotonic() < deadline, f"no {record}:\n{proc.log_text()}"
                time.sleep(0.05)
            assert proc.popen.poll() is None, "the record comes before the wait for the server"
            records[language] = json.loads(record.read_text())
            # Paths are written relative to the record's directory (arena_records::relative_to).
            assert records[language]["options"].pop("agent_record") == "agent.json"
            relative = [os.path.relpath(f, record.parent) if os.path.isabs(f) else f for f in flags]
            assert records[language]["argv"][-len(flags) - 8:-6] == ["--robot", "1", *relative]
            assert not any(str(tmp_path) in a for a in records[language]["argv"])
    finally:
        for proc, _ in procs.values():
            proc.kill()
    return records


@pytest.mark.parametrize("flags", [
    (),
    ("--policy", "avoid", "--turn-radps", "0.5", "--speed-mps", "0.2"),
    ("--policy", "dqn", "--seed", "7", "--warmup-steps", "100", "--k", "0.5",
     "--pose-order", "received", "--target-sync-steps", "0", "--buffer-capacity", "500",
     "--prefix", "arena_twin", "--record", "{tmp}/history.csv"),
    ("--policy", "dqn", "--anticipation", "lstm", "--metric", "squared_euclidean",
     "--model", NN_FIXTURES / "lstm_torch.safetensors",
     "--load-model", NN_FIXTURES / "dqn_torch.safetensors"),
    ("--policy", "dqn", "--anticipation", "hindsight", "--cr-credit", "chosen_action",
     "--danger-threshold", "0.3", "--caution-threshold", "0.6", "--danger-cr", "-1",
     "--caution-cr", "-0.1", "--clear-cr", "0.5", "--metric", "manhattan"),
], ids=["random-defaults", "avoid", "dqn", "dqn-lstm-loaded", "dqn-hindsight-chosen"])
def test_agent_records_are_the_same_in_both_languages(tmp_path: Path, flags) -> None:
    records = agent_records(tmp_path, *flags)
    rust, python = records["rust"], records["python"]
    assert same_json(rust["options"], python["options"]) == []
    assert same_json(rust["hyperparameters"], python["hyperparameters"]) == []
    assert (rust["language"], python["language"]) == ("rust", "python")
    for r in (rust, python):
        assert r["schema_version"] == SCHEMA_VERSION and r["robot"] == 1
        assert r["version"] == "0.1.0"
        assert re.fullmatch(r"[0-9a-f]{12}(\+dirty)?|unknown", r["commit"]), r["commit"]
    # Every run option is there, with its value.
    # (--robots and --run-seed, the Rust agent's for several robots, only when given.)
    assert set(python["options"]) == {
        o[2:].replace("-", "_") for o in python_options(run_parser("x"))} - {
        "agent_record", *MULTI_ROBOT_OPTIONS}
    assert rust["options"]["robot"] == 1 and rust["options"]["connect"][0].startswith("tcp/")
    hyper = rust["hyperparameters"]
    if "dqn" not in flags:
        assert hyper == {}
        return
    assert hyper["dqn"]["gamma"] == 0.9 and hyper["dqn"]["lr"] == 0.0075
    assert hyper["dqn"]["layer_sizes"] == [11, 50, 50, 50, 3]
    assert hyper["boltzmann"] == {"period_steps": 10_000}
    assert hyper["reward"]["collision_threshold_m"] == 0.225
    assert ("lstm" in hyper) == ("lstm" in flags)
    if "lstm" in flags:
        assert hyper["anticipation"]["metric"] == "squared_euclidean"
        assert hyper["anticipation"]["source"] == "lstm"
        assert hyper["anticipation"]["credit"] == "previous_action"
        assert hyper["lstm"]["hidden"] == 50 and hyper["lstm"]["layers"] == 2
        assert hyper["lstm"]["inputs"] == "observed"
    elif "hindsight" in flags:
        assert hyper["anticipation"] == {
            "source": "hindsight", "credit": "chosen_action", "metric": "manhattan",
            "danger_threshold": 0.3, "caution_threshold": 0.6, "danger_cr": -1.0,
            "caution_cr": -0.1, "clear_cr": 0.5, "k": 1.0}
        assert rust["options"]["cr_credit"] == "chosen_action"
        assert rust["options"]["danger_cr"] == -1.0
    else:
        assert "anticipation" not in hyper
        assert hyper["warmup_steps"] == 100 and hyper["buffer_capacity"] == 500
        assert hyper["dqn"]["target_sync_steps"] == 0 and hyper["dqn"]["anticipation_weight"] == 0.5
        assert hyper["state"]["order"] == "received"
