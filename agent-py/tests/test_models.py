"""Models move between the languages: networks trained by the Rust agent load into the PyTorch
modules with ``load_state_dict(strict=True)`` and give the Rust agent's outputs within 1e-5 on
the same inputs, and networks trained in PyTorch give, inside a real ``arena-agent``, the PyTorch
outputs within 1e-5. The Rust agent's outputs are read from its telemetry (Q-values, LSTM
predictions) while it answers recorded observations replayed to it over Zenoh."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import arena_agent as aa
import numpy as np
import pytest
import torch
from arena_agent.models import Dqn, DqnConfig, LstmPredictor, QNetwork
from harness import PYTHON, ROOT, binary, endpoint, free_port, read_csv, replay, rust_agent
from safetensors.torch import load_file
from torch import nn

NN_FIXTURES = ROOT / "agent-rs" / "nn" / "tests" / "fixtures"
TOL = 1e-5


class FixturePredictor(nn.Module):
    """The module of ``agent-rs/nn/tests/fixtures/make_fixtures.py``, without statistics."""

    def __init__(self, hidden: int = 50):
        super().__init__()
        self.lstm = nn.LSTM(8, hidden, num_layers=2, batch_first=True, dropout=0.3)
        self.head = nn.Linear(hidden, 4)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.lstm(x)
        return self.head(out[:, -1])


def states_of(observations: list[bytes]) -> np.ndarray:
    """The state of every observation, as a DQN agent computes it (the Rust core)."""
    identifier, config = aa.SelfIdentifier(), aa.StateConfig()
    states = []
    for raw in observations:
        obs = aa.Observation.decode(raw)
        me = identifier.identify(obs.odom_pose, obs.ranges, obs.poses)
        states.append(aa.build_state(config, obs.odom_twist[0], obs.ranges, obs.poses,
                                     me.self_index))
    return np.stack(states)


def windows_of(history: Path) -> tuple[np.ndarray, np.ndarray]:
    """(ticks, windows [n, 20, 8]) of every full 20-tick window, ending at each tick."""
    ticks, features, _ = aa.read_history(history)
    ends = np.arange(aa.WINDOW_LEN - 1, len(ticks))
    assert np.all(np.diff(ticks) == 1)
    return ticks[ends], np.stack([features[e - aa.WINDOW_LEN + 1 : e + 1] for e in ends])


def rust_replay(live_run, tmp: Path, procs, *args: object) -> tuple[list, Path]:
    """Replays the live run's robot-1 observations to a real `arena-agent --policy dqn` with
    ``args``; returns its replies and the history it recorded."""
    ep = endpoint(free_port())
    record = tmp / "replay_history.csv"
    agent = rust_agent(1, ep, tmp / "agent.log", "--policy", "dqn", "--record", record, *args)
    procs.append(agent)
    return replay(agent, ep, 1, live_run.observations), record


# ------------------------------------------------------------------ the PyTorch reference files


def test_reference_fixtures_load_strict_and_match() -> None:
    expected = json.loads((NN_FIXTURES / "expected.json").read_text())
    dqn = QNetwork()
    dqn.load_state_dict(load_file(NN_FIXTURES / "dqn_torch.safetensors"), strict=True)
    states = torch.tensor(expected["dqn_forward"]["states"]).reshape(-1, 11)
    with torch.no_grad():
        q = dqn(states).reshape(-1).numpy()
    assert np.max(np.abs(q - expected["dqn_forward"]["q"])) < TOL
    lstm = LstmPredictor.load(NN_FIXTURES / "lstm_torch.safetensors")
    windows = np.float32(expected["lstm_forward"]["windows"]).reshape(-1, 20, 8)
    p = lstm.predict(windows).reshape(-1)
    assert np.max(np.abs(p - expected["lstm_forward"]["predictions"])) < TOL


def test_dqn_train_step_is_the_reference_step() -> None:
    """Our Dqn.train_step reproduces make_fixtures.py's three steps (MSE, γ 0.9, k 1, Adam
    0.0075, frozen target network) — the same numbers the Rust DQN is tested against."""
    e = json.loads((NN_FIXTURES / "expected.json").read_text())["dqn_train"]
    online = QNetwork()
    online.load_state_dict(load_file(NN_FIXTURES / "dqn_torch.safetensors"), strict=True)
    dqn = Dqn(DqnConfig(), online)
    batch = (
        np.float32(e["state"]).reshape(-1, 11),
        np.int64(e["action"]),
        np.float32(e["reward"]),
        np.float32(e["cr"]),
        np.float32(e["next_state"]).reshape(-1, 11),
    )
    losses = [dqn.train_step(*batch) for _ in range(3)]
    assert np.max(np.abs(np.array(losses) - e["losses"])) < TOL
    states = json.loads((NN_FIXTURES / "expected.json").read_text())["dqn_forward"]["states"]
    q = np.stack([dqn.q_values(s) for s in np.float32(states).reshape(-1, 11)]).reshape(-1)
    assert np.max(np.abs(q - e["q_after"])) < TOL


def random_batch(rng: np.random.Generator, n: int = 32) -> tuple[np.ndarray, ...]:
    """A replay batch as ``ReplayBuffer.sample`` returns it (rewards large enough that the
    Huber loss has samples on both of its branches)."""
    return (
        rng.standard_normal((n, 11)).astype(np.float32),
        rng.integers(0, 3, n).astype(np.int64),
        (3.0 * rng.standard_normal(n)).astype(np.float32),
        rng.standard_normal(n).astype(np.float32),
        rng.standard_normal((n, 11)).astype(np.float32),
    )


@pytest.mark.parametrize("loss", ["mse", "huber"])
def test_dqn_gradients_are_autograds_bit_for_bit(loss: str) -> None:
    """The hand back-propagation of Dqn.train_step gives autograd's gradients (the same
    PyTorch kernels, the same order), and its direct Adam step the optimiser's weights, bit for
    bit, over steps that cross target synchronisations."""
    rng = np.random.default_rng(5)
    torch.manual_seed(5)
    fast = Dqn(DqnConfig(loss=loss, target_sync_steps=3))
    reference_online = QNetwork()
    reference_online.load_state_dict(fast.online.state_dict())
    reference = Dqn(DqnConfig(loss=loss, target_sync_steps=3), reference_online)
    for step in range(8):
        batch = random_batch(rng)
        # Autograd's gradients on the reference network, as the step used to compute them.
        s, a, r, cr, s2 = (torch.from_numpy(x) for x in batch)
        with torch.no_grad():
            y = r + cr + 0.9 * reference.target(s2).max(dim=1).values
        q = reference.online(s).gather(1, a.unsqueeze(1)).squeeze(1)
        objective = (nn.functional.mse_loss(q, y) if loss == "mse"
                     else nn.functional.huber_loss(q, y, delta=1.0))
        reference.opt.zero_grad(set_to_none=True)
        objective.backward()
        expected = [p.grad.clone() for p in reference.online.parameters()]
        reference.opt.step()
        reference.steps += 1
        if reference.steps % 3 == 0:
            reference.sync_target()
        assert fast.train_step(*batch) == float(objective.detach()), step
        for g, e in zip((p.grad for p in fast.online.parameters()), expected, strict=True):
            assert torch.equal(g, e), step
        for p, e in zip(fast.online.parameters(), reference.online.parameters(), strict=True):
            assert torch.equal(p, e), step


def test_lstm_predict_is_the_modules_forward_bit_for_bit() -> None:
    """LstmPredictor.predict (the LSTM kernel called directly) equals standardise → module
    forward → unstandardise, for one window and for a batch."""
    lstm = LstmPredictor.load(NN_FIXTURES / "lstm_torch.safetensors")
    rng = np.random.default_rng(6)
    for shape in [(20, 8), (5, 20, 8)]:
        windows = rng.standard_normal(shape).astype(np.float32)
        with torch.inference_mode():
            x = torch.from_numpy(windows).reshape(-1, 20, 8)
            z = lstm(lstm.norm.standardize_input(x))
            expected = lstm.norm.unstandardize_target(z).numpy().reshape(*shape[:-2], 4)
        assert np.array_equal(lstm.predict(windows), expected)


def test_lstm_train_step_is_the_reference_step() -> None:
    """Two steps without dropout, Adam 5e-4 with L2 1e-5, statistics fixed: make_fixtures.py's
    numbers (the same the Rust trainer is tested against)."""
    from arena_agent.train import TrainConfig, optimizer

    e = json.loads((NN_FIXTURES / "expected.json").read_text())
    model = LstmPredictor.load(NN_FIXTURES / "lstm_torch.safetensors", dropout=0.0)
    opt = optimizer(model, TrainConfig())
    x = torch.tensor(e["lstm_train"]["windows"]).reshape(-1, 20, 8)
    y = torch.tensor(e["lstm_train"]["targets"]).reshape(-1, 4)
    model.train()
    losses = []
    for _ in range(2):
        z = model(model.norm.standardize_input(x))
        loss = nn.functional.mse_loss(z, model.norm.standardize_target(y))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert np.max(np.abs(np.array(losses) - e["lstm_train"]["losses"])) < TOL
    windows = np.float32(e["lstm_forward"]["windows"]).reshape(-1, 20, 8)
    after = model.predict(windows).reshape(-1)
    assert np.max(np.abs(after - e["lstm_train"]["predictions_after"])) < TOL


# ------------------------------------------------------------------------- Rust → PyTorch


@pytest.fixture(scope="module")
def rust_models(live_run, tmp_path_factory) -> dict:
    """An LSTM trained by `arena-agent train-lstm` (on the Rust agent's history) and a DQN
    trained by `arena-agent` itself (replayed observations, short warm-up, --save-model)."""
    d = tmp_path_factory.mktemp("rust_models")
    lstm = d / "rust_lstm.safetensors"
    out = subprocess.run(
        [binary("arena-agent"), "train-lstm", "--quiet", "--epochs", "3", "--seed", "1",
         "--data", live_run.rust_history, "--out", lstm],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr
    assert "test RMSE" in out.stdout
    dqn = d / "rust_dqn.safetensors"
    procs: list = []
    try:
        rust_replay(live_run, d, procs, "--seed", "3", "--warmup-steps", "40",
                    "--save-model", dqn)
    finally:
        for p in procs:
            p.kill()
    return {"lstm": lstm, "dqn": dqn, "dir": d}


def test_rust_models_load_strict(rust_models) -> None:
    state = load_file(rust_models["lstm"])
    # Our module holds the statistics as buffers: the whole file loads strictly.
    LstmPredictor().load_state_dict(state, strict=True)
    # The reference module has none: the norm.* statistics are dropped explicitly, and the
    # rest loads strictly.
    weights = {k: v for k, v in state.items() if not k.startswith("norm.")}
    assert sorted(set(state) - set(weights)) == [
        "norm.input_mean", "norm.input_std", "norm.target_mean", "norm.target_std"]
    FixturePredictor().load_state_dict(weights, strict=True)
    QNetwork().load_state_dict(load_file(rust_models["dqn"]), strict=True)


def test_rust_trained_models_give_the_rust_outputs(live_run, rust_models, procs,
                                                   tmp_path: Path) -> None:
    replies, record = rust_replay(
        live_run, tmp_path, procs, "--load-model", rust_models["dqn"], "--warmup-steps",
        "1000000", "--anticipation", "lstm", "--model", rust_models["lstm"])
    assert all(r.telemetry is not None for r in replies)
    # Q-values: the PyTorch module on the states the core computes from the same observations.
    dqn = Dqn.load(rust_models["dqn"], DqnConfig())
    q_torch = np.stack([dqn.q_values(s) for s in states_of(live_run.observations)])
    q_rust = np.array([r.telemetry["q_values"] for r in replies])
    assert np.max(np.abs(q_torch - q_rust)) < TOL
    assert all("loss" not in r.telemetry for r in replies), "no training with a huge warm-up"
    # LSTM predictions: the PyTorch module on the windows the Rust agent recorded.
    lstm = LstmPredictor.load(rust_models["lstm"])
    ticks, windows = windows_of(record)
    p_torch = lstm.predict(windows)
    by_tick = {r.telemetry["tick"]: r.telemetry for r in replies}
    p_rust = np.array([by_tick[int(t)]["prediction"] for t in ticks])
    assert len(p_rust) == len(replies) - (aa.WINDOW_LEN - 1)
    assert np.max(np.abs(p_torch - p_rust)) < TOL
    # ... and Cr follows from them with the same thresholds.
    cr = aa.AnticipationConfig()
    assert [cr.cr_from_prediction(p) for p in p_torch] == [by_tick[int(t)]["cr"] for t in ticks]


# ------------------------------------------------------------------------- PyTorch → Rust


@pytest.fixture(scope="module")
def python_lstm(live_run, tmp_path_factory) -> Path:
    """An LSTM trained by `python -m arena_agent train-lstm` on the Python agent's history."""
    d = tmp_path_factory.mktemp("python_lstm")
    model = d / "py_lstm.safetensors"
    out = subprocess.run(
        [PYTHON, "-m", "arena_agent", "train-lstm", "--quiet", "--epochs", "3", "--seed", "3",
         "--data", live_run.python_history, "--out", model],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr
    assert "test RMSE" in out.stdout and "constant-velocity baseline" in out.stdout
    losses = read_csv(Path(str(model) + ".losses.csv"))
    assert [int(r["epoch"]) for r in losses] == [1, 2, 3]
    assert all(float(r["val_rmse_m"]) > 0 for r in losses)
    return model


def test_pytorch_trained_models_give_the_pytorch_outputs_in_rust(
    live_run, python_lstm, procs, tmp_path: Path
) -> None:
    state = load_file(live_run.python_dqn)
    assert sorted(state) == sorted(QNetwork().state_dict())
    replies, record = rust_replay(
        live_run, tmp_path, procs, "--load-model", live_run.python_dqn, "--warmup-steps",
        "1000000", "--anticipation", "lstm", "--model", python_lstm)
    dqn = Dqn.load(live_run.python_dqn, DqnConfig())
    q_torch = np.stack([dqn.q_values(s) for s in states_of(live_run.observations)])
    q_rust = np.array([r.telemetry["q_values"] for r in replies])
    assert np.max(np.abs(q_torch - q_rust)) < TOL
    lstm = LstmPredictor.load(python_lstm)
    ticks, windows = windows_of(record)
    by_tick = {r.telemetry["tick"]: r.telemetry for r in replies}
    p_rust = np.array([by_tick[int(t)]["prediction"] for t in ticks])
    assert np.max(np.abs(lstm.predict(windows) - p_rust)) < TOL


def test_action_models_cross_load_and_are_checked_in_both_languages(live_run,
                                                                    tmp_path: Path) -> None:
    """`train-lstm --inputs action` in either language writes `"inputs": "action"` in the
    model's metadata and its outcome; the other language reads it so; an agent with
    --cr-credit chosen_action takes it, a previous_action agent refuses it (and vice versa
    for an observed model)."""
    from arena_agent.twin import write_observations
    from safetensors import safe_open

    models = {"rust": tmp_path / "rust_action.safetensors",
              "python": tmp_path / "py_action.safetensors"}
    for language, command, data in (
        ("rust", [binary("arena-agent")], live_run.rust_history),
        ("python", [PYTHON, "-m", "arena_agent"], live_run.python_history),
    ):
        out = subprocess.run(
            [*command, "train-lstm", "--quiet", "--epochs", "1", "--inputs", "action",
             "--data", data, "--out", models[language]],
            capture_output=True, text=True, timeout=300, check=False)
        assert out.returncode == 0, out.stderr
        with safe_open(str(models[language]), framework="pt") as f:
            assert f.metadata() == {"format": "arena-lstm", "inputs": "action"}
        outcome = json.loads(models[language].with_suffix(".json").read_text())
        assert outcome["settings"]["inputs"] == "action"
    assert LstmPredictor.load(models["rust"]).inputs == "action"
    observed = tmp_path / "observed.safetensors"
    LstmPredictor.load(models["rust"]).save(observed)  # "inputs" kept: still action
    model = LstmPredictor.load(observed)
    model.inputs = "observed"
    model.save(observed)
    stream = tmp_path / "observations.bin"
    write_observations(stream, live_run.observations[:30])
    for language, command, model in (
        ("rust", [binary("arena-agent"), "twin"], models["python"]),
        ("python", [PYTHON, "-m", "arena_agent", "twin"], models["rust"]),
    ):
        base = [*command, "--robot", "1", "--observations", stream, "--policy", "dqn",
                "--anticipation", "lstm"]
        for flags, refused in (
            (["--model", model], "--cr-credit previous_action needs an LSTM trained with "
             "--inputs observed"),
            (["--model", observed, "--cr-credit", "chosen_action"],
             "--cr-credit chosen_action needs an LSTM trained with --inputs action"),
        ):
            out = subprocess.run([str(a) for a in [*base, *flags]], capture_output=True,
                                 text=True, timeout=300, check=False)
            assert out.returncode != 0 and refused in out.stderr, (language, out.stderr)
        out = subprocess.run(
            [str(a) for a in [*base, "--model", model, "--cr-credit", "chosen_action"]],
            capture_output=True, text=True, timeout=300, check=False)
        assert out.returncode == 0, (language, out.stderr)
        lines = [json.loads(line) for line in out.stdout.splitlines()]
        # The first action-conditioned prediction comes after the 20th observation's action.
        with_cr = [x["tick"] for x in lines if "cr" in x["telemetry"]]
        assert with_cr == [x["tick"] for x in lines[aa.WINDOW_LEN - 1:]], language


def test_rust_train_lstm_reads_python_histories(live_run, tmp_path: Path) -> None:
    out = subprocess.run(
        [binary("arena-agent"), "train-lstm", "--quiet", "--epochs", "1",
         "--data", live_run.python_history, "--out", tmp_path / "m.safetensors"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr
    assert f"trained on {len(live_run.observations) - aa.WINDOW_LEN} windows" in out.stdout


# ---------------------------------------------------------------- train-lstm's records


def test_train_lstm_outcomes_are_one_record_in_both_languages(live_run, python_lstm,
                                                              rust_models) -> None:
    """`<model>.json` (`arena_records::LstmOutcome`) beside each model, the same fields from
    either trainer, consistent with its `<model>.losses.csv`."""
    outcomes = {}
    for language, model, seed, data in (
        ("python", python_lstm, 3, live_run.python_history),
        ("rust", rust_models["lstm"], 1, live_run.rust_history),
    ):
        o = json.loads(model.with_suffix(".json").read_text())
        outcomes[language] = o
        assert o["schema_version"] == aa.SCHEMA_VERSION and o["language"] == language
        # The history files relative to the outcome's directory (arena_records::relative_to).
        assert o["data"] == [os.path.relpath(data, model.parent)], o["data"]
        assert o["seed"] == seed and o["epochs_run"] == 3
        assert o["settings"] == {"epochs": 3, "batch_size": 32, "lr": 5e-4,
                                 "weight_decay": 1e-5, "val_fraction": 0.2,
                                 "early_stopping": None, "inputs": "observed"}
        assert o["train_samples"] + o["val_samples"] == len(live_run.observations) - 20
        assert o["val_samples"] == round(0.2 * (len(live_run.observations) - 20))
        assert o["baseline_rmse_m"] > 0 and o["wall_secs"] > 0
        losses = read_csv(Path(str(model) + ".losses.csv"))
        assert list(losses[0]) == aa.EPOCH_LOSS_HEADER.strip().split(",")
        # No early stopping: the final RMSE is the last epoch's.
        assert o["test_rmse_m"] == pytest.approx(float(losses[-1]["val_rmse_m"]), rel=1e-6)
    assert sorted(outcomes["python"]) == sorted(outcomes["rust"])


def test_write_lstm_outcome_refuses_what_is_not_the_record(python_lstm, tmp_path: Path) -> None:
    good = json.loads(python_lstm.with_suffix(".json").read_text())
    path = tmp_path / "m.json"
    for change, message in (
        (lambda o: o.pop("seed"), "missing field `seed`"),
        (lambda o: o["settings"].update(lr="fast"), "settings.lr: invalid type: string"),
        (lambda o: o.update(samples=3), "unknown field `samples`"),
        (lambda o: o.update(schema_version=aa.SCHEMA_VERSION + 1), "schema_version"),
    ):
        bad = json.loads(json.dumps(good))
        change(bad)
        with pytest.raises(ValueError, match=message.replace(".", r"\.")):
            aa.write_lstm_outcome(path, json.dumps(bad))
        assert not path.exists()
    aa.write_lstm_outcome(path, json.dumps(good))
    assert json.loads(path.read_text()) == good
