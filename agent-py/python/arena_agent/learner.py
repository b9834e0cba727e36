"""The paper's learning agent in Python: DQN with a Boltzmann policy, optionally with the LSTM
anticipation term Cr in its Bellman target — ``agent-rs/src/learner.rs`` line for line.

Everything that is not a neural network comes from the Rust core (``arena_agent._native``); the
networks are PyTorch (:mod:`arena_agent.models`). One tick, for observation t (the order of the
Rust agent):

observe → identify self → state s_t → reward R_t (of a_{t−1}, from this scan) → history row →
(anticipation with a full 20-step history) predict positions at t+1 → Cr_t → store
(s_{t−1}, a_{t−1}, R_t, Cr_t, s_t) → one training step after the warm-up → act a_t.

That is the default variant (lstm + previous_action); ``hindsight`` takes Cr from this tick's
observed positions, ``chosen_action`` credits Cr to the transition of the action it is about
(with lstm: predicted after a_t is chosen, from the window conditioned on a_t). Which
transition is stored when, with which Cr, is decided by the core's :class:`CrLedger`, the code
the Rust learner runs (``arena_core::anticipation``).

Seeds, as in Rust, all from the core's :func:`derive_seed` (never recomputed here):
``derive_seed(seed, "dqn_weights", 0)`` initialises the weights (through ``torch.manual_seed``;
PyTorch's initial weights differ from arena-nn's) and ``derive_seed(seed, "policy", 0)`` seeds
the ``ChaCha8Rng`` of the policy draws and replay batches, the same stream the Rust agent draws
from.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from arena_agent._native import (
    DEFAULT_KT_PERIOD_STEPS,
    FEATURE_LEN,
    LINEAR_MPS,
    N_ACTIONS,
    STATE_LEN,
    TARGET_LEN,
    TURN_RADPS,
    WINDOW_LEN,
    AnticipationConfig,
    BoltzmannPolicy,
    CrLedger,
    HistoryRow,
    HistoryWriter,
    Observation,
    ReplayBuffer,
    RewardConfig,
    Rng,
    RollingHistory,
    SelfIdentifier,
    StateConfig,
    action_angular_radps,
    build_state,
    condition_on_action,
    derive_seed,
    encode_telemetry,
    nearest_other,
)
from arena_agent.link import Action, Decision
from arena_agent.models import Dqn, DqnConfig, LstmPredictor

log = logging.getLogger("arena_agent")

@dataclass
class LearnerConfig:
    """Everything a learning agent is configured with (the paper's values by default)."""

    seed: int = 0
    """The agent's seed: the weights and the policy's draws with the replay sampling each use a
    seed derived from it (``derive_seed(seed, "dqn_weights" | "policy", 0)``)."""
    dqn: DqnConfig = field(default_factory=DqnConfig)
    """DQN hyper-parameters."""
    warmup_steps: int = 1000
    """Transitions stored before training starts."""
    buffer_capacity: int = 10_000
    """Replay buffer capacity."""
    kt_period_steps: int = DEFAULT_KT_PERIOD_STEPS
    """k_t = 1 + ⌊t / period⌋."""
    linear_mps: float = LINEAR_MPS
    """Forward speed of every action (m/s)."""
    turn_radps: float = TURN_RADPS
    """Turn rate of the two turning actions (rad/s): the actions are [-turn, 0, +turn]."""
    pose_order: str = "self_first"
    """Order of the two poses in the state: self_first or received."""
    metric: str = "euclidean"
    """Distance of the anticipation term: euclidean, manhattan, squared_euclidean."""
    k: float = 1.0
    """Weight k of Cr in the Bellman target."""
    source: str = "lstm"
    """Where Cr's positions come from: lstm (needs ``model``; without one, no anticipation)
    or a model-free control: hindsight (the positions observed at the predicted tick), present
    (the present positions) or constant_velocity (extrapolated from the last two ticks)."""
    credit: str = "previous_action"
    """Which transition Cr goes to: previous_action or chosen_action."""
    danger_threshold: float = 0.225
    """Cr is ``danger_cr`` below this separation."""
    caution_threshold: float = 0.45
    """Cr is ``caution_cr`` below this separation (and not below ``danger_threshold``)."""
    danger_cr: float = -0.2
    """Cr when the robots are predicted to collide."""
    caution_cr: float = 0.0
    """Cr when they are predicted close."""
    clear_cr: float = 0.2
    """Cr when they are predicted apart."""
    model: Path | None = None
    """The LSTM predictor, for anticipation (source lstm); its inputs must be "observed" for
    previous_action, "action" for chosen_action."""
    load_model: Path | None = None
    """Start from these DQN weights instead of a fresh initialisation."""
    save_model: Path | None = None
    """Write the DQN weights here when the run ends."""
    record: Path | None = None
    """Record the 8 LSTM features per tick to this CSV (the LSTM's training data)."""

    def anticipates(self) -> bool:
        """Whether Cr is computed at all: with a model (lstm) or with a model-free source."""
        return self.source != "lstm" or self.model is not None


def check_lstm_inputs(credit: str, inputs: str, path: Path) -> None:
    """Refuses an LSTM whose inputs do not fit the credit rule (as the Rust
    ``check_lstm_inputs``): previous_action needs "observed", chosen_action "action"."""
    needed = "observed" if credit == "previous_action" else "action"
    if inputs != needed:
        raise ValueError(
            f"--cr-credit {credit} needs an LSTM trained with --inputs {needed}, but {path} was "
            f"trained with --inputs {inputs} (train-lstm --inputs {needed})")


class Learner:
    """The DQN agent of one robot (a :class:`arena_agent.link.Policy`)."""

    def __init__(self, config: LearnerConfig):
        self.config = config
        dqn_config = DqnConfig(**{**config.dqn.__dict__, "anticipation_weight": config.k})
        if config.load_model is not None:
            self.dqn = Dqn.load(config.load_model, dqn_config)
        else:
            torch.manual_seed(derive_seed(config.seed, "dqn_weights", 0))
            self.dqn = Dqn(dqn_config)
        self.anticipation = AnticipationConfig(
            metric=config.metric, k=config.k, danger_threshold=config.danger_threshold,
            caution_threshold=config.caution_threshold, danger_cr=config.danger_cr,
            caution_cr=config.caution_cr, clear_cr=config.clear_cr, source=config.source,
            credit=config.credit)
        self.lstm: LstmPredictor | None = None
        if config.model is not None and config.source == "lstm":
            self.lstm = LstmPredictor.load(config.model)
            check_lstm_inputs(config.credit, self.lstm.inputs, config.model)
        self.ledger = (CrLedger(config.source, config.credit) if config.anticipates()
                       else CrLedger("lstm", "previous_action"))
        self.recorder: HistoryWriter | None = None
        if config.record is not None:
            config.record.parent.mkdir(parents=True, exist_ok=True)
            self.recorder = HistoryWriter(config.record)
        self.state_config = StateConfig(order=config.pose_order)
        self.identifier = SelfIdentifier(
            arena_side_m=self.state_config.arena_side_m,
            range_max_m=self.state_config.range_max_m,
        )
        self.boltzmann = BoltzmannPolicy(config.kt_period_steps)
        self.reward = RewardConfig()
        self.replay = ReplayBuffer(max(config.buffer_capacity, 1))
        self.history = RollingHistory(WINDOW_LEN)
        self.rng = Rng(derive_seed(config.seed, "policy", 0))
        self.previous: tuple[np.ndarray, int] | None = None
        self.last_probabilities: list[float] = []
        self.last_draw = 0.0
        self.decisions = 0
        self.last_tick: int | None = None
        # The previous tick's history row in this episode (the constant-velocity predictor's).
        self.previous_row: HistoryRow | None = None
        self.episode: int | None = None

    def _begin_episode_if_new(self, obs: Observation) -> bool:
        """``Learner::begin_episode_if_new``: at the first observation of a new episode, no
        transition spans the boundary, identification bootstraps again, the LSTM window starts
        empty and the Cr held or pending is dropped."""
        new = self.episode is not None and self.episode != obs.episode
        if new:
            self.previous = None
            self.identifier.reset()
            self.history.clear()
            self.previous_row = None
            self.ledger.end_episode()
        self.episode = obs.episode
        return new

    def decide(self, obs: Observation) -> Decision:
        episode_start = self._begin_episode_if_new(obs)
        scan = obs.ranges
        odom = obs.odom_pose
        v_mps, omega_radps = obs.odom_twist
        poses = obs.poses
        me = self.identifier.identify(odom, scan, poses)
        state = build_state(self.state_config, v_mps, scan, poses, me.self_index)
        other_index = nearest_other(poses, me.self_index)
        other = tuple(poses[other_index]) if other_index is not None else me.self_pose
        row = HistoryRow(obs.tick, v_mps, omega_radps, me.self_pose, other)
        if self.last_tick is not None and self.last_tick + 1 != obs.tick:
            self.history.clear()
        self.last_tick = obs.tick
        self.history.push(row)
        # No row at an episode's first tick (after the first): no LSTM window spans a respawn.
        if self.recorder is not None and not episode_start:
            self.recorder.write_row(row)
        telemetry: dict = {"self_index": me.self_index}
        # Cr before the action: the LSTM's (lstm + previous_action) or a model-free source's
        # (hindsight, present, constant_velocity); after it, conditioned on a_t (lstm +
        # chosen_action), below.
        cr_now = None
        previous_row, self.previous_row = self.previous_row, row
        if self.ledger.cr_before_action():
            if self.ledger.source != "lstm":
                cr_now = self.anticipation.cr_model_free(row, previous_row)
                if cr_now is not None:
                    telemetry["cr"] = cr_now
            else:
                window = self.history.window() if self.lstm is not None else None
                if self.lstm is not None and window is not None:
                    prediction = self.lstm.predict(window)
                    cr_now = self.anticipation.cr_from_prediction(prediction)
                    telemetry["cr"] = cr_now
                    telemetry["prediction"] = [float(p) for p in prediction]
        formed = None
        if self.previous is not None:
            prev_state, prev_action = self.previous
            reward = self.reward.reward_for_scan(scan)
            telemetry["reward"] = reward
            formed = (prev_state, prev_action, reward, state)
        settled = self.ledger.settle(cr_now, formed)
        if settled is not None:
            (s0, a0, r0, s1), cr = settled
            self.replay.push(s0, a0, r0, cr, s1)
            if len(self.replay) >= max(self.config.warmup_steps, 1):
                batch = self.replay.sample(self.dqn.config.batch_size, self.rng)
                telemetry["loss"] = self.dqn.train_step(*batch)
        q = self.dqn.q_values(state)
        choice = self.boltzmann.choose(q, self.decisions, self.rng)
        self.decisions += 1
        self.previous = (state, choice.action)
        self.last_probabilities = choice.probabilities
        self.last_draw = choice.draw
        angular = action_angular_radps(choice.action, self.config.turn_radps)
        if angular is None:
            raise ValueError(f"action {choice.action} out of range")
        if self.ledger.cr_after_action():
            cr_after = None
            window = self.history.window() if self.lstm is not None else None
            if self.lstm is not None and window is not None:
                # The commanded velocity of a_t as the last row's (see condition_on_action).
                prediction = self.lstm.predict(
                    condition_on_action(window, self.config.linear_mps, angular))
                cr_after = self.anticipation.cr_from_prediction(prediction)
                telemetry["cr"] = cr_after
                telemetry["prediction"] = [float(p) for p in prediction]
            self.ledger.after_action(cr_after)
        return Decision(
            action=Action(self.config.linear_mps, angular),
            telemetry=encode_telemetry(
                obs.tick,
                action=choice.action,
                q_values=[float(v) for v in q],
                k_t=choice.k_t,
                **telemetry,
            ),
        )

    def hyperparameters(self) -> dict[str, object]:
        """The settings in force (after loading: the DQN's width is the file's), grouped by the
        component that uses them, as ``Learner::hyperparameters`` reports them: the core's
        groups are the JSON of their Rust types."""
        c = self.config
        h = self.dqn.config.hidden
        # The seed the weights were initialised with, as the Rust DQN config holds it.
        dqn = {**dataclasses.asdict(self.dqn.config),
               "seed": derive_seed(c.seed, "dqn_weights", 0),
               "layer_sizes": [STATE_LEN, h, h, h, N_ACTIONS]}
        out: dict[str, object] = {
            "dqn": dqn,
            "state": json.loads(self.state_config.to_json()),
            "reward": json.loads(self.reward.to_json()),
            "identify": json.loads(self.identifier.config_json()),
            "boltzmann": json.loads(self.boltzmann.to_json()),
            "warmup_steps": max(c.warmup_steps, 1),
            "buffer_capacity": self.replay.capacity,
            "linear_mps": c.linear_mps,
            "turn_radps": c.turn_radps,
            "actions_radps": [action_angular_radps(i, c.turn_radps) for i in range(N_ACTIONS)],
        }
        if c.anticipates():
            out["anticipation"] = json.loads(self.anticipation.to_json())
        if self.lstm is not None:
            out["lstm"] = {"hidden": self.lstm.lstm.hidden_size,
                           "layers": self.lstm.lstm.num_layers, "window": WINDOW_LEN,
                           "features": FEATURE_LEN, "outputs": TARGET_LEN,
                           "inputs": self.lstm.inputs}
        return out

    def last_inputs(self) -> tuple[np.ndarray, list[float], float] | None:
        """(s_t, π(·|s_t), the draw that picked the action) of the last decision, None before
        the first."""
        if self.previous is None:
            return None
        return self.previous[0], self.last_probabilities, self.last_draw

    def finish(self) -> None:
        if self.recorder is not None:
            rows = self.recorder.finish()
            self.recorder = None
            log.info("history: %d rows recorded", rows)
        if self.config.save_model is not None:
            self.config.save_model.parent.mkdir(parents=True, exist_ok=True)
            self.dqn.save(self.config.save_model)
            log.info("DQN saved to %s", self.config.save_model)
        stats = self.identifier.stats()
        log.info(
            "%d decisions; self-identification: %d calls, %d bootstraps",
            self.decisions,
            stats["calls"],
            stats["bootstraps"],
        )


