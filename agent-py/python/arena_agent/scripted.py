"""The scripted policies — no learning, no PyTorch — in the same terms as the Rust agent's
(``agent-rs/src/policy.rs``): ``Straight``, ``RandomTurns`` (the same ``ChaCha8Rng`` draws),
``Avoid`` and ``Orca``. Their decisions come from the shared Rust core
(``arena_agent._native``), so a Python agent running one decides exactly what the Rust agent does
(``tests/test_twins.py``, ``tests/test_orca.py``), and starts without importing torch (seconds
saved per process).
"""

from __future__ import annotations

import json

from arena_agent._native import (
    LINEAR_MPS,
    TURN_RADPS,
    Observation,
    OrcaPolicy,
    Rng,
    action_angular_radps,
    derive_seed,
    encode_telemetry,
    zone_minima,
)
from arena_agent.link import Action, Decision


class Scripted:
    """What every scripted policy says besides its decisions: nothing to finish, no
    hyperparameters, no network inputs (the ``Policy`` protocol of ``arena_agent.link``)."""

    def finish(self) -> None:
        pass

    def hyperparameters(self) -> dict[str, object]:
        return {}

    def last_inputs(self) -> None:
        return None


class Straight(Scripted):
    """Always straight ahead at a fixed speed."""

    def __init__(self, linear_mps: float = LINEAR_MPS):
        self.linear_mps = linear_mps

    def decide(self, obs: Observation) -> Decision:
        return Decision(Action(self.linear_mps, 0.0))


class RandomTurns(Scripted):
    """A uniformly random action of ``[-turn, 0, +turn]`` each tick, from the same
    ``ChaCha8Rng`` draws as the Rust ``RandomTurns`` (seeded ``derive_seed(seed, "policy", 0)``)."""

    def __init__(self, linear_mps: float, seed: int, turn_radps: float = TURN_RADPS):
        self.linear_mps = linear_mps
        self.turn_radps = turn_radps
        self.rng = Rng(derive_seed(seed, "policy", 0))

    def decide(self, obs: Observation) -> Decision:
        index = self.rng.random_range(3)
        angular = action_angular_radps(index, self.turn_radps)
        assert angular is not None
        return Decision(Action(self.linear_mps, angular))


class Avoid(Scripted):
    """The Rust ``Avoid`` baseline: no learning; turns at ``turn_radps`` towards whichever side
    zone (right or left third of the frontal -70..+70 degrees) has more room, straight only when
    every frontal zone is at least ``clear_m`` away."""

    def __init__(
        self, linear_mps: float = LINEAR_MPS, turn_radps: float = TURN_RADPS, clear_m: float = 1.5
    ):
        self.linear_mps = linear_mps
        self.turn_radps = turn_radps
        self.clear_m = clear_m

    def turn_radps_for(self, zones_m: tuple[float, float, float]) -> float:
        right, centre, left = zones_m
        if min(right, centre, left) >= self.clear_m:
            return 0.0
        return self.turn_radps if left >= right else -self.turn_radps

    def decide(self, obs: Observation) -> Decision:
        return Decision(Action(self.linear_mps, self.turn_radps_for(zone_minima(obs.ranges))))


class Orca(Scripted):
    """The ORCA baseline, entirely the shared core's (``arena_core::orca``, as the Rust ``Orca``):
    self-identification, velocities from consecutive pose lists, ORCA against the walls and the
    other robots for a preferred velocity straight ahead, then the action of ``[-turn, 0, +turn]``
    whose heading after the tick is nearest the ORCA velocity's direction. Reports its action and
    self-identification as telemetry, as the Rust agent does."""

    def __init__(self, linear_mps: float = LINEAR_MPS, turn_radps: float = TURN_RADPS):
        self.core = OrcaPolicy(linear_mps=linear_mps, turn_radps=turn_radps)

    def decide(self, obs: Observation) -> Decision:
        d = self.core.decide(obs)
        return Decision(
            Action(d.linear_mps, d.angular_radps),
            encode_telemetry(obs.tick, action=d.action, self_index=d.self_index),
        )

    def hyperparameters(self) -> dict[str, object]:
        """``{"orca": the OrcaConfig}``, as the Rust agent writes it."""
        return {"orca": json.loads(self.core.config_json())}
