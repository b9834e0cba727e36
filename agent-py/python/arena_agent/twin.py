"""``python -m arena_agent twin`` (hidden): a policy deciding recorded observations, one JSON line
per tick, as ``arena-agent twin`` (``agent-rs/src/twin.rs``) prints them, so that the twin agents
of the two languages can be compared on the same inputs (``tests/test_twins.py``).

The observation file holds one robot's observations in tick order, each as
``[u32 little-endian length][CDR bytes]``. Each line: ``tick``, ``linear_mps``, ``angular_radps``
(the command), ``telemetry`` (what the agent would publish, or null), ``state``,
``probabilities`` and ``draw`` (the DQN's s_t, π(·|s_t) and the uniform draw that picked the
action, or null for a scripted policy); floats exact. The Python twin adds ``relu_margin``: the
smallest |pre-activation| of a hidden unit in this tick's training batch (null without a train
step), the evidence for a ReLU discontinuity when the two languages' networks part.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable
from pathlib import Path
from typing import TextIO

from arena_agent._native import Observation
from arena_agent.link import Policy


def write_observations(path: Path, observations: Iterable[bytes]) -> None:
    """Writes CDR observations as an observation file."""
    path.write_bytes(b"".join(struct.pack("<I", len(o)) + o for o in observations))


def read_observations(path: Path) -> list[bytes]:
    """The CDR observations of an observation file, in file order."""
    data = path.read_bytes()
    out, at = [], 0
    while at < len(data):
        if at + 4 > len(data):
            raise ValueError(f"{path}: truncated length at byte {at}")
        (n,) = struct.unpack_from("<I", data, at)
        if at + 4 + n > len(data):
            raise ValueError(f"{path}: truncated observation at byte {at}")
        out.append(data[at + 4 : at + 4 + n])
        at += 4 + n
    return out


def run(policy: Policy, observations: Iterable[bytes], out: TextIO) -> None:
    """Lets ``policy`` decide every observation in order, one line per tick, then finishes it."""
    dqn = getattr(policy, "dqn", None)
    if dqn is not None:
        dqn.track_relu_margin = True
    for raw in observations:
        if dqn is not None:
            dqn.relu_margin = None
        obs = Observation.decode(raw)
        decision = policy.decide(obs)
        inputs = policy.last_inputs()
        line = {
            "tick": obs.tick,
            "linear_mps": decision.action.linear_mps,
            "angular_radps": decision.action.angular_radps,
            "telemetry": None if decision.telemetry is None else json.loads(decision.telemetry),
            "state": None if inputs is None else [float(x) for x in inputs[0]],
            "probabilities": None if inputs is None else [float(p) for p in inputs[1]],
            "draw": None if inputs is None else float(inputs[2]),
        }
        if dqn is not None:
            line["relu_margin"] = dqn.relu_margin
        out.write(json.dumps(line) + "\n")
    out.flush()
    policy.finish()
