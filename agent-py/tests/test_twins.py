"""The twin agents agree: the Rust ``arena-agent`` and the Python ``python -m arena_agent``, both
started as real processes with the same flags (their hidden ``twin`` subcommand), decide the same
recorded observation stream (what robot 1 received in a live ``arena serve`` run) from the same
DQN weights file (PyTorch's initial weights for seed 7, PyTorch names) and the same seeds, and
must print, every tick, the same command, state, reward, Cr, k_t and self-identification, and
Q-values, action probabilities and losses equal within float tolerances (until a ReLU
discontinuity, below).

**Tolerances, and why.** Everything but the networks is the same Rust code in both (state,
reward, Cr from a prediction, the Boltzmann draw, the replay batches, the RNG streams): those
must be equal bit for bit, every tick. The networks are f32 in two libraries (arena-nn's
hand-written kernels; PyTorch's), which round differently, and training
carries the differences from tick to tick: Q-values must agree within ``Q_ATOL`` (absolute; |Q|
stays below ~2 here), π(·|s) within ``P_ATOL``, each training step's loss within ``LOSS_RTOL``
(relative), LSTM predictions within ``PREDICTION_ATOL`` (the networks' documented 1e-5). Over
1 200 ticks (1 100 training steps, 5 target syncs, the anticipation test) the largest differences
measured are |ΔQ| 3.5e-6, |Δπ| 5.9e-7, a relative loss difference of 1.9e-6 and |Δprediction|
1.2e-7 m (each test prints its own): the tolerances leave a margin of about 17× or more.

What breaks this is not drift but a discontinuity: ReLU's derivative. When a hidden unit's
pre-activation for a sample of a training batch lies within rounding of 0, one library
back-propagates through the unit and the other does not, the two steps differ by O(lr), and
training amplifies it. Such an event is a property of one (stream, seed, library) triple, not of
the code, so the test does not dodge it by choosing seeds: the Python twin reports, every train
step, the smallest |pre-activation| of a hidden unit over the batch (``relu_margin``), and a
parting is accepted as a discontinuity only if that tick's step had one within ``RELU_EVIDENCE``
times the largest |ΔQ| met before (the drift bounds how far the two libraries' pre-activations
are apart); the comparison of the networks then stops there, after at least ``MIN_TRAINED``
agreeing train steps. Anything else — a jump without such a pre-activation — fails with both
sides' numbers. Measured (the tests print theirs) on an AMD EPYC with AVX2 (where a stream parts
depends on the machine's kernels; the same figures with the Python step's gradients from
autograd and from the hand back-propagation, which give the same bits): the plain DQN stream
agrees over all 1 200 ticks (|ΔQ| ≤ 4.0e-6, |Δπ| ≤ 4.0e-7, relative loss difference ≤ 2.9e-6);
with LSTM anticipation the twins part at tick 664 after a step with a pre-activation 7.5e-9 from
0 (|ΔQ| before ≤ 1.1e-6, 565 steps, |Δprediction| ≤ 1.2e-7 m).

Both draw from the same RNG stream, so each tick's uniform draw is the same number (checked);
an action may then differ only if that draw fell between the two languages' positions of a
boundary between two actions' cumulative probabilities (boundaries that rounding moves by at
most |Δπ|; on these streams no draw came closer to a boundary than 1.0e-4, 170× the largest
|Δπ|), a Cr only if the predicted separation fell within rounding of a threshold. Either fails
the test with the tick, the draw, the boundary and both sides' numbers (from there on the replay
buffers hold different actions), not as a mismatch of unknown cause. The inputs are
deterministic (a seeded lockstep run; one PyTorch thread), so on a given machine a run either
always meets this or never does.
"""

from __future__ import annotations

import json
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import arena_agent as aa
import numpy as np
import pytest
import torch
from arena_agent.models import Dqn, DqnConfig
from arena_agent.twin import write_observations
from harness import PYTHON, ROOT, binary, record_observations

TICKS = 1200
WARMUP = 100
LSTM = ROOT / "agent-rs" / "nn" / "tests" / "fixtures" / "lstm_torch.safetensors"

Q_ATOL = 1e-4
P_ATOL = 1e-5
LOSS_RTOL = 1e-4
PREDICTION_ATOL = 1e-5
SYNC = 200  # target syncs at ticks 300, 500, ... (5 of them)
RELU_EVIDENCE = 10.0
"""A parting is a ReLU discontinuity when its tick's train step had a pre-activation within
this many times the largest |ΔQ| met so far of 0 (the networks' drift bounds the pre-activations'
difference to about that order)."""
MIN_TRAINED = 100
"""Train steps that must agree before a parting (else the test says nothing)."""


@pytest.fixture(scope="module")
def stream(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("twins")
    path = d / "observations.bin"
    write_observations(path, record_observations(d, TICKS, seed=3))
    return path


@pytest.fixture(scope="module")
def initial_dqn(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The weights a fresh Python learner with seed 7 starts from (PyTorch's init)."""
    path = tmp_path_factory.mktemp("dqn") / "initial.safetensors"
    torch.manual_seed(7)
    Dqn(DqnConfig()).save(path)
    return path


def twins(stream: Path, *flags: object) -> tuple[list[dict], list[dict], float, float]:
    """Both agents' lines for ``flags``, and each one's wall time."""
    common = ["--robot", "1", "--observations", stream, *flags]
    out = []
    for command in ([binary("arena-agent"), "twin"], [PYTHON, "-m", "arena_agent", "twin"]):
        start = time.monotonic()
        p = subprocess.run([str(a) for a in [*command, *common]], capture_output=True,
                           text=True, timeout=300, check=False)
        assert p.returncode == 0, f"{command}: {p.stderr}"
        out.append(([json.loads(line) for line in p.stdout.splitlines()],
                    time.monotonic() - start))
    (rust, rust_secs), (python, python_secs) = out
    assert len(rust) == len(python) == TICKS
    return rust, python, rust_secs, python_secs


@dataclass
class Agreement:
    """The largest differences met (the evidence behind the tolerances)."""

    ticks: int = 0
    trained: int = 0
    q: float = 0.0
    p: float = 0.0
    loss_rel: float = 0.0
    prediction: float = 0.0
    boundary: float = 1.0
    """Closest approach of a draw to a boundary between two actions' cumulative probabilities."""
    boundary_tick: int = -1
    actions: list[int] = field(default_factory=lambda: [0, 0, 0])
    parted_tick: int | None = None
    """Where the networks parted at a ReLU discontinuity (None: they agreed to the end)."""
    parted_margin: float = 0.0
    """The smallest |pre-activation| of the train step of ``parted_tick``."""

    def __str__(self) -> str:
        return (f"{self.ticks} ticks ({self.trained} trained), actions {self.actions}: "
                f"max |dQ| {self.q:.2e}, max |dp| {self.p:.2e}, max rel dloss "
                f"{self.loss_rel:.2e}, max |dprediction| {self.prediction:.2e} m; closest draw "
                f"to a boundary {self.boundary:.2e} (tick {self.boundary_tick})"
                + ("" if self.parted_tick is None else
                   f"; parted at tick {self.parted_tick} after a train step with a ReLU "
                   f"pre-activation {self.parted_margin:.1e} from 0"))


def boundary_report(tick: int, r: dict, p: dict) -> str:
    """Why the actions of one tick differ: where the (common) draw fell."""
    ar, ap = r["telemetry"]["action"], p["telemetry"]["action"]
    cr, cp = np.cumsum(r["probabilities"]), np.cumsum(p["probabilities"])
    k = min(ar, ap)  # the boundary between actions k and k + 1
    u = r["draw"]
    lo, hi = sorted((cr[k], cp[k]))
    kind = (f"the draw fell between the two languages' positions of that boundary, which "
            f"rounding moved by {hi - lo:.3e}" if lo <= u < hi
            else "NOT explained by the boundary's move (the draw is outside it)")
    return (f"tick {tick}: Rust chose action {ar}, Python {ap}: {kind}. Draw {u!r}; cumulative "
            f"probability of actions 0..{k}: Rust {cr[k]!r}, Python {cp[k]!r}; probabilities "
            f"Rust {r['probabilities']}, Python {p['probabilities']}; Q Rust "
            f"{r['telemetry']['q_values']}, Python {p['telemetry']['q_values']}. The twins "
            "diverge from here (their replay buffers differ).")


def cr_report(tick: int, r: dict, p: dict, metric: str) -> str:
    """Why Cr of one tick differs: the predicted separation against the thresholds."""
    d = [aa.metric_distance(metric, (x[0], x[1]), (x[2], x[3]))
         for x in (r["telemetry"]["prediction"], p["telemetry"]["prediction"])]
    return (f"tick {tick}: Cr Rust {r['telemetry']['cr']}, Python {p['telemetry']['cr']}: "
            f"predicted {metric} separation Rust {d[0]!r}, Python {d[1]!r} (thresholds 0.225, "
            f"0.45); predictions Rust {r['telemetry']['prediction']}, Python "
            f"{p['telemetry']['prediction']}")


def compare_learners(rust: list[dict], python: list[dict], metric: str) -> Agreement:
    """Compares tick by tick until the end, or until the networks part at a ReLU discontinuity
    (then ``parted_tick`` says where and the rest is not compared: from there the two learners
    legitimately train different networks)."""
    a = Agreement()
    for r, p in zip(rust, python, strict=True):
        t = r["tick"]
        assert p["tick"] == t
        rt, pt = r["telemetry"], p["telemetry"]
        assert set(rt) == set(pt), f"tick {t}: fields {sorted(rt)} vs {sorted(pt)}"
        # The core's numbers: bit for bit.
        assert np.array_equal(np.float32(r["state"]), np.float32(p["state"])), f"tick {t}: state"
        for key in ("self_index", "reward", "k_t"):
            assert rt.get(key) == pt.get(key), f"tick {t}: {key} {rt.get(key)} vs {pt.get(key)}"
        if "prediction" in rt:
            dp = np.max(np.abs(np.array(rt["prediction"]) - pt["prediction"]))
            assert dp <= PREDICTION_ATOL, f"tick {t}: predictions differ by {dp}"
            a.prediction = max(a.prediction, dp)
            if rt["cr"] != pt["cr"]:
                pytest.fail(cr_report(t, r, p, metric))
        elif "cr" in rt:  # hindsight: from the observed positions, the core's number
            assert rt["cr"] == pt["cr"], f"tick {t}: hindsight Cr {rt['cr']} vs {pt['cr']}"
        # The same RNG stream: the same draw (times the probabilities' sum, equal to rounding).
        assert abs(r["draw"] - p["draw"]) <= 1e-12, f"tick {t}: draws {r['draw']}, {p['draw']}"
        # The networks': within tolerance.
        dq = np.max(np.abs(np.array(rt["q_values"]) - pt["q_values"]))
        dprob = np.max(np.abs(np.array(r["probabilities"]) - p["probabilities"]))
        rel = 0.0
        if "loss" in rt:
            rel = abs(rt["loss"] - pt["loss"]) / max(abs(rt["loss"]), 1e-12)
            a.trained += 1
        if dq > Q_ATOL or dprob > P_ATOL or rel > LOSS_RTOL:
            # A ReLU discontinuity: this tick's train step (whose weights gave these Q-values: a
            # learner trains, then evaluates Q(s_t)) had a hidden pre-activation within the
            # networks' drift of 0.
            margin = p.get("relu_margin")
            if margin is not None and margin <= RELU_EVIDENCE * max(a.q, 1e-7):
                a.parted_tick, a.parted_margin = t, margin
                break
            pytest.fail(
                f"tick {t}: the networks part: |dQ| {dq:.2e} (tolerance {Q_ATOL}, largest "
                f"before {a.q:.2e}), |dp| {dprob:.2e} ({P_ATOL}; {a.p:.2e}), relative dloss "
                f"{rel:.2e} ({LOSS_RTOL}; {a.loss_rel:.2e}); Q Rust {rt['q_values']}, Python "
                f"{pt['q_values']}; smallest |ReLU pre-activation| of this tick's train step: "
                f"{margin}. Either a real difference between the learners or a ReLU "
                "pre-activation within rounding of 0 in a training batch (see the module's "
                "documentation: then the first excess is small and the one before tiny)")
        a.q, a.p, a.loss_rel = max(a.q, dq), max(a.p, dprob), max(a.loss_rel, rel)
        inner = np.cumsum(r["probabilities"])[:-1]
        margin = float(np.min(np.abs(inner - r["draw"])))
        if margin < a.boundary:
            a.boundary, a.boundary_tick = margin, t
        if rt["action"] != pt["action"]:
            pytest.fail(boundary_report(t, r, p))
        assert (r["linear_mps"], r["angular_radps"]) == (p["linear_mps"], p["angular_radps"])
        a.actions[rt["action"]] += 1
        a.ticks += 1
    return a


def test_dqn_twins_agree_over_warmup_and_training(stream: Path, initial_dqn: Path) -> None:
    rust, python, rs, ps = twins(stream, "--policy", "dqn", "--seed", "7", "--warmup-steps",
                                 WARMUP, "--target-sync-steps", SYNC, "--load-model", initial_dqn)
    a = compare_learners(rust, python, "euclidean")
    if a.parted_tick is None:
        assert a.trained == TICKS - WARMUP  # a transition per tick after the first, a step each
    assert a.trained >= MIN_TRAINED, a
    assert min(a.actions) > 0, a
    print(f"DQN twins (Rust {rs:.1f} s, Python {ps:.1f} s): {a}")


def test_dqn_twins_agree_with_lstm_anticipation(stream: Path, initial_dqn: Path) -> None:
    metric = "squared_euclidean"  # the fixture LSTM's separations give Cr = 0.2 in metres
    rust, python, rs, ps = twins(
        stream, "--policy", "dqn", "--seed", "9", "--warmup-steps", WARMUP, "--target-sync-steps",
        SYNC, "--load-model", initial_dqn, "--anticipation", "lstm", "--model", LSTM,
        "--metric", metric, "--k", "0.5")
    a = compare_learners(rust, python, metric)
    assert a.trained >= MIN_TRAINED, a
    with_cr = [r["telemetry"]["cr"] for r in rust if "cr" in r["telemetry"]]
    assert len(with_cr) == TICKS - (aa.WINDOW_LEN - 1)
    assert len(set(with_cr)) > 1, "Cr must vary for its comparison to mean anything"
    print(f"DQN + LSTM twins (Rust {rs:.1f} s, Python {ps:.1f} s): {a}; Cr values "
          f"{sorted(set(with_cr))}")


def test_dqn_twins_agree_with_hindsight_cr_for_the_previous_action(
        stream: Path, initial_dqn: Path) -> None:
    """hindsight + previous_action: Cr from the observed positions, every transition held
    back a tick (so the first train step comes a tick later than without anticipation)."""
    rust, python, rs, ps = twins(
        stream, "--policy", "dqn", "--seed", "9", "--warmup-steps", WARMUP, "--target-sync-steps",
        SYNC, "--load-model", initial_dqn, "--anticipation", "hindsight", "--metric",
        "manhattan", "--caution-threshold", "1.5", "--clear-cr", "0.3")
    a = compare_learners(rust, python, "manhattan")
    assert a.trained >= MIN_TRAINED, a
    assert all("cr" in r["telemetry"] and "prediction" not in r["telemetry"] for r in rust)
    assert len({r["telemetry"]["cr"] for r in rust}) > 1, "Cr must vary"
    # The first transition is stored at tick 2 (formed at 1, credited at 2): WARMUP of them
    # are stored by tick WARMUP + 1, the first with a train step.
    first_loss = next(i for i, r in enumerate(rust) if "loss" in r["telemetry"])
    assert first_loss == WARMUP + 1
    print(f"DQN + hindsight twins (Rust {rs:.1f} s, Python {ps:.1f} s): {a}")


def test_dqn_twins_agree_with_action_aware_lstm_cr(stream: Path, initial_dqn: Path,
                                                   tmp_path: Path) -> None:
    """lstm + chosen_action: the prediction conditioned on a_t, after it is chosen (the
    fixture LSTM marked as an action model: the weights do not matter for the agreement)."""
    from arena_agent.models import LstmPredictor

    model = LstmPredictor.load(LSTM)
    model.inputs = "action"
    action_lstm = tmp_path / "lstm_action.safetensors"
    model.save(action_lstm)
    metric = "squared_euclidean"
    rust, python, rs, ps = twins(
        stream, "--policy", "dqn", "--seed", "9", "--warmup-steps", WARMUP, "--target-sync-steps",
        SYNC, "--load-model", initial_dqn, "--anticipation", "lstm", "--model", action_lstm,
        "--cr-credit", "chosen_action", "--metric", metric, "--k", "0.5")
    a = compare_learners(rust, python, metric)
    assert a.trained >= MIN_TRAINED, a
    with_cr = [r["telemetry"]["cr"] for r in rust if "cr" in r["telemetry"]]
    assert len(with_cr) == TICKS - (aa.WINDOW_LEN - 1)
    assert len(set(with_cr)) > 1, "Cr must vary for its comparison to mean anything"
    print(f"DQN + action-aware LSTM twins (Rust {rs:.1f} s, Python {ps:.1f} s): {a}")


@pytest.mark.parametrize("flags", [
    ("--policy", "avoid", "--turn-radps", "0.5"),
    ("--policy", "random", "--seed", "4"),
], ids=["avoid", "random"])
def test_scripted_twins_choose_identical_actions(stream: Path, flags) -> None:
    rust, python, _, _ = twins(stream, *flags)
    assert [(r["linear_mps"], r["angular_radps"]) for r in rust] == [
        (p["linear_mps"], p["angular_radps"]) for p in python]
    assert all(r["telemetry"] is None and r["state"] is None for r in rust + python)
    turns = {r["angular_radps"] for r in rust}
    assert len(turns) == 3 if "random" in flags else turns <= {-0.5, 0.0, 0.5} and len(turns) > 1
