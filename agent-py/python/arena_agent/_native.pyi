"""Type stubs of ``arena_agent._native``: thin wrappers over the Rust ``arena-protocol`` and
``arena-core`` crates (see their documentation for the rules; units are in the names).

Poses are ``(x_m, y_m, heading_rad)`` tuples or ``[N, 3]`` float64 arrays (arena frame for the
pose list, the robot's odom frame for odometry). Scans, states and features are float32. Errors
of the Rust code raise ``ValueError`` (``OSError`` for file errors)."""

from collections.abc import Callable, Sequence
from os import PathLike
from pathlib import Path
from typing import Any, Literal, final

import numpy as np
import numpy.typing as npt

_F32 = npt.NDArray[np.float32]
_F64 = npt.NDArray[np.float64]
_Floats = _F32 | Sequence[float]
_Pose = tuple[float, float, float]
_Poses = _F64 | Sequence[_Pose]
_Path = str | PathLike[str]

# ----------------------------------------------------------------------------------- protocol

PROTOCOL_VERSION: int
DEFAULT_PREFIX: str
OBSERVATION_MSG: str
"""The ROS 2 definition of ``arena_msgs/msg/Observation``."""
MAX_TELEMETRY_BYTES: int

@final
class Observation:
    """A decoded ``arena_msgs/msg/Observation`` (server → agent k, once per tick)."""

    @staticmethod
    def decode(data: bytes) -> Observation:
        """Decodes CDR bytes; ``ValueError`` if they are not a valid observation."""
    @staticmethod
    def from_json(json: str) -> Observation:
        """From the message's JSON (ROS field names)."""
    def encode(self) -> bytes:
        """CDR bytes (the server's encoder)."""
    def to_json(self) -> str:
        """The whole message as JSON with ROS field names."""
    def __reduce__(self) -> tuple[Callable[[bytes], Observation], tuple[bytes]]:
        """Pickles (and deep-copies) as ``(Observation.decode, (CDR bytes,))``."""
    def __eq__(self, other: object) -> bool:
        """Equal messages, field for field."""
    @property
    def tick(self) -> int: ...
    @property
    def episode(self) -> int:
        """The episode (0 from the run's start, +1 at each new episode)."""
    @property
    def truncated(self) -> bool:
        """The final observation of an episode cut by its time limit (answer not applied)."""
    @property
    def stamp(self) -> tuple[int, int]:
        """Header stamp ``(sec, nanosec)``."""
    @property
    def frame_id(self) -> str: ...
    @property
    def ranges(self) -> _F32:
        """Lidar ranges (m); ray i at i° counter-clockwise from the heading."""
    @property
    def range_limits(self) -> tuple[float, float]: ...
    @property
    def odom_pose(self) -> _Pose:
        """Odometry pose in the robot's own odom frame."""
    @property
    def odom_twist(self) -> tuple[float, float]:
        """Measured ``(linear_mps, angular_radps)``."""
    @property
    def poses(self) -> _F64:
        """The anonymous, shuffled pose list, ``[N, 3]``, in received order."""

def encode_cmd_vel(
    stamp: tuple[int, int], frame_id: str, linear_mps: float, angular_radps: float
) -> bytes:
    """A ``geometry_msgs/msg/TwistStamped`` answering the observation of ``stamp``."""

def decode_to_json(type_name: str, data: bytes) -> str:
    """CDR bytes of a TwistStamped, PoseArray, LaserScan, Odometry or Observation → JSON."""

def encode_from_json(type_name: str, json: str) -> bytes:
    """JSON (ROS field names) of one of those types → CDR bytes."""

def encode_telemetry(
    tick: int,
    *,
    reward: float | None = None,
    cr: float | None = None,
    action: int | None = None,
    q_values: Sequence[float] | None = None,
    k_t: float | None = None,
    loss: float | None = None,
    self_index: int | None = None,
    prediction: Sequence[float] | None = None,
) -> bytes:
    """Telemetry JSON exactly as the Rust agent writes it (absent fields left out)."""

def decode_telemetry(data: bytes) -> str:
    """Validates telemetry bytes (size, schema, finite numbers); returns the JSON text."""

def validate_prefix(prefix: str) -> None: ...
def key_obs(prefix: str, k: int) -> str: ...
def key_cmd_vel(prefix: str, k: int) -> str: ...
def key_telemetry(prefix: str, k: int) -> str: ...
def key_agent_token(prefix: str, k: int) -> str: ...
def key_server_token(prefix: str) -> str: ...
def key_status(prefix: str) -> str: ...
def key_truth(prefix: str) -> str: ...
def key_control(prefix: str, op: str) -> str: ...
def robot_of(prefix: str, key: str) -> int | None: ...

# --------------------------------------------------------------------------------------- core

STATE_LEN: int
N_ACTIONS: int
ACTIONS_RADPS: list[float]
LINEAR_MPS: float
TURN_RADPS: float
DEFAULT_KT_PERIOD_STEPS: int
FEATURE_LEN: int
TARGET_LEN: int
WINDOW_LEN: int
HISTORY_HEADER: str
FRONTAL_HALF_ANGLE_DEG: float
METRICS: list[str]
CR_SOURCES: list[str]
ANTICIPATION_CHOICES: list[str]
"""Where Cr's positions come from: "lstm", "hindsight"."""
CR_CREDITS: list[str]
"""Which transition Cr goes to: "previous_action", "chosen_action"."""
LSTM_INPUTS: list[str]
"""What an LSTM's (v, ω) inputs are: "observed", "action"."""

SEED_PURPOSES: list[str]
"""Every seed purpose of :func:`derive_seed`, in the order of their tags."""

_SeedPurpose = Literal[
    "world", "agent", "lstm", "dqn_weights", "policy", "lstm_weights", "lstm_batches", "episode"
]

def derive_seed(parent: int, purpose: _SeedPurpose, index: int) -> int:
    """``arena_core::derive_seed``: the seed for ``purpose`` number ``index`` under ``parent``
    (the one derivation of every Arena seed, SplitMix64 over the three; see ``core/src/seed.rs``
    for the tree: ``agent`` of a run seed and a robot, ``dqn_weights`` / ``policy`` of an
    agent's seed, ``lstm_weights`` / ``lstm_batches`` of a ``train-lstm`` seed, ``world`` /
    ``lstm`` of an experiment seed). ``parent`` and ``index`` are ``u64``; ``ValueError`` for an
    unknown purpose, ``OverflowError`` for a negative or too large integer."""

class Rng:
    """``ChaCha8Rng::seed_from_u64(seed)``: the Rust agent's draws, bit for bit."""

    def __init__(self, seed: int) -> None: ...
    def random_f64(self) -> float: ...
    def random_range(self, n: int) -> int: ...

def wrap_angle_rad(angle_rad: float) -> float: ...
def zone_minima(scan: _Floats, half_angle_deg: float = 70.0) -> tuple[float, float, float]: ...
def frontal_min_m(scan: _Floats, half_angle_deg: float = 70.0) -> float: ...

@final
class StateConfig:
    def __init__(
        self,
        *,
        v_max_mps: float = 0.25,
        range_max_m: float = 3.5,
        arena_side_m: float = 2.5,
        zone_half_angle_deg: float = 70.0,
        order: Literal["self_first", "received"] = "self_first",
    ) -> None: ...
    @property
    def v_max_mps(self) -> float: ...
    @property
    def range_max_m(self) -> float: ...
    @property
    def arena_side_m(self) -> float: ...
    @property
    def zone_half_angle_deg(self) -> float: ...
    @property
    def order(self) -> str: ...
    def to_json(self) -> str:
        """The configuration as the JSON of the Rust ``StateConfig``."""

def build_state(
    config: StateConfig, linear_mps: float, scan: _Floats, poses: _Poses, self_index: int
) -> _F32:
    """The normalised 11-variable state."""

def nearest_other(poses: _Poses, self_index: int) -> int | None: ...
def expected_scan(
    pose: _Pose,
    obstacles: _Poses,
    n_rays: int = 360,
    *,
    arena_side_m: float = 2.5,
    robot_radius_m: float = 0.105,
    range_min_m: float = 0.12,
    range_max_m: float = 3.5,
) -> _F32: ...

@final
class Identification:
    @property
    def self_index(self) -> int: ...
    @property
    def self_pose(self) -> _Pose: ...
    @property
    def margin_m(self) -> float: ...
    @property
    def method(self) -> Literal["tracking", "bootstrap"]: ...

class SelfIdentifier:
    def __init__(
        self,
        *,
        arena_side_m: float = 2.5,
        robot_radius_m: float = 0.105,
        range_min_m: float = 0.12,
        range_max_m: float = 3.5,
        lost_threshold_m: float = 0.25,
        tie_epsilon_m: float = 0.02,
        bootstrap_error_cap_m: float = 0.5,
        bootstrap_min_margin_m: float = 0.02,
    ) -> None: ...
    def identify(self, odom: _Pose, scan: _Floats, poses: _Poses) -> Identification: ...
    def predict(self, odom: _Pose) -> _Pose | None: ...
    def reset(self) -> None: ...
    def config_json(self) -> str:
        """Its configuration as the JSON of the Rust ``IdentifyConfig``."""
    def record_truth(self, was_correct: bool) -> None: ...
    def stats(self) -> dict[str, int]: ...

@final
class RewardConfig:
    def __init__(
        self,
        *,
        collision_threshold_m: float = 0.225,
        near_threshold_m: float = 0.45,
        collision_reward: float = -1.0,
        near_reward: float = -0.2,
        clear_reward: float = 1.0,
        zone_half_angle_deg: float = 70.0,
    ) -> None: ...
    def reward(self, frontal_min_m: float) -> float: ...
    def reward_for_scan(self, next_scan: _Floats) -> float: ...
    def to_json(self) -> str:
        """The configuration as the JSON of the Rust ``RewardConfig``."""

@final
class AnticipationConfig:
    def __init__(
        self,
        *,
        metric: str = "euclidean",
        k: float = 1.0,
        danger_threshold: float = 0.225,
        caution_threshold: float = 0.45,
        danger_cr: float = -0.2,
        caution_cr: float = 0.0,
        clear_cr: float = 0.2,
        source: str = "lstm",
        credit: str = "previous_action",
    ) -> None:
        """Raises ValueError for an unknown source or credit, a non-finite number, or
        danger_threshold > caution_threshold."""
    @property
    def metric(self) -> str: ...
    @property
    def k(self) -> float: ...
    @property
    def source(self) -> str: ...
    @property
    def credit(self) -> str: ...
    def cr_from_row(self, row: HistoryRow) -> float:
        """The hindsight Cr of a row: from its (self x, y, other x, y) as float32."""
    def cr_model_free(self, row: HistoryRow, previous: HistoryRow | None = None) -> float | None: ...
    def cr(self, p1: tuple[float, float], p2: tuple[float, float]) -> float: ...
    def cr_from_prediction(self, prediction: _Floats) -> float: ...
    def weighted(self, cr: float) -> float: ...
    def to_json(self) -> str:
        """The configuration as the JSON of the Rust ``AnticipationConfig``."""

@final
class CrLedger:
    """``arena_core::CrLedger``: which transition each tick's Cr goes to, and when."""

    def __init__(self, source: str = "lstm", credit: str = "previous_action") -> None: ...
    @property
    def source(self) -> str: ...
    @property
    def credit(self) -> str: ...
    def cr_before_action(self) -> bool: ...
    def cr_after_action(self) -> bool: ...
    def holds(self) -> bool: ...
    def settle(self, cr_now: float | None, formed: object | None) -> tuple[Any, float] | None:
        """At tick t before the action: (transition, Cr) to store now, or None."""
    def after_action(self, cr: float | None) -> None: ...
    def end_episode(self) -> None:
        """At an episode boundary: drops what is held or pending."""

def condition_on_action(window: _F32, v_mps: float, omega_radps: float) -> _F32:
    """A copy of a float32 window [n, 8]: rows but the last take the next row's (v, ω), the
    last the commanded (v_mps, omega_radps)."""

def metric_distance(metric: str, p1: tuple[float, float], p2: tuple[float, float]) -> float: ...
def k_t(step: int, period: int) -> float: ...
def boltzmann_probabilities(q: _Floats, k_t: float) -> list[float]: ...
def sample_action(probs: Sequence[float], rng: Rng) -> int: ...
def action_angular_radps(index: int, turn_radps: float = 0.15) -> float | None: ...

@final
class Choice:
    @property
    def action(self) -> int: ...
    @property
    def probabilities(self) -> list[float]: ...
    @property
    def draw(self) -> float:
        """The uniform draw in [0, Σ probabilities) that picked the action."""
    @property
    def k_t(self) -> float: ...

@final
class BoltzmannPolicy:
    def __init__(self, period_steps: int = 10_000) -> None: ...
    @property
    def period_steps(self) -> int: ...
    def k_t(self, step: int) -> float: ...
    def to_json(self) -> str:
        """The schedule as the JSON of the Rust ``BoltzmannPolicy``."""
    def choose(self, q: _Floats, step: int, rng: Rng) -> Choice: ...

@final
class OrcaDecision:
    """One decision of an ``OrcaPolicy``, and what it was computed from."""

    @property
    def action(self) -> int:
        """0: -turn (right), 1: straight, 2: +turn (left)."""
    @property
    def angular_radps(self) -> float: ...
    @property
    def linear_mps(self) -> float: ...
    @property
    def self_index(self) -> int:
        """Index of the own pose in the received list."""
    @property
    def period_s(self) -> float: ...
    @property
    def preferred_velocity(self) -> tuple[float, float]:
        """Straight ahead at the linear speed (m/s)."""
    @property
    def own_velocity(self) -> tuple[float, float]:
        """The own velocity estimated from consecutive pose lists (m/s)."""
    @property
    def orca_velocity(self) -> tuple[float, float]:
        """RVO2's ORCA velocity, of at most the linear speed (m/s)."""
    @property
    def steering_velocity(self) -> tuple[float, float]:
        """The velocity the action approximates (m/s): with ``full_speed`` the permitted one of
        full speed nearest the heading, if any, else ``orca_velocity``."""
    @property
    def neighbours(self) -> int: ...

class OrcaPolicy:
    """The ORCA baseline (``arena_core::OrcaPolicy``); every setting left out takes the Rust
    ``OrcaConfig``'s default (``config_json`` shows them)."""

    def __init__(
        self,
        *,
        linear_mps: float | None = None,
        turn_radps: float | None = None,
        arena_side_m: float | None = None,
        robot_radius_m: float | None = None,
        safety_margin_m: float | None = None,
        time_horizon_s: float | None = None,
        obstacle_time_horizon_s: float | None = None,
        neighbor_dist_m: float | None = None,
        max_match_speed_mps: float | None = None,
        default_period_s: float | None = None,
        full_speed: bool | None = None,
    ) -> None:
        """``ValueError`` for a setting out of range."""
    def decide(self, obs: Observation) -> OrcaDecision:
        """The decision for an observation (``ValueError`` if self-identification fails)."""
    def decide_inputs(
        self, tick: int, episode: int, stamp_s: float, odom: _Pose, scan: _Floats, poses: _Poses
    ) -> OrcaDecision:
        """The decision for raw inputs."""
    def reset(self) -> None:
        """Forgets the past: the next decision bootstraps and sees every velocity as zero."""
    def config_json(self) -> str:
        """Its settings as the JSON of the Rust ``OrcaConfig``."""

class ReplayBuffer:
    def __init__(self, capacity: int) -> None: ...
    def push(
        self, state: _Floats, action: int, reward: float, cr: float, next_state: _Floats
    ) -> None: ...
    def __len__(self) -> int: ...
    @property
    def capacity(self) -> int: ...
    def clear(self) -> None: ...
    def sample(
        self, batch: int, rng: Rng
    ) -> tuple[_F32, npt.NDArray[np.int64], _F32, _F32, _F32]:
        """``(states [B, 11], actions [B], rewards [B], crs [B], next_states [B, 11])``."""

@final
class HistoryRow:
    def __init__(
        self, tick: int, v_mps: float, omega_radps: float, me: _Pose, other: _Pose
    ) -> None: ...
    @staticmethod
    def from_features(tick: int, features: _Floats) -> HistoryRow: ...
    @property
    def tick(self) -> int: ...
    @property
    def features(self) -> _F32: ...
    def target(self) -> _F32: ...

class RollingHistory:
    def __init__(self, len: int = 20) -> None: ...
    def push(self, row: HistoryRow) -> None: ...
    def clear(self) -> None: ...
    def __len__(self) -> int: ...
    def is_full(self) -> bool: ...
    def window(self) -> _F32 | None: ...

class HistoryWriter:
    def __init__(self, path: _Path, flush_every_rows: int = 100) -> None: ...
    @property
    def path(self) -> Path: ...
    @property
    def rows_written(self) -> int: ...
    def write_row(self, row: HistoryRow) -> None: ...
    def flush(self) -> None: ...
    def finish(self) -> int: ...

def read_history(path: _Path) -> tuple[npt.NDArray[np.uint64], _F32, int]: ...
def load_windows(
    paths: Sequence[_Path], len: int = 20, inputs: str = "observed"
) -> tuple[_F32, _F32, int]: ...

# ------------------------------------------------------------------------------------ records

SCHEMA_VERSION: int
"""``arena_records::SCHEMA_VERSION``: every JSON record carries it as ``schema_version``."""
EPOCH_LOSS_HEADER: str
"""The header line of ``<model>.losses.csv`` (``arena_records::EpochLoss``), newline included."""

def write_lstm_outcome(path: _Path, json_text: str) -> None:
    """Parses ``json_text`` as an ``arena_records::LstmOutcome`` and writes it to ``path``
    atomically (pretty JSON); ``ValueError`` naming the field if one is missing, unknown or of the
    wrong type, or if ``schema_version`` is not :data:`SCHEMA_VERSION`."""

GIT_COMMIT: str
"""The commit the native module was built from (``+dirty`` when tracked files differed), or
``unknown``."""

def write_agent_record(path: _Path, json_text: str) -> None:
    """Parses ``json_text`` as an ``arena_records::AgentRecord`` and writes it to ``path``
    atomically; ``ValueError`` naming the field if one is missing, unknown or mistyped."""

def agent_options_schema() -> str:
    """The agent's options as JSON (``arena_agent_rs::options::schema``): a list of commands
    (``run``, ``train-lstm``, ``twin``), each ``{name, about, options}``, each option ``{name,
    flag, kind, choices, default, repeatable, many, required, value_name, help}`` with ``kind``
    one of ``int``, ``float``, ``str``, ``path``, ``flag`` and ``default`` as written on the
    command line. ``arena_agent.cli`` builds its parsers from it."""

def read_serve_ready(path: _Path) -> str | None:
    """An ``arena serve --ready-file`` (``arena_records::ServeReady``, checked as the Rust reader
    checks it) as JSON text, or None while the file does not exist."""

def status_state(payload: bytes) -> str | None:
    """The state of a ``<prefix>/status`` payload (``RunState::of_status``), or None."""

def state_is_over(state: str) -> bool:
    """Whether a status state says the run has ended (``RunState::is_over``)."""

def lstm_outcome_path(model: _Path) -> Path:
    """``<model>.json``: the model's extension replaced by ``json``."""

def losses_csv_path(model: _Path) -> Path:
    """``<model>.losses.csv``: the default loss file of ``model``."""

def epoch_loss_row(
    epoch: int, train_loss: float, val_loss: float | None, val_rmse_m: float | None
) -> str:
    """One ``<model>.losses.csv`` row (``arena_records::EpochLoss``), newline included."""

@final
class Batch:
    """The batched in-process mode (Rust ``arena_step::Batch``): one arena per seed, each as
    ``arena serve --seed S --episode-ticks E`` serves it in lockstep, stepped in one call with
    the GIL released and the arenas spread over ``threads`` threads (0: one per core, each
    given at least 64 arenas; persistent: created with the batch, the calling thread one of
    them, parked between steps, each stepping the same consecutive arenas). Row ``i·R + r``
    of every array is robot ``r`` of arena ``i``. ``arena_agent.batch.BatchRobotEnv`` is the
    Gymnasium vector env over it."""

    def __init__(
        self,
        seeds: list[int],
        *,
        episode_ticks: int = 0,
        threads: int = 0,
        sim_json: str | None = None,
        pose_order: str = "self_first",
    ) -> None: ...
    @property
    def n_arenas(self) -> int: ...
    @property
    def robots(self) -> int: ...
    def reset(self, seeds: list[int]) -> npt.NDArray[np.float32]:
        """Every arena from its seed again; the ``[N·R, 11]`` states of tick 0."""
    def step_actions(
        self, actions: npt.NDArray[np.int64], *, linear_mps: float, turn_radps: float
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
        """One tick with discrete actions; ``(states, rewards, truncated)``."""
    def step_commands(
        self, commands: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
        """One tick with ``[N·R, 2]`` (linear m/s, angular rad/s); ``(states, rewards,
        truncated)``. A command off the robot's limits raises ``ValueError``."""
    def states(self) -> npt.NDArray[np.float32]: ...
    def poses(self) -> npt.NDArray[np.float64]:
        """Ground-truth ``[N·R, 3]`` (x_m, y_m, heading_rad)."""
    def scans(self) -> npt.NDArray[np.float32]:
        """The current observations' scans ``[N·R, rays]``."""
    def ticks(self) -> list[tuple[int, int]]:
        """Each arena's ``(tick, episode)``."""
