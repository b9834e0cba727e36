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
    CR_SOURCES,
    GIT_COMMIT,
    SCHEMA_VERSION,
    AnticipationConfig,
    agent_options_schema,
    write_agent_record,
)
from arena_agent.link import LinkOptions, Policy, run
from arena_agent.scripted import Avoid, Orca, RandomTurns, Straight
from arena_agent.transport import ConnectArgs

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


#: The agent's options, declared once in Rust (``arena_agent_rs::options``): every parser below
#: is built from this schema, so both agents take the same flags with the same defaults.
SCHEMA: dict[str, dict] = {c["name"]: c for c in json.loads(agent_options_schema())}

_TYPES = {"int": int, "float": float, "str": str, "path": Path}


def parser(command: str, prog: str, description: str | None = None) -> argparse.ArgumentParser:
    """The ``argparse`` parser of ``command`` (``run``, ``train-lstm`` or ``twin``) from the
    schema: the Rust agent's names, types, defaults, choices and help texts."""
    spec = SCHEMA[command]
    p = argparse.ArgumentParser(prog=prog, description=description or spec["about"],
                                allow_abbrev=False)
    for o in spec["options"]:
        kw: dict[str, object] = {"dest": o["name"], "help": o["help"].replace("%", "%%")}
        if o["kind"] == "flag":
            kw["action"] = "store_true"
        else:
            kind = _TYPES[o["kind"]]
            kw["type"] = kind
            if o["choices"] is not None:
                kw["choices"] = o["choices"]
            if o["repeatable"]:
                kw["action"], kw["default"] = "append", []
            elif o["default"] is not None:
                kw["default"] = kind(o["default"])
            if o["many"]:
                kw["nargs"] = "+"
            if o["required"]:
                kw["required"] = True
            if o["value_name"] is not None and o["choices"] is None:
                kw["metavar"] = o["value_name"]
        p.add_argument(o["flag"], **kw)
    return p


def run_parser(prog: str) -> argparse.ArgumentParser:
    return parser("run", prog, "Arena robot agent (Python): scripted policies or the paper's DQN + "
                  "LSTM anticipation, PyTorch networks over the shared Rust core")


def options(a: argparse.Namespace) -> dict[str, object]:
    """Every option of the run parser by its long name (underscores) with the value used, as
    the Rust agent serialises its ``RunArgs``."""
    out: dict[str, object] = {}
    for action in run_parser("x")._actions:
        if action.option_strings and action.dest != "help":
            value = getattr(a, action.dest)
            if value is None and action.dest in MULTI_ROBOT_OPTIONS:
                continue  # as the Rust record: absent unless given
            out[action.dest] = str(value) if isinstance(value, Path) else value
    return out


MULTI_ROBOT_OPTIONS = ("robots", "run_seed")
"""The Rust agent's options for several robots in one process: not the Python agent's, and left
out of ``agent.json`` when not given (as the Rust agent leaves them out)."""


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
    return parser("train-lstm", prog)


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
    if a.robots is not None or a.run_seed is not None:
        raise SystemExit("error: --robots/--run-seed: the Python agent drives one robot per "
                         "process (--robot K); several robots per process is the Rust agent's")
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
    a = parser("twin", prog).parse_args(argv)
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
