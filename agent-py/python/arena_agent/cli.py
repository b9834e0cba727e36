"""``python -m arena_agent``: drive robot K of an arena, or train an LSTM predictor.

The options are those of the Rust ``arena-agent`` (``agent-rs/src/main.rs``), with the same
names, defaults and file formats, so that ``arena run`` can start either binary with the same
flags and datasets and models move freely between the two languages::

    python -m arena_agent run --robot 1 --policy dqn [--anticipation lstm --model FILE] ...
    python -m arena_agent --robot 1 --policy dqn ...        # `run` may be left out
    python -m arena_agent train-lstm --data history.csv --out lstm.safetensors
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import random
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from arena_agent import __version__, twin
from arena_agent._native import (
    ANTICIPATION_CHOICES,
    CR_CREDITS,
    CR_SOURCES,
    GIT_COMMIT,
    LINEAR_MPS,
    LSTM_INPUTS,
    METRICS,
    SCHEMA_VERSION,
    TURN_RADPS,
    AnticipationConfig,
    write_agent_record,
)
from arena_agent.link import LinkOptions, Policy, run
from arena_agent.scripted import Avoid, Orca, RandomTurns, Straight
from arena_agent.transport import MODES, ConnectArgs

#: The --anticipation sources that need no model (every source but the LSTM).
MODEL_FREE_SOURCES = tuple(s for s in CR_SOURCES if s != "lstm")

log = logging.getLogger("arena_agent")

SUBCOMMANDS = ("run", "train-lstm")


def seed_everything(seed: int, torch_too: bool = True) -> None:
    """Seeds every Python-side generator in one place (the core's draws take their own seeded
    ``Rng``). ``torch_too=False`` (a scripted policy) leaves PyTorch unimported."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    if torch_too:
        import torch

        torch.manual_seed(seed)


def use_torch() -> None:
    """Imports PyTorch and sets its threads (``models.set_threads``): only the commands and
    policies that use it pay its start-up (seconds)."""
    from arena_agent.models import set_threads

    set_threads()


def add_connect_args(p: argparse.ArgumentParser) -> None:
    """The connection flags every Arena process takes (``arena_transport::ConnectArgs``)."""
    p.add_argument("--mode", choices=MODES, help="Zenoh mode (default peer)")
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on (repeatable); default: an agent listens nowhere",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to (repeatable); default tcp/127.0.0.1:7447",
    )
    p.add_argument(
        "--zenoh-config", metavar="FILE", help="Zenoh JSON5 configuration, applied before the flags"
    )
    p.add_argument(
        "--cfg",
        action="append",
        default=[],
        metavar="KEY:VALUE",
        help="extra Zenoh configuration as KEY:JSON5_VALUE (repeatable), applied last",
    )
    p.add_argument("--prefix", default="arena", help="key prefix of the arena (default arena)")


def run_parser(prog: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description="Arena robot agent (Python): scripted policies or the paper's DQN + LSTM "
        "anticipation, PyTorch networks over the shared Rust core",
        allow_abbrev=False,
    )
    p.add_argument("--robot", type=int, help="robot index to drive")
    p.add_argument(
        "--policy",
        default="random",
        help="dqn (the paper's agent), straight, random, avoid (a reactive baseline) or orca "
        "(optimal reciprocal collision avoidance, mapped to the nearest of the three actions)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of every random draw of the agent")
    p.add_argument("--speed-mps", type=float, default=LINEAR_MPS, help="forward speed in m/s")
    p.add_argument(
        "--turn-radps",
        type=float,
        default=TURN_RADPS,
        help="turn rate of the turning actions in rad/s: [-turn, 0, +turn] (the paper's 0.15)",
    )
    p.add_argument(
        "--anticipation",
        default="none",
        help="none, lstm (Cr from the LSTM's prediction; needs --model), or a control without "
        "a model: hindsight (the positions observed at the predicted tick), present (the present "
        "positions: distance shaping, no prediction) or constant_velocity (each position "
        "extrapolated from the last two ticks)",
    )
    p.add_argument(
        "--cr-credit",
        default="previous_action",
        choices=CR_CREDITS,
        help="which transition Cr goes to: previous_action (the paper as implemented) or "
        "chosen_action (action-aware; with lstm, needs a model trained with --inputs action); "
        "ignored with none",
    )
    p.add_argument("--model", type=Path, metavar="FILE", help="LSTM predictor (safetensors)")
    p.add_argument("--metric", default="euclidean", choices=METRICS, help="distance of Cr")
    p.add_argument("--k", type=float, default=1.0, help="weight k of Cr in the Bellman target")
    p.add_argument("--danger-threshold", type=float, default=0.225,
                   help="Cr is --danger-cr below this separation (m; m² for squared_euclidean)")
    p.add_argument("--caution-threshold", type=float, default=0.45,
                   help="Cr is --caution-cr below this separation")
    p.add_argument("--danger-cr", type=float, default=-0.2, help="Cr when predicted to collide")
    p.add_argument("--caution-cr", type=float, default=0.0, help="Cr when predicted close")
    p.add_argument("--clear-cr", type=float, default=0.2, help="Cr when predicted apart")
    p.add_argument(
        "--pose-order", default="self_first", choices=("self_first", "received"), help="poses"
    )
    p.add_argument("--record", type=Path, metavar="FILE", help="record the 8 LSTM features")
    p.add_argument("--save-model", type=Path, metavar="FILE", help="save the DQN at the end")
    p.add_argument("--load-model", type=Path, metavar="FILE", help="start from this DQN")
    p.add_argument("--warmup-steps", type=int, default=1000, help="transitions before training")
    p.add_argument(
        "--target-sync-steps", type=int, default=1000, help="target sync period (0: none)"
    )
    p.add_argument("--buffer-capacity", type=int, default=10_000, help="replay buffer capacity")
    p.add_argument(
        "--wait-server-secs",
        type=float,
        default=30.0,
        help="seconds to wait for the server: at the start, and again whenever its token goes "
        "before the run is over (a lost link; the agent then re-attaches)",
    )
    p.add_argument(
        "--agent-record",
        type=Path,
        metavar="FILE",
        help="describe this agent (robot, version, commit, options, hyper-parameters) in this "
        "JSON file when it starts, before it looks for the server",
    )
    add_connect_args(p)
    return p


def options(a: argparse.Namespace) -> dict[str, object]:
    """Every option of the run parser by its long name (underscores) with the value used, as
    the Rust agent serialises its ``RunArgs``."""
    out: dict[str, object] = {}
    for action in run_parser("x")._actions:
        if action.option_strings and action.dest != "help":
            value = getattr(a, action.dest)
            out[action.dest] = str(value) if isinstance(value, Path) else value
    return out


def record_agent(a: argparse.Namespace, policy: Policy) -> None:
    """Writes ``--agent-record`` (``arena_records::AgentRecord``, checked and written by the
    native module), if asked for."""
    if a.agent_record is None:
        return
    record = {
        "schema_version": SCHEMA_VERSION,
        "robot": a.robot,
        "language": "python",
        "version": __version__,
        "commit": GIT_COMMIT,
        "argv": list(sys.orig_argv),
        "options": options(a),
        "hyperparameters": policy.hyperparameters(),
    }
    a.agent_record.parent.mkdir(parents=True, exist_ok=True)
    write_agent_record(a.agent_record, json.dumps(record, allow_nan=False))


def train_parser(prog: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=prog,
        description="Train the LSTM predictor on recorded histories (--record files)",
        allow_abbrev=False,
    )
    p.add_argument("--data", type=Path, nargs="+", required=True, help="history CSV files")
    p.add_argument("--out", type=Path, required=True, metavar="MODEL.safetensors")
    p.add_argument("--losses-csv", type=Path, metavar="FILE", help="default <out>.losses.csv")
    p.add_argument("--epochs", type=int, default=50)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=5e-4)
    p.add_argument("--weight-decay", type=float, default=1e-5)
    p.add_argument("--val-fraction", type=float, default=0.2)
    p.add_argument("--early-stopping", type=int, metavar="N")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--inputs",
        default="observed",
        choices=LSTM_INPUTS,
        help="what the (v, omega) inputs are: observed (the paper) or action (each row's "
        "velocity replaced by the next row's; for agents with --cr-credit chosen_action)",
    )
    p.add_argument("--quiet", action="store_true", help="no per-epoch progress")
    return p


def make_policy(a: argparse.Namespace) -> Policy:
    if a.anticipation == "none":
        source, model = "lstm", None
    elif a.anticipation == "lstm":
        if a.model is None:
            raise SystemExit("error: --anticipation lstm needs --model FILE (train one with train-lstm)")
        source, model = "lstm", a.model
    elif a.anticipation in MODEL_FREE_SOURCES:
        source, model = a.anticipation, None
    else:
        raise SystemExit(f"error: unknown --anticipation {a.anticipation!r}: expected one of "
                         f"{', '.join(ANTICIPATION_CHOICES)}")
    try:
        AnticipationConfig(metric=a.metric, k=a.k, danger_threshold=a.danger_threshold,
                           caution_threshold=a.caution_threshold, danger_cr=a.danger_cr,
                           caution_cr=a.caution_cr, clear_cr=a.clear_cr, source=source,
                           credit=a.cr_credit)
    except ValueError as e:
        raise SystemExit("error: bad anticipation flags (--danger-threshold, --caution-threshold, "
                         f"--danger-cr, --caution-cr, --clear-cr, --k): {e}") from None
    if a.policy == "straight":
        policy: Policy = Straight(a.speed_mps)
    elif a.policy == "random":
        policy = RandomTurns(a.speed_mps, a.seed, a.turn_radps)
    elif a.policy == "avoid":
        policy = Avoid(a.speed_mps, a.turn_radps)
    elif a.policy == "orca":
        try:
            policy = Orca(a.speed_mps, a.turn_radps)
        except ValueError as e:
            raise SystemExit(f"error: --policy orca: {e}") from None
    elif a.policy == "dqn":
        from arena_agent.learner import Learner, LearnerConfig
        from arena_agent.models import DqnConfig

        policy = Learner(
            LearnerConfig(
                seed=a.seed,
                dqn=DqnConfig(target_sync_steps=a.target_sync_steps),
                warmup_steps=a.warmup_steps,
                buffer_capacity=a.buffer_capacity,
                linear_mps=a.speed_mps,
                turn_radps=a.turn_radps,
                pose_order=a.pose_order,
                metric=a.metric,
                k=a.k,
                source=source,
                credit=a.cr_credit,
                danger_threshold=a.danger_threshold,
                caution_threshold=a.caution_threshold,
                danger_cr=a.danger_cr,
                caution_cr=a.caution_cr,
                clear_cr=a.clear_cr,
                model=model,
                load_model=a.load_model,
                save_model=a.save_model,
                record=a.record,
            )
        )
    else:
        raise SystemExit(f"error: unknown --policy {a.policy!r}: expected dqn, straight, random, "
                         "avoid or orca")
    if a.policy != "dqn" and (a.record is not None or a.model is not None):
        raise SystemExit("error: --record and --model need --policy dqn")
    return policy


def check_run_args(a: argparse.Namespace) -> None:
    if a.robot is None:
        raise SystemExit("error: --robot K is required (or use the train-lstm subcommand)")
    if not (math.isfinite(a.wait_server_secs) and a.wait_server_secs > 0):
        raise SystemExit("error: --wait-server-secs must be positive")
    if not (math.isfinite(a.turn_radps) and a.turn_radps >= 0):
        raise SystemExit("error: --turn-radps must be a finite rate >= 0")


def cmd_run(argv: Sequence[str], prog: str) -> int:
    a = run_parser(prog).parse_args(argv)
    check_run_args(a)
    if a.policy == "dqn":
        use_torch()
    seed_everything(a.seed, torch_too=a.policy == "dqn")
    connect = ConnectArgs(
        mode=a.mode,
        listen=a.listen,
        connect=a.connect,
        zenoh_config=a.zenoh_config,
        cfg=a.cfg,
        prefix=a.prefix,
    )
    policy = make_policy(a)
    record_agent(a, policy)
    run(LinkOptions(a.robot, connect, a.wait_server_secs), policy)
    return 0


def cmd_twin(argv: Sequence[str], prog: str) -> int:
    """Hidden: decide recorded observations, one JSON line per tick (``arena_agent.twin``)."""
    p = run_parser(prog)
    p.add_argument("--observations", type=Path, required=True, metavar="FILE")
    a = p.parse_args(argv)
    check_run_args(a)
    observations = twin.read_observations(a.observations)
    use_torch()
    seed_everything(a.seed)
    policy = make_policy(a)
    record_agent(a, policy)
    twin.run(policy, observations, sys.stdout)
    return 0


def cmd_train(argv: Sequence[str], prog: str) -> int:
    from arena_agent.train import TrainConfig, train_lstm

    a = train_parser(prog).parse_args(argv)
    config = TrainConfig(
        epochs=a.epochs,
        batch_size=a.batch_size,
        lr=a.lr,
        weight_decay=a.weight_decay,
        val_fraction=a.val_fraction,
        early_stopping=a.early_stopping,
        seed=a.seed,
        inputs=a.inputs,
    )
    use_torch()
    seed_everything(a.seed)

    def progress(e) -> None:  # noqa: ANN001
        if not a.quiet:
            val = "-" if e.val_loss is None else f"{e.val_loss:.4f}"
            print(f"epoch {e.epoch}/{config.epochs}  train {e.train_loss:.4f}  val {val}",
                  file=sys.stderr)

    r = train_lstm(a.data, a.out, config, a.losses_csv, progress)
    early = " (stopped early)" if r.stopped_early else ""
    print(
        f"trained on {r.samples} windows ({r.n_train} train / {r.n_val} validation), "
        f"{len(r.epochs)} epochs{early}"
    )
    if r.final_val_rmse is not None and r.baseline_rmse_m is not None:
        print(f"test RMSE {r.final_val_rmse:.4f} m (constant-velocity baseline "
              f"{r.baseline_rmse_m:.4f} m)")
    elif r.final_val_rmse is not None:
        print(f"test RMSE {r.final_val_rmse:.4f} m")
    else:
        print("no validation split: no test RMSE")
    print(f"model: {a.out}")
    print(f"losses: {r.losses_csv}")
    print(f"outcome: {r.outcome_json}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    prog = "python -m arena_agent"
    if argv and argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        print(f"\nsubcommands: {', '.join(SUBCOMMANDS)} (default run); "
              f"`{prog} run --help` lists the options")
        return 0
    if argv and argv[0] == "train-lstm":
        return cmd_train(argv[1:], f"{prog} train-lstm")
    if argv and argv[0] == "twin":
        return cmd_twin(argv[1:], f"{prog} twin")
    if argv and argv[0] == "run":
        argv = argv[1:]
    try:
        return cmd_run(argv, f"{prog} run")
    except (TimeoutError, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
