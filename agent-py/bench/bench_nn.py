"""Rust (arena-nn) against PyTorch on the paper's networks: same inputs, same initial weights,
one thread each, in one run.

    .venv/bin/python agent-py/bench/bench_nn.py [--rounds 5] [--quick] [--seed 0]

Benchmarks (medians of per-call times, µs):

* **LSTM train step**: a batch of 32 raw windows 20 × 8 and targets, standardised by the model's
  statistics, forward with dropout 0.3, MSE of standardised targets, backward, Adam (lr 5e-4, L2
  weight decay 1e-5). PyTorch: ``arena_agent.models.LstmPredictor`` in train mode with the
  optimiser of ``arena_agent.train`` (``zero_grad``, ``backward``, ``step``, ``loss.item()``, as
  ``train.train`` does); Rust: ``LstmPredictor::train_batch`` with a dropout generator.
* **DQN train step**: a batch of 32 transitions (11-dim states, actions, rewards, Cr, next
  states), target network, MSE, Adam lr 0.0075. PyTorch: the step as PyTorch is usually written
  (:func:`autograd_dqn_step`: the modules' forward, ``mse_loss``, ``backward``, the optimiser's
  ``step``) on ``arena_agent.models.Dqn``'s networks; Rust: ``Dqn::train_step``.
* **LSTM inference**: one raw window to metres. PyTorch: the modules' forward in eval and
  inference mode (:func:`module_predict`); Rust: ``LstmPredictor::predict``.

The PyTorch side is PyTorch as a user writes it, not the Python agent's own per-tick path
(``Dqn.train_step`` back-propagates by hand through the same kernels, bit for bit autograd's
gradients; ``LstmPredictor.predict`` calls the LSTM kernel directly): that path is measured by
``bench_agent.py``.

The PyTorch-initialised models (statistics fitted to the generated windows) are written with
safetensors and loaded by both sides (``LstmPredictor::load``, ``Dqn::load``); the inputs (``K``
batches, step ``i`` uses batch ``i mod K``) go to a safetensors file the Rust example
``agent-rs/nn/examples/nn_bench.rs`` reads (built here with cargo). Rounds interleave the two
sides — PyTorch in this process, then a Rust subprocess, each timing every benchmark after a
warm-up from the initial weights — so machine noise hits both; the medians pool every timed call
of every round. As checks that both sides compute the same thing, the script compares the first
DQN loss and the inference output (identical weights and inputs: equal up to rounding; the first
LSTM losses differ by their dropout masks only).

The issue's targets are ratios Rust / PyTorch: LSTM train ≤ 0.5, DQN train ≤ 0.15, LSTM
inference ≤ 0.3. ``--quick`` runs a few steps only (a smoke test, not a measurement).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from arena_agent.models import Dqn, DqnConfig, LstmPredictor, set_threads
from arena_agent.train import TrainConfig, optimizer
from safetensors.numpy import save_file
from torch import nn

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
EXAMPLE = TARGET / "release" / "examples" / "nn_bench"
BATCH, T, FEATURES, STATE = 32, 20, 8, 11

# (key, label, issue's target ratio Rust / PyTorch)
BENCHES = [
    ("lstm_train", "LSTM train step (batch 32)", 0.5),
    ("dqn_train", "DQN train step (batch 32)", 0.15),
    ("lstm_infer", "LSTM inference (1 window)", 0.3),
]


def build() -> None:
    subprocess.run(
        ["cargo", "build", "--release", "--quiet", "-p", "arena-nn", "--example", "nn_bench"],
        cwd=ROOT, check=True, timeout=1800, env={**os.environ, "CARGO_TARGET_DIR": str(TARGET)},
    )


def make_inputs(d: Path, batches: int, seed: int) -> dict[str, np.ndarray]:
    """The models (PyTorch init) and the inputs, written to ``d``; returns the inputs."""
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    f32 = np.float32
    # Windows around the arena's scale (v, ω, x1, y1, θ1, x2, y2, θ2), targets near the positions.
    mean = np.array([0.2, 0.0, 1.2, 1.3, 0.1, 1.25, 1.1, -0.2], dtype=f32)
    std = np.array([0.05, 0.1, 0.6, 0.7, 1.8, 0.65, 0.55, 1.7], dtype=f32)
    windows = (mean + std * rng.standard_normal((batches, BATCH, T, FEATURES))).astype(f32)
    targets = (mean[[2, 3, 5, 6]]
               + std[[2, 3, 5, 6]] * rng.standard_normal((batches, BATCH, 4))).astype(f32)
    inputs = {
        "lstm_windows": windows,
        "lstm_targets": targets,
        "dqn_state": rng.random((batches, BATCH, STATE), dtype=f32),
        "dqn_action": rng.integers(0, 3, (batches, BATCH), dtype=np.int64),
        "dqn_reward": rng.choice(np.array([1.0, -0.2, -1.0], dtype=f32), (batches, BATCH)),
        "dqn_cr": rng.uniform(-0.2, 0.2, (batches, BATCH)).astype(f32),
        "dqn_next_state": rng.random((batches, BATCH, STATE), dtype=f32),
        "infer_window": (mean + std * rng.standard_normal((T, FEATURES))).astype(f32),
    }
    save_file(inputs, str(d / "inputs.safetensors"))
    lstm = LstmPredictor()
    lstm.norm.fit(windows.reshape(-1, T, FEATURES), targets.reshape(-1, 4))
    lstm.save(d / "lstm.safetensors")
    Dqn(DqnConfig()).save(d / "dqn.safetensors")
    return inputs


def timed(n: int, f) -> list[float]:
    out = []
    for _ in range(n):
        start = time.perf_counter_ns()
        f()
        out.append((time.perf_counter_ns() - start) / 1e3)
    return out


def autograd_dqn_step(dqn: Dqn, states: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                      crs: np.ndarray, next_states: np.ndarray) -> float:
    """``Dqn.train_step`` as PyTorch is usually written: autograd and ``opt.step()`` (MSE, target
    network; the same result, bit for bit)."""
    c = dqn.config
    s, a = torch.from_numpy(states), torch.from_numpy(actions)
    with torch.no_grad():
        max_next = dqn.target(torch.from_numpy(next_states)).max(dim=1).values
        y = (torch.from_numpy(rewards) + c.anticipation_weight * torch.from_numpy(crs)
             + c.gamma * max_next)
    q = dqn.online(s).gather(1, a.unsqueeze(1)).squeeze(1)
    loss = nn.functional.mse_loss(q, y)
    dqn.opt.zero_grad(set_to_none=True)
    loss.backward()
    dqn.opt.step()
    dqn.steps += 1
    if c.target_sync_steps > 0 and dqn.steps % c.target_sync_steps == 0:
        dqn.sync_target()
    return float(loss.item())


@torch.inference_mode()
def module_predict(model: LstmPredictor, window: np.ndarray) -> np.ndarray:
    """``LstmPredictor.predict`` through the modules' forward (eval mode, inference mode)."""
    x = torch.as_tensor(window, dtype=torch.float32).unsqueeze(0)
    return model.norm.unstandardize_target(model(model.norm.standardize_input(x))).numpy()[0]


def python_round(d: Path, inputs: dict[str, np.ndarray], steps: dict[str, int], warmup: int,
                 seed: int) -> dict:
    torch.manual_seed(seed)  # the dropout masks
    out: dict = {}
    # (a) LSTM training step, as arena_agent.train.train runs it.
    model = LstmPredictor.load(d / "lstm.safetensors")
    model.train()
    opt = optimizer(model, TrainConfig())
    xs = torch.from_numpy(inputs["lstm_windows"])
    ys = torch.from_numpy(inputs["lstm_targets"])
    k = [0]

    def lstm_step() -> float:
        i = k[0] % len(xs)
        k[0] += 1
        z = model(model.norm.standardize_input(xs[i]))
        loss = nn.functional.mse_loss(z, model.norm.standardize_target(ys[i]))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return loss.item()

    out["lstm_first_loss"] = lstm_step()
    for _ in range(warmup - 1):
        lstm_step()
    out["lstm_train_us"] = timed(steps["lstm_train"], lstm_step)

    # (b) DQN training step.
    dqn = Dqn.load(d / "dqn.safetensors", DqnConfig())
    dqn_batches = [
        tuple(np.ascontiguousarray(inputs[key][i]) for key in
              ("dqn_state", "dqn_action", "dqn_reward", "dqn_cr", "dqn_next_state"))
        for i in range(len(inputs["dqn_state"]))
    ]
    j = [0]

    def dqn_step() -> float:
        batch = dqn_batches[j[0] % len(dqn_batches)]
        j[0] += 1
        return autograd_dqn_step(dqn, *batch)

    out["dqn_first_loss"] = dqn_step()
    for _ in range(warmup - 1):
        dqn_step()
    out["dqn_train_us"] = timed(steps["dqn_train"], dqn_step)

    # (c) LSTM inference of one window, initial weights.
    model = LstmPredictor.load(d / "lstm.safetensors")
    window = inputs["infer_window"]
    out["prediction"] = module_predict(model, window).tolist()
    for _ in range(warmup):
        module_predict(model, window)
    out["lstm_infer_us"] = timed(steps["lstm_infer"], lambda: module_predict(model, window))
    return out


def rust_round(d: Path, steps: dict[str, int], warmup: int, seed: int) -> dict:
    args = [
        EXAMPLE, "--inputs", d / "inputs.safetensors", "--lstm", d / "lstm.safetensors",
        "--dqn", d / "dqn.safetensors", "--lstm-steps", steps["lstm_train"],
        "--dqn-steps", steps["dqn_train"], "--infer-steps", steps["lstm_infer"],
        "--warmup", warmup, "--seed", seed,
    ]
    # arena-nn starts no thread: the Rust side is single-threaded by construction.
    out = subprocess.run([str(a) for a in args], capture_output=True, text=True, check=True,
                         timeout=1200)
    return json.loads(out.stdout)


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, help="interleaved rounds (default 5, --quick 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="a few steps only (smoke test)")
    a = ap.parse_args()
    if a.quick:
        rounds, batches, warmup = a.rounds or 2, 2, 2
        steps = {"lstm_train": 5, "dqn_train": 20, "lstm_infer": 50}
    else:
        rounds, batches, warmup = a.rounds or 5, 8, 10
        steps = {"lstm_train": 200, "dqn_train": 1000, "lstm_infer": 2000}
    set_threads(1)
    build()
    py: dict[str, list[float]] = {key: [] for key, _, _ in BENCHES}
    rs: dict[str, list[float]] = {key: [] for key, _, _ in BENCHES}
    ratios: dict[str, list[float]] = {key: [] for key, _, _ in BENCHES}
    checks = []
    with tempfile.TemporaryDirectory(prefix="arena-bench-nn-") as tmp:
        d = Path(tmp)
        inputs = make_inputs(d, batches, a.seed)
        isa = json.loads(subprocess.run([str(EXAMPLE), "--info"], capture_output=True,
                                        text=True, check=True, timeout=60).stdout)["isa"]
        for r in range(rounds):
            p = python_round(d, inputs, steps, warmup, a.seed + r)
            q = rust_round(d, steps, warmup, a.seed + r)
            for key, _, _ in BENCHES:
                py[key] += p[f"{key}_us"]
                rs[key] += q[f"{key}_us"]
                ratios[key].append(statistics.median(q[f"{key}_us"])
                                   / statistics.median(p[f"{key}_us"]))
            checks.append((abs(p["dqn_first_loss"] - q["dqn_first_loss"]),
                           max(abs(x - y) for x, y in zip(p["prediction"], q["prediction"], strict=True)),
                           p["lstm_first_loss"], q["lstm_first_loss"]))

    print(f"machine: {cpu_model()}, {os.cpu_count()} logical CPUs; Rust ISA path {isa} "
          f"(Isa::detect); torch {torch.__version__} with {torch.get_num_threads()} thread, "
          f"Rust 1 thread; Python {platform.python_version()}")
    print(f"{rounds} interleaved rounds (PyTorch, then Rust), per round "
          f"{steps['lstm_train']} / {steps['dqn_train']} / {steps['lstm_infer']} timed calls "
          f"after {warmup} warm-up; medians over every timed call"
          + (" (--quick: not a measurement)" if a.quick else ""))
    print(f"{'benchmark':28}{'PyTorch µs':>12}{'Rust µs':>12}{'Rust/PyTorch':>14}"
          f"{'per round':>15}{'target':>9}  verdict")
    for key, label, target in BENCHES:
        p_med, r_med = statistics.median(py[key]), statistics.median(rs[key])
        ratio = r_med / p_med
        spread = f"{min(ratios[key]):.3f}-{max(ratios[key]):.3f}"
        verdict = "ok" if ratio <= target else "OVER"
        print(f"{label:28}{p_med:>12.1f}{r_med:>12.1f}{ratio:>14.3f}{spread:>15}"
              f"{'≤ ' + format(target, '.2f'):>9}  {verdict}")
    dl, dp = max(c[0] for c in checks), max(c[1] for c in checks)
    same = dl <= 1e-4 and dp <= 1e-4 and all(math.isfinite(c[2] + c[3]) for c in checks)
    print(f"checks: first DQN loss |Δ| ≤ {dl:.1e}, inference output |Δ| ≤ {dp:.1e} m; first "
          f"LSTM loss (own dropout masks) PyTorch {checks[0][2]:.4f}, Rust {checks[0][3]:.4f}"
          f"{'' if same else '  MISMATCH'}")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
