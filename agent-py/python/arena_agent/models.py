"""The paper's networks in PyTorch, with the Rust agent's file format (``agent-rs/nn``).

* :class:`QNetwork`: 11 → 50 → 50 → 50 → 3 with ReLU, as ``nn.Sequential`` under ``net``, so its
  tensors are ``net.0.weight`` … ``net.6.bias`` (weights ``[out, in]``): a ``--save-model`` file
  of either language loads into the other.
* :class:`LstmPredictor`: ``nn.LSTM(8, 50, num_layers=2, batch_first=True, dropout=0.3)`` under
  ``lstm`` (``weight_ih_l0`` …, gate order i, f, g, o) and ``nn.Linear(50, 4)`` under ``head`` on
  the last step's hidden state, plus the standardisation statistics as buffers under ``norm``
  (``norm.input_mean``, ``norm.input_std`` ``[8]``, ``norm.target_mean``, ``norm.target_std``
  ``[4]``), so a ``train-lstm`` file of either language loads with ``load_state_dict(strict=True)``.
  The network maps standardised inputs to standardised targets; :meth:`LstmPredictor.predict`
  takes raw windows and returns metres.
* :class:`Dqn`: the Q-network with its target network and ``torch.optim.Adam`` (the reference
  semantics of the Rust ``Adam``), trained on ``R + k·Cr + γ·max_a Q_target(s′, a)``.

The module definitions are those of ``agent-rs/nn/tests/fixtures/make_fixtures.py``, the PyTorch
reference the Rust networks are tested against.
"""

from __future__ import annotations

import copy
import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file
from torch import nn

from arena_agent._native import (
    FEATURE_LEN,
    LSTM_INPUTS,
    N_ACTIONS,
    STATE_LEN,
    TARGET_LEN,
    WINDOW_LEN,
)

MIN_STD = 1e-6
"""Standard deviations below this are replaced by 1 (as ``arena_nn::norm::MIN_STD``)."""


def set_threads(n: int | None = None) -> None:
    """Makes PyTorch use ``n`` threads (default: ``$ARENA_TORCH_THREADS`` or 1; more threads are
    slower for networks this small)."""
    if n is None:
        n = int(os.environ.get("ARENA_TORCH_THREADS", "1"))
    torch.set_num_threads(n)


class QNetwork(nn.Module):
    """The paper's Q-network: the state (11) to one Q-value per action (3)."""

    def __init__(self, hidden: int = 50):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(STATE_LEN, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, N_ACTIONS),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class Normalization(nn.Module):
    """Per-feature mean and standard deviation of the LSTM's inputs and targets (buffers:
    saved and loaded with the weights). Identity statistics turn standardisation off."""

    input_mean: torch.Tensor
    input_std: torch.Tensor
    target_mean: torch.Tensor
    target_std: torch.Tensor

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("input_mean", torch.zeros(FEATURE_LEN))
        self.register_buffer("input_std", torch.ones(FEATURE_LEN))
        self.register_buffer("target_mean", torch.zeros(TARGET_LEN))
        self.register_buffer("target_std", torch.ones(TARGET_LEN))

    @torch.no_grad()
    def fit(self, windows: np.ndarray, targets: np.ndarray) -> None:
        """Fits the statistics as ``Normalization::fit`` does: inputs over every time step of
        every window, targets over the targets; population std (ddof 0) in float64; a std
        below :data:`MIN_STD` becomes 1."""
        if len(windows) == 0 or len(targets) == 0:
            raise ValueError("cannot fit statistics to no data")
        for mean_buf, std_buf, data in (
            (self.input_mean, self.input_std, windows.reshape(-1, FEATURE_LEN)),
            (self.target_mean, self.target_std, targets.reshape(-1, TARGET_LEN)),
        ):
            x = data.astype(np.float64)
            mean = x.mean(axis=0)
            std = np.sqrt(((x - mean) ** 2).mean(axis=0))
            std = np.where(std < MIN_STD, 1.0, std)
            mean_buf.copy_(torch.from_numpy(mean.astype(np.float32)))
            std_buf.copy_(torch.from_numpy(std.astype(np.float32)))

    def standardize_input(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.input_mean) / self.input_std

    def standardize_target(self, y: torch.Tensor) -> torch.Tensor:
        return (y - self.target_mean) / self.target_std

    def unstandardize_target(self, z: torch.Tensor) -> torch.Tensor:
        return z * self.target_std + self.target_mean


class LstmPredictor(nn.Module):
    """The LSTM position predictor: a window of 20 × 8 features to (x1, y1, x2, y2) at t + 1."""

    def __init__(self, hidden: int = 50, layers: int = 2, dropout: float = 0.3,
                 inputs: str = "observed"):
        super().__init__()
        self.inputs = inputs
        """What the (v, ω) inputs mean: "observed" or "action" (``train-lstm --inputs``), saved
        as the file's ``"inputs"`` metadata (absent when read: observed)."""
        self.lstm = nn.LSTM(
            FEATURE_LEN, hidden, num_layers=layers, batch_first=True, dropout=dropout
        )
        self.head = nn.Linear(hidden, TARGET_LEN)
        self.norm = Normalization()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Standardised windows ``[B, T, 8]`` to standardised targets ``[B, 4]``."""
        out, _ = self.lstm(x)
        return self.head(out[:, -1])

    @torch.inference_mode()
    def predict(self, windows: np.ndarray | torch.Tensor) -> np.ndarray:
        """Raw windows ``[T, 8]`` or ``[B, T, 8]`` to positions in metres (``[4]`` or ``[B, 4]``),
        in eval mode (no dropout) whatever the module's mode.

        The per-tick path: the LSTM kernel is called directly (``torch._VF.lstm``, what
        ``nn.LSTM.forward`` calls, without the module's per-call checks and zero states), and
        the standardisation and head are tensor operations; ``test_models.py`` checks it
        equals the modules' forward bit for bit."""
        x = torch.as_tensor(windows, dtype=torch.float32)
        single = x.dim() == 2
        if single:
            x = x.unsqueeze(0)
        lstm, norm = self.lstm, self.norm
        zeros = torch.zeros(lstm.num_layers, x.shape[0], lstm.hidden_size)
        out = torch._VF.lstm(  # type: ignore[attr-defined]
            (x - norm.input_mean) / norm.input_std,
            (zeros, zeros),
            lstm._flat_weights,
            lstm.bias,
            lstm.num_layers,
            0.0,  # dropout: eval mode
            False,  # training
            lstm.bidirectional,
            lstm.batch_first,
        )[0]
        z = torch.addmm(self.head.bias, out[:, -1], self.head.weight.t())
        y = (z * norm.target_std + norm.target_mean).numpy()
        return y[0] if single else y

    def save(self, path: str | Path) -> None:
        """Writes the model and its statistics as safetensors (the Rust agent's format)."""
        tensors = {k: v.detach().contiguous() for k, v in self.state_dict().items()}
        save_file(tensors, str(path), metadata={"format": "arena-lstm", "inputs": self.inputs})

    @staticmethod
    def load(path: str | Path, dropout: float = 0.3) -> LstmPredictor:
        """Reads a model written by either language; the hidden width and the number of layers
        come from the file, every tensor must be used (``strict=True``); ``inputs`` from its
        metadata (absent: "observed")."""
        state = load_file(str(path))
        with safe_open(str(path), framework="pt") as f:
            metadata = f.metadata() or {}
        inputs = metadata.get("inputs", "observed")
        if inputs not in LSTM_INPUTS:
            raise ValueError(f"{path}: unknown LSTM inputs {inputs!r} (expected one of "
                             f"{', '.join(LSTM_INPUTS)})")
        hidden = state["lstm.weight_hh_l0"].shape[1]
        layers = 0
        while f"lstm.weight_ih_l{layers}" in state:
            layers += 1
        model = LstmPredictor(hidden, layers, dropout if layers > 1 else 0.0, inputs)
        model.load_state_dict({k: v.float() for k, v in state.items()}, strict=True)
        model.eval()
        return model


@dataclass
class DqnConfig:
    """Hyper-parameters of a :class:`Dqn` (docs/design.md §2, as ``arena_nn::DqnConfig``)."""

    gamma: float = 0.9
    """Discount γ."""
    lr: float = 0.0075
    """Adam learning rate α."""
    batch_size: int = 32
    """Minibatch size."""
    target_sync_steps: int = 1000
    """Copy the online network into the target network every this many train steps; 0 means no
    target network (targets use the online network as it is before the update)."""
    loss: str = "mse"
    """Loss on the taken action's Q-value: mse (default) or huber (δ = 1)."""
    hidden: int = 50
    """Width of the three hidden layers."""
    anticipation_weight: float = 1.0
    """Weight k of Cr in the target r + k·Cr + γ·max Q(s′)."""


class Dqn:
    """The Q-network with its target network and Adam optimiser."""

    def __init__(self, config: DqnConfig, online: QNetwork | None = None):
        if config.loss not in ("mse", "huber"):
            raise ValueError(f"unknown DQN loss {config.loss!r}: expected mse or huber")
        self.config = config
        self.online = online if online is not None else QNetwork(config.hidden)
        self.target = copy.deepcopy(self.online).requires_grad_(False)
        # fused: the same algorithm in one kernel per step (~30 % faster here than the loop).
        self.opt = torch.optim.Adam(self.online.parameters(), lr=config.lr, fused=True)
        self._adam: tuple[list[torch.Tensor], ...] | None = None
        self._online_layers = self._layers(self.online)
        self._target_layers = self._layers(self.target)
        self.steps = 0
        self.track_relu_margin = False
        """When set (the twin tests), each train step also records ``relu_margin``."""
        self.relu_margin: float | None = None
        """The smallest |pre-activation| of a hidden unit over the last train step's batch: where
        it is within rounding of 0, two libraries may disagree on ReLU's derivative."""

    @staticmethod
    def load(path: str | Path, config: DqnConfig) -> Dqn:
        """Reads a network written by either language; the hidden width comes from the file.
        The target network starts as a copy, the optimiser fresh."""
        state = load_file(str(path))
        hidden, inputs = state["net.0.weight"].shape
        if inputs != STATE_LEN:
            raise ValueError(f"{path}: net.0.weight has {inputs} inputs, expected {STATE_LEN}")
        config = dataclasses.replace(config, hidden=hidden)
        online = QNetwork(hidden)
        online.load_state_dict({k: v.float() for k, v in state.items()}, strict=True)
        return Dqn(config, online)

    def save(self, path: str | Path) -> None:
        """Writes the online network as safetensors (the Rust agent's names)."""
        tensors = {k: v.detach().contiguous() for k, v in self.online.state_dict().items()}
        save_file(tensors, str(path), metadata={"format": "arena-dqn"})

    @staticmethod
    def _layers(net: QNetwork) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """(weight, bias) of each linear layer: the tensors themselves, which loading and target
        synchronisation update in place."""
        return [(m.weight, m.bias) for m in net.net if isinstance(m, nn.Linear)]

    @torch.inference_mode()
    def q_values(self, state: np.ndarray) -> np.ndarray:
        """Q(s, ·) of the online network, float32 ``[3]`` (the layers applied directly: the
        module call costs more than the network here)."""
        h = torch.from_numpy(state)
        layers = self._online_layers
        for i, (w, b) in enumerate(layers):
            h = torch.addmv(b, w, h)
            if i + 1 < len(layers):
                h = torch.relu_(h)
        return h.numpy()

    def sync_target(self) -> None:
        """Copies the online network into the target network now."""
        self.target.load_state_dict(self.online.state_dict())

    def train_step(
        self,
        states: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        crs: np.ndarray,
        next_states: np.ndarray,
    ) -> float:
        """One gradient step on a batch (arrays as ``ReplayBuffer.sample`` returns them): target
        y = r + k·Cr + γ·max_a Q_target(s′, a) without gradient, loss on Q(s, a_taken) averaged
        over the batch, Adam step; syncs the target network every ``target_sync_steps`` steps.
        Returns the loss before the step.

        The gradients are back-propagated by hand through the four linear layers and three ReLUs
        (no autograd graph per tick, the cost of this step for a network this small);
        ``test_models.py`` checks them against autograd's on the same batches, and the step
        against the PyTorch reference fixtures."""
        c = self.config
        with torch.no_grad():
            s = torch.from_numpy(states)
            a = torch.from_numpy(actions).unsqueeze(1)
            h = torch.from_numpy(next_states)
            target_layers = (self._target_layers if c.target_sync_steps > 0
                             else self._online_layers)
            for i, (w, b) in enumerate(target_layers):
                h = torch.addmm(b, h, w.t())
                if i + 1 < len(target_layers):
                    h = torch.relu_(h)
            y = (
                torch.from_numpy(rewards)
                + c.anticipation_weight * torch.from_numpy(crs)
                + c.gamma * h.max(dim=1).values
            )
            layers = self._online_layers
            inputs, pre = [s], []
            h = s
            for i, (w, b) in enumerate(layers):
                z = torch.addmm(b, h, w.t())
                if i + 1 < len(layers):
                    pre.append(z)
                    h = torch.relu(z)
                    inputs.append(h)
                else:
                    h = z
            if self.track_relu_margin:
                self.relu_margin = min(float(z.abs().min()) for z in pre)
            d = h.gather(1, a).squeeze(1) - y
            n = d.shape[0]
            if c.loss == "mse":
                loss = d.square().mean()
                grad_q = d * (2.0 / n)
            else:
                loss = torch.where(d.abs() < 1.0, 0.5 * d.square(), d.abs() - 0.5).mean()
                grad_q = d.clamp(-1.0, 1.0) / n
            grad = torch.zeros_like(h).scatter_(1, a, grad_q.unsqueeze(1))
            for i in range(len(layers) - 1, -1, -1):
                w, b = layers[i]
                w.grad = grad.t().mm(inputs[i])
                b.grad = grad.sum(0)
                if i > 0:
                    # ReLU's backward, as autograd computes it (0 where z ≤ 0).
                    grad = torch.ops.aten.threshold_backward(grad.mm(w), pre[i - 1], 0)
        self._adam_step()
        self.steps += 1
        if c.target_sync_steps > 0 and self.steps % c.target_sync_steps == 0:
            self.sync_target()
        return float(loss)

    def _adam_step(self) -> None:
        """``self.opt.step()``: the first call through the optimiser (which creates its state),
        the next ones straight to the same fused kernel with the same arguments — what
        ``torch.optim.adam._fused_adam`` does for one CPU float32 group, without the per-call
        grouping and checks (a fifth of this step's cost here); ``test_models.py`` checks that
        both give the same weights bit for bit."""
        if self._adam is None:
            self.opt.step()
            group = self.opt.param_groups[0]
            params = list(group["params"])
            state = [self.opt.state[p] for p in params]
            self._adam = (
                params,
                [st["exp_avg"] for st in state],
                [st["exp_avg_sq"] for st in state],
                [st["step"] for st in state],
            )
            return
        params, exp_avgs, exp_avg_sqs, steps = self._adam
        group = self.opt.param_groups[0]
        beta1, beta2 = group["betas"]
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(  # type: ignore[attr-defined]
            params,
            [p.grad for p in params],
            exp_avgs,
            exp_avg_sqs,
            [],
            steps,
            amsgrad=False,
            lr=group["lr"],
            beta1=beta1,
            beta2=beta2,
            weight_decay=group["weight_decay"],
            eps=group["eps"],
            maximize=False,
            grad_scale=None,
            found_inf=None,
        )


__all__ = [
    "MIN_STD",
    "WINDOW_LEN",
    "Dqn",
    "DqnConfig",
    "LstmPredictor",
    "Normalization",
    "QNetwork",
    "set_threads",
]
