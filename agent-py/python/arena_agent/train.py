"""``train-lstm`` in PyTorch: fit the LSTM predictor on recorded histories, with the Rust
``arena-agent train-lstm``'s options, procedure and files.

Same data (the history CSVs, windowed by the Rust core: 20 consecutive ticks, never across a
gap, next tick's positions as target), same split (the last ``round(n · val_fraction)`` windows
validate), same statistics (fitted on the training split), same loss (MSE of standardised
targets), optimiser (``torch.optim.Adam`` with L2 ``weight_decay``), dropout, per-epoch report,
early stopping and model file. The shuffling and dropout masks come from PyTorch's generator, so
the weights differ from Rust's.

Beside the model, the records of ``arena-records`` (written by the native module, which parses
them into the Rust types first, so this file states values, never the format): ``<model>.json``
(``LstmOutcome``, atomically, at the end) and ``<model>.losses.csv`` (``EpochLoss`` rows, one per
epoch as it ends).
"""

from __future__ import annotations

import copy
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from arena_agent._native import (
    EPOCH_LOSS_HEADER,
    SCHEMA_VERSION,
    WINDOW_LEN,
    derive_seed,
    epoch_loss_row,
    load_windows,
    losses_csv_path,
    lstm_outcome_path,
    write_lstm_outcome,
)
from arena_agent.models import LstmPredictor


@dataclass
class TrainConfig:
    """Training hyper-parameters; the defaults are the paper's (as ``arena_nn::TrainConfig``)."""

    epochs: int = 50
    """Passes over the training split."""
    batch_size: int = 32
    """Minibatch size (the last batch of an epoch may be smaller)."""
    lr: float = 5e-4
    """Adam learning rate."""
    weight_decay: float = 1e-5
    """Adam L2 weight decay (PyTorch semantics)."""
    val_fraction: float = 0.2
    """Fraction of the samples, from the end (chronological split), held out for validation."""
    early_stopping: int | None = None
    """Stop after N epochs without a lower validation loss and restore the best epoch's weights."""
    inputs: str = "observed"
    """What the (v, ω) inputs are (``--inputs``): "observed" (the paper) or "action" (each row's
    replaced by the next row's, ``arena_core::action_conditioned_windows``); recorded in the
    model's metadata and in the outcome's settings."""
    seed: int = 0
    """Seed of the training: the initialisation (with the dropout masks, drawn after it from
    PyTorch's global generator) uses ``derive_seed(seed, "lstm_weights", 0)``, the batch order
    ``derive_seed(seed, "lstm_batches", 0)`` (as the Rust ``train-lstm``)."""


@dataclass
class EpochReport:
    """What one epoch achieved."""

    epoch: int
    train_loss: float
    val_loss: float | None
    val_rmse: float | None


@dataclass
class TrainOutcome:
    """The result of :func:`train_lstm`, for printing."""

    samples: int
    n_train: int
    n_val: int
    epochs: list[EpochReport] = field(default_factory=list)
    stopped_early: bool = False
    final_val_rmse: float | None = None
    baseline_rmse_m: float | None = None
    losses_csv: Path | None = None
    outcome_json: Path | None = None


def _round_half_away(x: float) -> int:
    return int(math.floor(x + 0.5))


def baseline_rmse(inputs: np.ndarray, targets: np.ndarray, val_fraction: float) -> float | None:
    """Constant-velocity RMSE over the validation split (the bar the LSTM has to clear)."""
    n_val = _round_half_away(len(inputs) * val_fraction)
    start = len(inputs) - n_val
    if n_val == 0:
        return None
    a, b = inputs[start:, -2], inputs[start:, -1]
    cols = [2, 3, 5, 6]  # self x, y, other x, y among v, ω, self x, y, θ, other x, y, θ
    predicted = 2.0 * b[:, cols] - a[:, cols]
    diff = (predicted - targets[start:]).astype(np.float64)
    return float(np.sqrt((diff**2).mean()))


def evaluate(
    model: LstmPredictor, windows: torch.Tensor, targets: torch.Tensor
) -> tuple[float, float] | None:
    """(standardised MSE, RMSE in metres) in eval mode, None for an empty set."""
    if len(windows) == 0:
        return None
    model.eval()
    with torch.no_grad():
        z = torch.cat([model(model.norm.standardize_input(w)) for w in windows.split(512)])
        ys = model.norm.standardize_target(targets)
        p = model.norm.unstandardize_target(z)
        mse = ((z - ys).double() ** 2).mean().item()
        rmse = math.sqrt(((p - targets).double() ** 2).mean().item())
    return mse, rmse


def optimizer(model: LstmPredictor, config: TrainConfig) -> torch.optim.Adam:
    """``torch.optim.Adam`` with L2 weight decay (fused: the same algorithm, one kernel)."""
    return torch.optim.Adam(
        model.parameters(), lr=config.lr, weight_decay=config.weight_decay, fused=True
    )


def train(
    model: LstmPredictor,
    inputs: np.ndarray,
    targets: np.ndarray,
    config: TrainConfig,
    on_epoch: Callable[[EpochReport], None] = lambda _: None,
) -> TrainOutcome:
    """Trains ``model`` on raw windows ``[n, 20, 8]`` → raw targets ``[n, 4]`` (see the module
    docs); the statistics are refitted on the training split first."""
    if len(inputs) != len(targets):
        raise ValueError(f"{len(inputs)} windows but {len(targets)} targets")
    if config.batch_size <= 0 or not 0.0 <= config.val_fraction < 1.0:
        raise ValueError("batch_size must be > 0 and val_fraction in [0, 1)")
    n = len(inputs)
    n_val = _round_half_away(n * config.val_fraction)
    n_train = n - n_val
    if n_train == 0:
        raise ValueError("no training samples")
    model.norm.fit(inputs[:n_train], targets[:n_train])
    x = torch.from_numpy(np.ascontiguousarray(inputs, dtype=np.float32))
    y = torch.from_numpy(np.ascontiguousarray(targets, dtype=np.float32))
    train_x, val_x = x[:n_train], x[n_train:]
    train_y, val_y = y[:n_train], y[n_train:]
    opt = optimizer(model, config)
    generator = torch.Generator().manual_seed(derive_seed(config.seed, "lstm_batches", 0))
    outcome = TrainOutcome(samples=n, n_train=n_train, n_val=n_val)
    best: tuple[float, int, dict] | None = None
    for epoch in range(1, config.epochs + 1):
        model.train()
        order = torch.randperm(n_train, generator=generator)
        loss_sum = 0.0
        for batch in order.split(config.batch_size):
            z = model(model.norm.standardize_input(train_x[batch]))
            loss = nn.functional.mse_loss(z, model.norm.standardize_target(train_y[batch]))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            loss_sum += loss.item() * len(batch)
        ev = evaluate(model, val_x, val_y)
        report = EpochReport(
            epoch=epoch,
            train_loss=loss_sum / n_train,
            val_loss=None if ev is None else ev[0],
            val_rmse=None if ev is None else ev[1],
        )
        on_epoch(report)
        outcome.epochs.append(report)
        if config.early_stopping is not None and report.val_loss is not None:
            if best is None or report.val_loss < best[0]:
                best = (report.val_loss, epoch, copy.deepcopy(model.state_dict()))
            elif epoch - best[1] >= config.early_stopping:
                outcome.stopped_early = True
                break
    if best is not None and best[1] != outcome.epochs[-1].epoch:
        model.load_state_dict(best[2])
    ev = evaluate(model, val_x, val_y)
    outcome.final_val_rmse = None if ev is None else ev[1]
    model.eval()
    return outcome


def train_lstm(
    data: Sequence[Path],
    out: Path,
    config: TrainConfig,
    losses_csv: Path | None = None,
    on_epoch: Callable[[EpochReport], None] = lambda _: None,
) -> TrainOutcome:
    """Reads the histories, trains a fresh predictor (seeded from ``config.seed``), writes the
    loss CSV as it goes, then the model and ``<model>.json``."""
    started = time.monotonic()
    inputs, targets, _torn = load_windows([str(p) for p in data], WINDOW_LEN, config.inputs)
    if len(inputs) == 0:
        raise ValueError(f"no complete {WINDOW_LEN}-tick window in {[str(p) for p in data]}")
    losses_csv = losses_csv or losses_csv_path(out)
    losses_csv.parent.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(derive_seed(config.seed, "lstm_weights", 0))
    model = LstmPredictor(inputs=config.inputs)
    with open(losses_csv, "w", encoding="utf-8") as csv:
        csv.write(EPOCH_LOSS_HEADER)

        def report(epoch: EpochReport) -> None:
            csv.write(epoch_loss_row(epoch.epoch, epoch.train_loss, epoch.val_loss,
                                     epoch.val_rmse))
            csv.flush()
            on_epoch(epoch)

        outcome = train(model, inputs, targets, config, report)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    outcome.baseline_rmse_m = baseline_rmse(inputs, targets, config.val_fraction)
    outcome.losses_csv = losses_csv
    outcome.outcome_json = lstm_outcome_path(out)
    record = {
        "schema_version": SCHEMA_VERSION,
        "language": "python",
        "data": [str(p) for p in data],
        "settings": {
            "epochs": config.epochs,
            "batch_size": config.batch_size,
            "lr": config.lr,
            "weight_decay": config.weight_decay,
            "val_fraction": config.val_fraction,
            "early_stopping": config.early_stopping,
            "inputs": config.inputs,
        },
        "seed": config.seed,
        "train_samples": outcome.n_train,
        "val_samples": outcome.n_val,
        "epochs_run": len(outcome.epochs),
        "test_rmse_m": outcome.final_val_rmse,
        "baseline_rmse_m": outcome.baseline_rmse_m,
        "wall_secs": time.monotonic() - started,
    }
    write_lstm_outcome(outcome.outcome_json, json.dumps(record, allow_nan=False))
    return outcome
