"""Mixed-language runs end to end: a real `arena serve`, a Rust `arena-agent` as robot 0 and the
Python agent (`python -m arena_agent run`) as robot 1, in lockstep over Zenoh on loopback."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import arena_agent as aa
from harness import (
    PYTHON,
    Proc,
    binary,
    endpoint,
    free_port,
    python_agent,
    read_csv,
    rust_agent,
    serve,
)


def check_run(run: Path, ticks: int, warmup: int, anticipating: bool) -> list[dict[str, str]]:
    s = json.loads((run / "summary.json").read_text())
    assert s["status"] == "completed", s
    assert s["ticks_completed"] == ticks
    assert s["telemetry_rejected"] == 0, s
    for k in range(2):
        assert s["self_identification"][k]["scored"] == ticks, s
        assert s["self_identification"][k]["correct"] == ticks, s
    assert len(read_csv(run / "ticks.csv")) == 2 * ticks
    rows = read_csv(run / "telemetry.csv")
    assert len(rows) == 2 * ticks, "one telemetry row per tick and robot"
    for k in range(2):
        mine = [r for r in rows if r["robot"] == str(k)]
        assert [int(r["tick"]) for r in mine] == list(range(ticks))
        assert all(r["self_correct"] == "true" for r in mine)
        assert all(len(r["q_values"].split(";")) == 3 and r["k_t"] == "1" for r in mine)
        assert all(r["reward"] != "" for r in mine[1:])
        assert all(r["loss"] != "" for r in mine[warmup + 1 :])
        with_cr = [r for r in mine if r["cr"] != "" and r["prediction"] != ""]
        assert len(with_cr) == (ticks - aa.WINDOW_LEN + 1 if anticipating else 0)
    return rows


def test_mixed_dqn_run_2000_ticks(procs, tmp_path: Path) -> None:
    ticks = 2000
    ep = endpoint(free_port())
    run = tmp_path / "run"
    server = serve(ep, run, ticks, 7, tmp_path / "serve.log")
    procs.append(server)
    procs.append(rust_agent(0, ep, tmp_path / "agent_0.log", "--policy", "dqn", "--seed", "1",
                            "--record", run / "robot_0" / "history.csv"))
    py = python_agent(1, ep, tmp_path / "agent_1.log", "--policy", "dqn", "--seed", "2",
                      "--record", run / "robot_1" / "history.csv",
                      "--save-model", tmp_path / "py_dqn.safetensors")
    procs.append(py)
    assert server.wait(600) == 0, server.log_text()
    for p in procs[1:]:
        assert p.wait(60) == 0, f"{p.name}:\n{p.log_text()}"
    check_run(run, ticks, warmup=1000, anticipating=False)
    for k in range(2):
        assert len((run / f"robot_{k}" / "history.csv").read_text().splitlines()) == ticks + 1
    assert (tmp_path / "py_dqn.safetensors").is_file()
    assert "2000 decisions" in py.log_text()


def test_mixed_anticipation_with_models_of_the_other_language(live_run, procs,
                                                              tmp_path: Path) -> None:
    """Robot 0 (Rust) anticipates with an LSTM trained in PyTorch, robot 1 (Python) with one
    trained by the Rust agent, each on the other's recorded history."""
    py_model, rust_model = tmp_path / "py_lstm.safetensors", tmp_path / "rust_lstm.safetensors"
    for cmd in (
        [PYTHON, "-m", "arena_agent", "train-lstm", "--quiet", "--epochs", "2",
         "--data", live_run.rust_history, "--out", py_model],
        [binary("arena-agent"), "train-lstm", "--quiet", "--epochs", "2",
         "--data", live_run.python_history, "--out", rust_model],
    ):
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
        assert out.returncode == 0, out.stderr
    ticks = 300
    ep = endpoint(free_port())
    run = tmp_path / "run"
    server = serve(ep, run, ticks, 8, tmp_path / "serve.log")
    procs.append(server)
    common = ["--policy", "dqn", "--warmup-steps", "50", "--anticipation", "lstm",
              "--metric", "manhattan"]
    procs.append(rust_agent(0, ep, tmp_path / "agent_0.log", *common, "--model", py_model))
    procs.append(python_agent(1, ep, tmp_path / "agent_1.log", *common, "--model", rust_model))
    assert server.wait(300) == 0, server.log_text()
    for p in procs[1:]:
        assert p.wait(60) == 0, f"{p.name}:\n{p.log_text()}"
    check_run(run, ticks, warmup=50, anticipating=True)


def test_arena_run_agents_mixed_one_command(tmp_path: Path) -> None:
    """`arena run --agents mixed`: the server starts robot 0's `arena-agent` and robot 1's
    `python -m arena_agent run` itself (with this environment's interpreter)."""
    run = tmp_path / "run"
    out = subprocess.run(
        [binary("arena"), "run", "--agents", "mixed", "--python", PYTHON, "--policy", "dqn",
         "--ticks", "2000", "--seed", "3", "--quiet", "--out", run],
        capture_output=True, text=True, timeout=600, check=False,
    )
    assert out.returncode == 0, out.stderr
    check_run(run, 2000, warmup=1000, anticipating=False)
    log_1, log_0 = (run / "agent_1.log").read_text(), (run / "agent_0.log").read_text()
    # Python's logging writes "arena_agent: …"; the Rust agent's tracing (its library is
    # arena_agent_rs) "arena_agent_rs::link: …".
    assert "arena_agent: robot 1" in log_1 and "arena_agent_rs::" not in log_1, log_1
    assert "arena_agent_rs::link" in log_0, log_0
    for k in range(2):
        assert len((run / f"robot_{k}" / "history.csv").read_text().splitlines()) == 2001
    # Each agent described itself in robot_<k>/agent.json: same settings in both languages,
    # but for the robot and the seed `arena run` gives each.
    records = [json.loads((run / f"robot_{k}" / "agent.json").read_text()) for k in range(2)]
    assert [r["language"] for r in records] == ["rust", "python"]
    assert [r["robot"] for r in records] == [0, 1]
    for r in records:
        # Relative to the record's directory (robot_<k>/), the program by its name.
        assert r["options"]["record"] == "history.csv" and r["options"]["agent_record"] == "agent.json"
        assert "/" not in r["argv"][0] and str(run) not in json.dumps(r), r
        for key in ("robot", "seed", "record", "agent_record"):
            r["options"].pop(key)
        r["hyperparameters"]["dqn"].pop("seed")
    assert records[0]["options"] == records[1]["options"]
    assert records[0]["hyperparameters"] == records[1]["hyperparameters"]


def test_arena_paper_quick_with_mixed_agents(tmp_path: Path) -> None:
    """The paper protocol with robot 1 in Python, its LSTM trained by `python -m arena_agent
    train-lstm`, at tiny sizes."""
    out_dir = tmp_path / "paper"
    out = subprocess.run(
        [binary("arena"), "paper", "--quick", "--agents", "mixed", "--python", PYTHON,
         "--ticks", "600", "--epochs", "1", "--quiet", "--out", out_dir],
        capture_output=True, text=True, timeout=900, check=False,
    )
    assert out.returncode == 0, out.stderr
    stages = json.loads((out_dir / "stages.json").read_text())["stages"]
    assert [s["status"] for s in stages] == ["done"] * 6, stages
    lstm = json.loads(
        (out_dir / "seed_0" / "lstm" / "test1-observed" / "robot_1.json").read_text())
    assert lstm["language"] == "python", lstm
    assert lstm["test_rmse_m"] is not None and lstm["train_samples"] > 0, lstm
    assert (out_dir / "report.md").is_file()


STUDY = """
name = "py"
seeds = 1
ticks = 400
turn_radps = 0.5
[lstm]
epochs = 1
[[variant]]
name = "base"
agents = "python"
[[variant]]
name = "aware"
baseline = "base"
agents = "python"
anticipation = "lstm"
agent = { metric = "squared_euclidean", cr_credit = "chosen_action", k = 3 }
[[variant]]
name = "hindsight_mixed"
baseline = "base"
agents = "mixed"
anticipation = "hindsight"
agent = { metric = "euclidean", danger_threshold = 0.45, caution_threshold = 0.675 }
"""


def test_arena_study_with_python_and_mixed_variants(tmp_path: Path) -> None:
    """A study whose variants run in Python (the baseline and an action-aware variant, with the
    LSTMs trained by the Python trainer on the Python baseline's history) and mixed (hindsight):
    the options reach the agents of either language, and the design is paired."""
    study = tmp_path / "py.toml"
    study.write_text(STUDY)
    out_dir = tmp_path / "study"
    out = subprocess.run(
        [binary("arena"), "study", study, "--python", PYTHON, "--quiet", "--out", out_dir],
        capture_output=True, text=True, timeout=900, check=False,
    )
    assert out.returncode == 0, out.stderr
    stages = json.loads((out_dir / "stages.json").read_text())["stages"]
    assert [s["status"] for s in stages] == ["done"] * 5, stages
    seed = out_dir / "seed_0"
    lstm = json.loads((seed / "lstm" / "base-action" / "robot_0.json").read_text())
    assert lstm["language"] == "python" and lstm["settings"]["inputs"] == "action", lstm
    def agent(variant: str, robot: int) -> dict:
        return json.loads((seed / variant / f"robot_{robot}" / "agent.json").read_text())
    aware = agent("aware", 1)
    assert aware["language"] == "python"
    assert aware["options"]["cr_credit"] == "chosen_action" and aware["options"]["k"] == 3.0
    assert aware["hyperparameters"]["anticipation"]["credit"] == "chosen_action"
    assert agent("hindsight_mixed", 0)["language"] == "rust"
    assert agent("hindsight_mixed", 1)["language"] == "python"
    assert agent("hindsight_mixed", 1)["options"]["anticipation"] == "hindsight"
    for variant in ["aware", "hindsight_mixed"]:
        assert agent(variant, 0)["options"]["seed"] == agent("base", 0)["options"]["seed"]
    telemetry = read_csv(seed / "hindsight_mixed" / "telemetry.csv")
    assert any(row["cr"] for row in telemetry if row["robot"] == "1"), "Python reports Cr"
    report = json.loads((out_dir / "report.json").read_text())
    assert [c["test"] for c in report["comparisons"]] == ["aware", "hindsight_mixed"]


def test_client_agents_started_before_their_router_server(procs, tmp_path: Path) -> None:
    """The server as the Zenoh router, both agents (Python and Rust) in client mode and started
    first: a client's open fails while its router is down, so the agents retry until it is up,
    then leave on the server's final status (a client never sees its router's token go)."""
    ep = endpoint(free_port())
    run = tmp_path / "run"
    py = python_agent(1, ep, tmp_path / "agent_1.log", "--policy", "avoid", "--mode", "client")
    procs.append(py)
    procs.append(rust_agent(0, ep, tmp_path / "agent_0.log", "--mode", "client"))
    # Start the router only once the Python agent (seconds to import torch) is retrying.
    deadline = time.monotonic() + 30
    while "no router yet" not in py.log_text():
        assert time.monotonic() < deadline, f"the Python agent never retried:\n{py.log_text()}"
        time.sleep(0.05)
    server = serve(ep, run, 200, 4, tmp_path / "serve.log", "--mode", "router")
    procs.append(server)
    assert server.wait(120) == 0, server.log_text()
    for p in procs[:2]:
        assert p.wait(30) == 0, f"{p.name}:\n{p.log_text()}"
    s = json.loads((run / "summary.json").read_text())
    assert s["status"] == "completed" and s["ticks_completed"] == 200, s
    assert s["rejected_total"] == 0, s


def test_python_agent_in_the_secure_profile(procs, tmp_path: Path) -> None:
    """`arena serve --secure … --tls DIR --mtls`: the Python agent connects over mutual TLS with
    its own Zenoh configuration file (made by `arena certs`, the same as the Rust agent's) and
    drives robot 1; with robot 0's password it gets no session at all."""
    certs = tmp_path / "certs"
    made = Proc("arena certs", [binary("arena"), "certs", "--robots", 2, certs],
                tmp_path / "certs.log")
    procs.append(made)
    assert made.wait(30) == 0, made.log_text()
    passwords = dict(line.split(":", 1) for line in (certs / "users.txt").read_text().split())
    ep = f"tls/127.0.0.1:{free_port()}"
    run = tmp_path / "run"

    def creds(robot: int) -> list[str]:
        return ["--mode", "client", "--zenoh-config", certs / f"robot_{robot}.json5"]

    server = serve(ep, run, 200, 6, tmp_path / "serve.log", "--secure", certs / "users.txt",
                   "--tls", certs, "--mtls")
    procs.append(server)
    impostor = python_agent(1, ep, tmp_path / "impostor.log", "--wait-server-secs", "3",
                            *creds(1), "--cfg",
                            f'transport/auth/usrpwd/password:"{passwords["robot_0"]}"')
    procs.append(impostor)
    assert impostor.wait(60) != 0, impostor.log_text()
    procs.append(python_agent(1, ep, tmp_path / "agent_1.log", "--policy", "avoid", *creds(1)))
    procs.append(rust_agent(0, ep, tmp_path / "agent_0.log", *creds(0)))
    assert server.wait(120) == 0, server.log_text()
    for p in procs[3:]:
        assert p.wait(30) == 0, f"{p.name}:\n{p.log_text()}"
    s = json.loads((run / "summary.json").read_text())
    assert s["status"] == "completed" and s["ticks_completed"] == 200, s
    assert s["rejected_total"] == 0, s
