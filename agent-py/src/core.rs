//! `arena-core` for Python: seed derivation, self-identification, state, reward, Cr, Boltzmann
//! policy, replay buffer, history, the ORCA baseline. The same code the Rust agent runs (see
//! agent-rs/src/learner.rs and agent-rs/src/policy.rs).

use std::path::PathBuf;

use arena_core::{
    AnticipationConfig, BoltzmannPolicy, CrCredit, CrLedger, CrSource, DatasetError, HistoryRow,
    HistoryWriter, IdentifyConfig, LstmInputs, Method, Metric, OrcaConfig, OrcaDecision, OrcaInput,
    OrcaPolicy, Pose2, PoseOrder, ReplayBuffer, RewardConfig, RollingHistory, SeedPurpose,
    SelfIdentifier, StateConfig, Transition, FEATURE_LEN, STATE_LEN, TARGET_LEN,
};
use numpy::{PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::conv::{
    array1, array2, array3, f32_array, f32_vec, parse_pose, parse_poses, pose_tuple, value_error,
};
use crate::protocol::PyObservation;

fn dataset_error(e: DatasetError) -> PyErr {
    match e {
        DatasetError::Io { .. } => PyOSError::new_err(e.to_string()),
        other => PyValueError::new_err(other.to_string()),
    }
}

/// A configuration as the JSON text of its Rust type (`agent.json`'s `hyperparameters` groups:
/// the same keys the Rust agent writes, from the same `serde` derive).
fn config_json(value: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(value).map_err(value_error)
}

fn parse_metric(s: &str) -> PyResult<Metric> {
    s.parse().map_err(value_error)
}

fn parse_order(s: &str) -> PyResult<PoseOrder> {
    s.parse().map_err(value_error)
}

// ------------------------------------------------------------------------------------- RNG

/// The seeded `ChaCha8Rng` the Rust agent draws from (`seed_from_u64`): the same seed gives
/// the same policy draws and replay batches in both languages.
#[pyclass(name = "Rng", module = "arena_agent._native")]
pub struct PyRng {
    inner: ChaCha8Rng,
}

#[pymethods]
impl PyRng {
    #[new]
    fn new(seed: u64) -> Self {
        PyRng {
            inner: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A uniform float in [0, 1) (`rng.random::<f64>()`).
    fn random_f64(&mut self) -> f64 {
        self.inner.random::<f64>()
    }

    /// A uniform integer in [0, n) (`rng.random_range(0..n)`); `ValueError` if n is 0.
    fn random_range(&mut self, n: usize) -> PyResult<usize> {
        if n == 0 {
            return Err(PyValueError::new_err("random_range needs n > 0"));
        }
        Ok(self.inner.random_range(0..n))
    }
}

/// `arena_core::derive_seed`: the seed for `purpose` number `index` under `parent` (the one
/// derivation of every Arena seed; `purpose` by its snake-case name, `ValueError` if unknown).
#[pyfunction]
fn derive_seed(parent: u64, purpose: &str, index: u64) -> PyResult<u64> {
    let purpose: SeedPurpose = purpose.parse().map_err(value_error)?;
    Ok(arena_core::derive_seed(parent, purpose, index))
}

// ------------------------------------------------------------------------------ zones, state

/// Wraps an angle to (−π, π].
#[pyfunction]
fn wrap_angle_rad(angle_rad: f64) -> f64 {
    arena_core::wrap_angle_rad(angle_rad)
}

/// Minimum range of each frontal zone `(right, centre, left)`; inf for a zone without rays.
#[pyfunction]
#[pyo3(signature = (scan, half_angle_deg=arena_core::FRONTAL_HALF_ANGLE_DEG))]
fn zone_minima(scan: &Bound<'_, PyAny>, half_angle_deg: f64) -> PyResult<(f64, f64, f64)> {
    let m = arena_core::zone_minima_with(&f32_vec(scan)?, half_angle_deg);
    Ok((m[0], m[1], m[2]))
}

/// Minimum range over the frontal zone.
#[pyfunction]
#[pyo3(signature = (scan, half_angle_deg=arena_core::FRONTAL_HALF_ANGLE_DEG))]
fn frontal_min_m(scan: &Bound<'_, PyAny>, half_angle_deg: f64) -> PyResult<f64> {
    Ok(arena_core::frontal_min_with(
        &f32_vec(scan)?,
        half_angle_deg,
    ))
}

/// Normalisation constants and pose order of the 11-variable state.
#[pyclass(name = "StateConfig", module = "arena_agent._native", frozen)]
#[derive(Clone)]
pub struct PyStateConfig {
    inner: StateConfig,
}

#[pymethods]
impl PyStateConfig {
    #[new]
    #[pyo3(signature = (*, v_max_mps=0.25, range_max_m=3.5, arena_side_m=2.5,
                        zone_half_angle_deg=70.0, order="self_first"))]
    fn new(
        v_max_mps: f64,
        range_max_m: f64,
        arena_side_m: f64,
        zone_half_angle_deg: f64,
        order: &str,
    ) -> PyResult<Self> {
        Ok(PyStateConfig {
            inner: StateConfig {
                v_max_mps,
                range_max_m,
                arena_side_m,
                zone_half_angle_deg,
                order: parse_order(order)?,
            },
        })
    }
    #[getter]
    fn v_max_mps(&self) -> f64 {
        self.inner.v_max_mps
    }
    #[getter]
    fn range_max_m(&self) -> f64 {
        self.inner.range_max_m
    }
    #[getter]
    fn arena_side_m(&self) -> f64 {
        self.inner.arena_side_m
    }
    #[getter]
    fn zone_half_angle_deg(&self) -> f64 {
        self.inner.zone_half_angle_deg
    }
    #[getter]
    fn order(&self) -> &'static str {
        self.inner.order.as_str()
    }
    /// The configuration as the JSON of the Rust `StateConfig`.
    fn to_json(&self) -> PyResult<String> {
        config_json(&self.inner)
    }
    fn __repr__(&self) -> String {
        format!("{:?}", self.inner)
    }
}

/// The normalised 11-variable state (float32) from the measured speed, the scan, the pose list
/// as received and my index in it.
#[pyfunction]
fn build_state<'py>(
    py: Python<'py>,
    config: &PyStateConfig,
    linear_mps: f64,
    scan: &Bound<'py, PyAny>,
    poses: &Bound<'py, PyAny>,
    self_index: usize,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let scan = f32_vec(scan)?;
    let poses = parse_poses(poses)?;
    let s = arena_core::build_state(&config.inner, linear_mps, &scan, &poses, self_index)
        .map_err(value_error)?;
    Ok(array1(py, s.to_vec()))
}

/// Index of the robot nearest to `poses[self_index]` (ties → lowest index), or None.
#[pyfunction]
fn nearest_other(poses: &Bound<'_, PyAny>, self_index: usize) -> PyResult<Option<usize>> {
    Ok(arena_core::nearest_other(&parse_poses(poses)?, self_index))
}

// --------------------------------------------------------------------------- identification

/// The scan a robot would see from `pose` against the walls and the circles of `obstacles`
/// (the model of the identification bootstrap), float32, `n_rays` rays.
#[pyfunction]
#[pyo3(signature = (pose, obstacles, n_rays=360, *, arena_side_m=2.5, robot_radius_m=0.105,
                    range_min_m=0.12, range_max_m=3.5))]
#[allow(clippy::too_many_arguments)]
fn expected_scan<'py>(
    py: Python<'py>,
    pose: &Bound<'py, PyAny>,
    obstacles: &Bound<'py, PyAny>,
    n_rays: usize,
    arena_side_m: f64,
    robot_radius_m: f64,
    range_min_m: f64,
    range_max_m: f64,
) -> PyResult<Bound<'py, PyArray1<f32>>> {
    let model = arena_core::ScanModel {
        arena_side_m,
        robot_radius_m,
        range_min_m,
        range_max_m,
    };
    let scan = model.expected_scan(parse_pose(pose)?, &parse_poses(obstacles)?, n_rays);
    Ok(array1(py, scan.iter().map(|&r| r as f32).collect()))
}

/// One identification: my index in the list, my pose, the margin and how it was made.
#[pyclass(name = "Identification", module = "arena_agent._native", frozen)]
pub struct PyIdentification {
    #[pyo3(get)]
    self_index: usize,
    #[pyo3(get)]
    self_pose: (f64, f64, f64),
    #[pyo3(get)]
    margin_m: f64,
    #[pyo3(get)]
    method: &'static str,
}

#[pymethods]
impl PyIdentification {
    fn __repr__(&self) -> String {
        format!(
            "Identification(self_index={}, self_pose={:?}, margin_m={}, method={:?})",
            self.self_index, self.self_pose, self.margin_m, self.method
        )
    }
}

/// Finds the agent's own pose in the anonymous list, tick after tick (odometry tracking,
/// bootstrapped from the scan).
#[pyclass(name = "SelfIdentifier", module = "arena_agent._native")]
pub struct PySelfIdentifier {
    inner: SelfIdentifier,
}

#[pymethods]
impl PySelfIdentifier {
    #[new]
    #[pyo3(signature = (*, arena_side_m=2.5, robot_radius_m=0.105, range_min_m=0.12,
                        range_max_m=3.5, lost_threshold_m=0.25, tie_epsilon_m=0.02,
                        bootstrap_error_cap_m=0.5, bootstrap_min_margin_m=0.02))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        arena_side_m: f64,
        robot_radius_m: f64,
        range_min_m: f64,
        range_max_m: f64,
        lost_threshold_m: f64,
        tie_epsilon_m: f64,
        bootstrap_error_cap_m: f64,
        bootstrap_min_margin_m: f64,
    ) -> Self {
        PySelfIdentifier {
            inner: SelfIdentifier::new(IdentifyConfig {
                arena_side_m,
                robot_radius_m,
                range_min_m,
                range_max_m,
                lost_threshold_m,
                tie_epsilon_m,
                bootstrap_error_cap_m,
                bootstrap_min_margin_m,
            }),
        }
    }

    /// Identifies my pose in `poses` from my odometry pose (odom frame) and my scan.
    fn identify(
        &mut self,
        odom: &Bound<'_, PyAny>,
        scan: &Bound<'_, PyAny>,
        poses: &Bound<'_, PyAny>,
    ) -> PyResult<PyIdentification> {
        let scan = f32_vec(scan)?;
        let poses = parse_poses(poses)?;
        let id = self
            .inner
            .identify(parse_pose(odom)?, &scan, &poses)
            .map_err(value_error)?;
        Ok(PyIdentification {
            self_index: id.self_index,
            self_pose: pose_tuple(id.self_pose),
            margin_m: id.margin_m,
            method: match id.method {
                Method::Tracking => "tracking",
                Method::Bootstrap => "bootstrap",
            },
        })
    }

    /// The arena pose predicted from the last anchor and `odom`, None before the first call.
    fn predict(&self, odom: &Bound<'_, PyAny>) -> PyResult<Option<(f64, f64, f64)>> {
        Ok(self.inner.predict(parse_pose(odom)?).map(pose_tuple))
    }

    /// Forgets the anchor: the next call bootstraps.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Its configuration as the JSON of the Rust `IdentifyConfig`.
    fn config_json(&self) -> PyResult<String> {
        config_json(self.inner.config())
    }

    /// Reports whether an earlier identification was right.
    fn record_truth(&mut self, was_correct: bool) {
        self.inner.record_truth(was_correct);
    }

    /// Counters: calls, bootstraps, checked, correct.
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("calls", s.calls)?;
        d.set_item("bootstraps", s.bootstraps)?;
        d.set_item("checked", s.checked)?;
        d.set_item("correct", s.correct)?;
        Ok(d)
    }
}

// ------------------------------------------------------------------------------- reward, Cr

/// Thresholds and values of the reward R (the paper's by default).
#[pyclass(name = "RewardConfig", module = "arena_agent._native", frozen)]
pub struct PyRewardConfig {
    inner: RewardConfig,
}

#[pymethods]
impl PyRewardConfig {
    #[new]
    #[pyo3(signature = (*, collision_threshold_m=0.225, near_threshold_m=0.45,
                        collision_reward=-1.0, near_reward=-0.2, clear_reward=1.0,
                        zone_half_angle_deg=70.0))]
    fn new(
        collision_threshold_m: f64,
        near_threshold_m: f64,
        collision_reward: f64,
        near_reward: f64,
        clear_reward: f64,
        zone_half_angle_deg: f64,
    ) -> Self {
        PyRewardConfig {
            inner: RewardConfig {
                collision_threshold_m,
                near_threshold_m,
                collision_reward,
                near_reward,
                clear_reward,
                zone_half_angle_deg,
            },
        }
    }

    /// R for a frontal minimum distance.
    fn reward(&self, frontal_min_m: f64) -> f64 {
        self.inner.reward(frontal_min_m)
    }

    /// R_t of the action A_t, from the scan of the observation that follows it.
    fn reward_for_scan(&self, next_scan: &Bound<'_, PyAny>) -> PyResult<f64> {
        Ok(self.inner.reward_for_scan(&f32_vec(next_scan)?))
    }

    /// The configuration as the JSON of the Rust `RewardConfig`.
    fn to_json(&self) -> PyResult<String> {
        config_json(&self.inner)
    }
}

/// Source, credit, metric, thresholds, values and weight k of the anticipation term Cr
/// (validated: finite numbers, danger_threshold <= caution_threshold).
#[pyclass(name = "AnticipationConfig", module = "arena_agent._native", frozen)]
pub struct PyAnticipationConfig {
    inner: AnticipationConfig,
}

#[pymethods]
impl PyAnticipationConfig {
    #[new]
    #[pyo3(signature = (*, metric="euclidean", k=1.0, danger_threshold=0.225,
                        caution_threshold=0.45, danger_cr=-0.2, caution_cr=0.0, clear_cr=0.2,
                        source="lstm", credit="previous_action"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        metric: &str,
        k: f64,
        danger_threshold: f64,
        caution_threshold: f64,
        danger_cr: f64,
        caution_cr: f64,
        clear_cr: f64,
        source: &str,
        credit: &str,
    ) -> PyResult<Self> {
        let inner = AnticipationConfig {
            source: source.parse::<CrSource>().map_err(value_error)?,
            credit: credit.parse::<CrCredit>().map_err(value_error)?,
            metric: parse_metric(metric)?,
            danger_threshold,
            caution_threshold,
            danger_cr,
            caution_cr,
            clear_cr,
            k,
        };
        inner.validate().map_err(value_error)?;
        Ok(PyAnticipationConfig { inner })
    }
    #[getter]
    fn metric(&self) -> &'static str {
        self.inner.metric.as_str()
    }
    #[getter]
    fn k(&self) -> f64 {
        self.inner.k
    }
    /// "lstm" or "hindsight".
    #[getter]
    fn source(&self) -> &'static str {
        self.inner.source.as_str()
    }
    /// "previous_action" or "chosen_action".
    #[getter]
    fn credit(&self) -> &'static str {
        self.inner.credit.as_str()
    }

    /// Cr for the positions a history row holds (self x, y, other x, y as float32): the
    /// hindsight Cr of that tick.
    fn cr_from_row(&self, row: &PyHistoryRow) -> f64 {
        self.inner.cr_from_prediction(row.inner.target())
    }

    /// This tick's Cr from a source that needs no model (hindsight, present,
    /// constant_velocity): from `row`, and `previous` (the row of the tick before in this
    /// episode, or None) for constant_velocity; None for lstm or without a previous row.
    #[pyo3(signature = (row, previous=None))]
    fn cr_model_free(&self, row: &PyHistoryRow, previous: Option<&PyHistoryRow>) -> Option<f64> {
        self.inner
            .cr_model_free(&row.inner, previous.map(|p| &p.inner))
    }

    /// Cr for predicted positions p1 (me) and p2 (the other).
    fn cr(&self, p1: (f64, f64), p2: (f64, f64)) -> f64 {
        self.inner.cr([p1.0, p1.1], [p2.0, p2.1])
    }

    /// Cr for an LSTM output (x1, y1, x2, y2), taken as float32 as the Rust agent does.
    fn cr_from_prediction(&self, prediction: &Bound<'_, PyAny>) -> PyResult<f64> {
        Ok(self
            .inner
            .cr_from_prediction(f32_array::<4>(prediction, "a prediction")?))
    }

    /// k · Cr.
    fn weighted(&self, cr: f64) -> f64 {
        self.inner.weighted(cr)
    }

    /// The configuration as the JSON of the Rust `AnticipationConfig`.
    fn to_json(&self) -> PyResult<String> {
        config_json(&self.inner)
    }
}

/// `arena_core::CrLedger`: which transition each tick's Cr is credited to, and when, for a
/// (source, credit) combination — the Rust learner's logic, run by the Python learner. The
/// transitions are any Python objects.
#[pyclass(name = "CrLedger", module = "arena_agent._native")]
pub struct PyCrLedger {
    inner: CrLedger<Py<PyAny>>,
}

#[pymethods]
impl PyCrLedger {
    #[new]
    #[pyo3(signature = (source="lstm", credit="previous_action"))]
    fn new(source: &str, credit: &str) -> PyResult<Self> {
        Ok(PyCrLedger {
            inner: CrLedger::new(
                source.parse::<CrSource>().map_err(value_error)?,
                credit.parse::<CrCredit>().map_err(value_error)?,
            ),
        })
    }

    #[getter]
    fn source(&self) -> &'static str {
        self.inner.source().as_str()
    }

    #[getter]
    fn credit(&self) -> &'static str {
        self.inner.credit().as_str()
    }

    /// Whether this tick's Cr is computed before the action (all but lstm + chosen_action).
    fn cr_before_action(&self) -> bool {
        self.inner.cr_before_action()
    }

    /// Whether this tick's Cr is predicted after the action, conditioned on it.
    fn cr_after_action(&self) -> bool {
        self.inner.cr_after_action()
    }

    /// Whether a transition is held back awaiting next tick's Cr.
    fn holds(&self) -> bool {
        self.inner.holds()
    }

    /// At tick t before the action: the Cr computed now (or None) and the transition formed
    /// now (or None); returns (transition, Cr) to store now, or None.
    #[pyo3(signature = (cr_now, formed))]
    fn settle(
        &mut self,
        cr_now: Option<f64>,
        formed: Option<Py<PyAny>>,
    ) -> Option<(Py<PyAny>, f64)> {
        self.inner.settle(cr_now, formed)
    }

    /// At tick t after choosing a_t: the Cr predicted for a_t (lstm + chosen_action), or None.
    fn after_action(&mut self, cr: Option<f64>) {
        self.inner.after_action(cr);
    }

    /// At an episode boundary: drops what is held or pending (`CrLedger::end_episode`).
    fn end_episode(&mut self) {
        self.inner.end_episode();
    }
}

/// `arena_core::condition_on_action`: a copy of `window` (float32 `[n, 8]`) whose rows but the last take
/// the next row's (v, ω) and whose last row takes the commanded (v_mps, omega_radps) of the
/// action about to be applied (float32): the input of an `inputs = "action"` LSTM.
#[pyfunction]
fn condition_on_action<'py>(
    py: Python<'py>,
    window: numpy::PyReadonlyArray2<'py, f32>,
    v_mps: f64,
    omega_radps: f64,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let view = window.as_array();
    if view.ncols() != FEATURE_LEN {
        return Err(PyValueError::new_err(format!(
            "a window has rows of {FEATURE_LEN} features, got {}",
            view.ncols()
        )));
    }
    let mut rows: Vec<[f32; FEATURE_LEN]> = view
        .rows()
        .into_iter()
        .map(|r| std::array::from_fn(|j| r[j]))
        .collect();
    arena_core::condition_on_action(&mut rows, v_mps, omega_radps);
    let n = rows.len();
    array2(py, rows.into_iter().flatten().collect(), n, FEATURE_LEN)
}

/// The separation of p1 and p2 under `metric` (m, or m² for squared_euclidean).
#[pyfunction]
fn metric_distance(metric: &str, p1: (f64, f64), p2: (f64, f64)) -> PyResult<f64> {
    Ok(parse_metric(metric)?.distance([p1.0, p1.1], [p2.0, p2.1]))
}

// ----------------------------------------------------------------------------------- policy

/// k_t = 1 + ⌊step / period⌋ (1 forever if period is 0).
#[pyfunction]
fn k_t(step: u64, period: u64) -> f64 {
    arena_core::k_t(step, period)
}

/// Softmax of k_t · q, computed stably.
#[pyfunction]
fn boltzmann_probabilities(q: &Bound<'_, PyAny>, k_t: f64) -> PyResult<Vec<f64>> {
    Ok(arena_core::boltzmann_probabilities(&f32_vec(q)?, k_t))
}

/// Draws an index from `probs` with one uniform draw of `rng`.
#[pyfunction]
fn sample_action(probs: Vec<f64>, rng: &mut PyRng) -> PyResult<usize> {
    if probs.is_empty() {
        return Err(PyValueError::new_err(
            "sample_action needs at least one action",
        ));
    }
    Ok(arena_core::sample_action(&probs, &mut rng.inner))
}

/// Angular speed of action `index` with turning actions of ±`turn_radps` (default the
/// paper's 0.15), None if there is no such action.
#[pyfunction]
#[pyo3(signature = (index, turn_radps = arena_core::TURN_RADPS))]
fn action_angular_radps(index: usize, turn_radps: f64) -> Option<f64> {
    arena_core::action_angular_radps_with(index, turn_radps)
}

/// One decision of a BoltzmannPolicy.
#[pyclass(name = "Choice", module = "arena_agent._native", frozen)]
pub struct PyChoice {
    #[pyo3(get)]
    action: usize,
    #[pyo3(get)]
    probabilities: Vec<f64>,
    #[pyo3(get)]
    draw: f64,
    #[pyo3(get)]
    k_t: f64,
}

#[pymethods]
impl PyChoice {
    fn __repr__(&self) -> String {
        format!(
            "Choice(action={}, probabilities={:?}, k_t={})",
            self.action, self.probabilities, self.k_t
        )
    }
}

/// The paper's exploration policy: Boltzmann over Q with the k_t schedule.
#[pyclass(name = "BoltzmannPolicy", module = "arena_agent._native", frozen)]
pub struct PyBoltzmannPolicy {
    inner: BoltzmannPolicy,
}

#[pymethods]
impl PyBoltzmannPolicy {
    #[new]
    #[pyo3(signature = (period_steps=arena_core::DEFAULT_KT_PERIOD_STEPS))]
    fn new(period_steps: u64) -> Self {
        PyBoltzmannPolicy {
            inner: BoltzmannPolicy { period_steps },
        }
    }
    #[getter]
    fn period_steps(&self) -> u64 {
        self.inner.period_steps
    }

    /// k_t at decision `step`.
    fn k_t(&self, step: u64) -> f64 {
        self.inner.k_t(step)
    }

    /// The schedule as the JSON of the Rust `BoltzmannPolicy`.
    fn to_json(&self) -> PyResult<String> {
        config_json(&self.inner)
    }

    /// Draws the action for Q-values `q` (float32) at decision `step`.
    fn choose(&self, q: &Bound<'_, PyAny>, step: u64, rng: &mut PyRng) -> PyResult<PyChoice> {
        let q = f32_vec(q)?;
        if q.is_empty() {
            return Err(PyValueError::new_err("choose needs at least one Q-value"));
        }
        let c = self.inner.choose(&q, step, &mut rng.inner);
        Ok(PyChoice {
            action: c.action,
            probabilities: c.probabilities,
            draw: c.draw,
            k_t: c.k_t,
        })
    }
}

// ------------------------------------------------------------------------------------ ORCA

/// One decision of an OrcaPolicy, and what it was computed from.
#[pyclass(name = "OrcaDecision", module = "arena_agent._native", frozen)]
pub struct PyOrcaDecision {
    /// The action index (0: -turn, 1: straight, 2: +turn).
    #[pyo3(get)]
    action: usize,
    #[pyo3(get)]
    angular_radps: f64,
    #[pyo3(get)]
    linear_mps: f64,
    /// Index of the own pose in the received list.
    #[pyo3(get)]
    self_index: usize,
    #[pyo3(get)]
    period_s: f64,
    #[pyo3(get)]
    preferred_velocity: (f64, f64),
    #[pyo3(get)]
    own_velocity: (f64, f64),
    /// RVO2's ORCA velocity (at most the linear speed).
    #[pyo3(get)]
    orca_velocity: (f64, f64),
    /// The velocity the action approximates.
    #[pyo3(get)]
    steering_velocity: (f64, f64),
    #[pyo3(get)]
    neighbours: usize,
}

impl From<OrcaDecision> for PyOrcaDecision {
    fn from(d: OrcaDecision) -> Self {
        let pair = |v: [f64; 2]| (v[0], v[1]);
        PyOrcaDecision {
            action: d.action,
            angular_radps: d.angular_radps,
            linear_mps: d.linear_mps,
            self_index: d.self_index,
            period_s: d.period_s,
            preferred_velocity: pair(d.preferred_velocity),
            own_velocity: pair(d.own_velocity),
            orca_velocity: pair(d.orca_velocity),
            steering_velocity: pair(d.steering_velocity),
            neighbours: d.neighbours,
        }
    }
}

#[pymethods]
impl PyOrcaDecision {
    fn __repr__(&self) -> String {
        format!(
            "OrcaDecision(action={}, self_index={}, orca_velocity={:?}, steering_velocity={:?})",
            self.action, self.self_index, self.orca_velocity, self.steering_velocity
        )
    }
}

/// The ORCA baseline (`arena_core::OrcaPolicy`): self-identification, velocities from
/// consecutive pose lists, ORCA against the walls and the other robots, the nearest of the
/// three actions. Every setting left out takes the Rust `OrcaConfig`'s default.
#[pyclass(name = "OrcaPolicy", module = "arena_agent._native")]
pub struct PyOrcaPolicy {
    inner: OrcaPolicy,
}

#[pymethods]
impl PyOrcaPolicy {
    #[new]
    #[pyo3(signature = (*, linear_mps=None, turn_radps=None, arena_side_m=None,
                        robot_radius_m=None, safety_margin_m=None, time_horizon_s=None,
                        obstacle_time_horizon_s=None, neighbor_dist_m=None,
                        max_match_speed_mps=None, default_period_s=None, full_speed=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        linear_mps: Option<f64>,
        turn_radps: Option<f64>,
        arena_side_m: Option<f64>,
        robot_radius_m: Option<f64>,
        safety_margin_m: Option<f64>,
        time_horizon_s: Option<f64>,
        obstacle_time_horizon_s: Option<f64>,
        neighbor_dist_m: Option<f64>,
        max_match_speed_mps: Option<f64>,
        default_period_s: Option<f64>,
        full_speed: Option<bool>,
    ) -> PyResult<Self> {
        let d = OrcaConfig::default();
        let config = OrcaConfig {
            linear_mps: linear_mps.unwrap_or(d.linear_mps),
            turn_radps: turn_radps.unwrap_or(d.turn_radps),
            arena_side_m: arena_side_m.unwrap_or(d.arena_side_m),
            robot_radius_m: robot_radius_m.unwrap_or(d.robot_radius_m),
            safety_margin_m: safety_margin_m.unwrap_or(d.safety_margin_m),
            time_horizon_s: time_horizon_s.unwrap_or(d.time_horizon_s),
            obstacle_time_horizon_s: obstacle_time_horizon_s.unwrap_or(d.obstacle_time_horizon_s),
            neighbor_dist_m: neighbor_dist_m.unwrap_or(d.neighbor_dist_m),
            max_match_speed_mps: max_match_speed_mps.unwrap_or(d.max_match_speed_mps),
            default_period_s: default_period_s.unwrap_or(d.default_period_s),
            full_speed: full_speed.unwrap_or(d.full_speed),
        };
        Ok(PyOrcaPolicy {
            inner: OrcaPolicy::new(config).map_err(value_error)?,
        })
    }

    /// The decision for an observation, converted exactly as the Rust agent converts it;
    /// `ValueError` if self-identification fails.
    fn decide(&mut self, obs: &PyObservation) -> PyResult<PyOrcaDecision> {
        let o = &obs.inner;
        let pose = |p: &arena_protocol::msg::Pose| {
            Pose2::new(p.position.x, p.position.y, p.orientation.yaw_rad())
        };
        let poses: Vec<Pose2> = o.poses.poses.iter().map(pose).collect();
        let d = self
            .inner
            .decide(&OrcaInput {
                tick: o.tick,
                episode: o.episode,
                stamp_s: o.header.stamp.as_secs_f64(),
                odom: pose(&o.odom.pose.pose),
                scan: &o.scan.ranges,
                poses: &poses,
            })
            .map_err(value_error)?;
        Ok(d.into())
    }

    /// The decision for raw inputs: tick, episode, stamp (s), odometry pose `(x, y, heading)`,
    /// scan (float32), the `[N, 3]` pose list.
    fn decide_inputs(
        &mut self,
        tick: u64,
        episode: u32,
        stamp_s: f64,
        odom: &Bound<'_, PyAny>,
        scan: &Bound<'_, PyAny>,
        poses: &Bound<'_, PyAny>,
    ) -> PyResult<PyOrcaDecision> {
        let scan = f32_vec(scan)?;
        let poses = parse_poses(poses)?;
        let d = self
            .inner
            .decide(&OrcaInput {
                tick,
                episode,
                stamp_s,
                odom: parse_pose(odom)?,
                scan: &scan,
                poses: &poses,
            })
            .map_err(value_error)?;
        Ok(d.into())
    }

    /// Forgets the past: the next decision bootstraps and sees every velocity as zero.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Its settings as the JSON of the Rust `OrcaConfig`.
    fn config_json(&self) -> PyResult<String> {
        config_json(self.inner.config())
    }
}

// ----------------------------------------------------------------------------------- replay

/// The experience replay buffer: a fixed-capacity ring of (s, a, R, Cr, s′).
#[pyclass(name = "ReplayBuffer", module = "arena_agent._native")]
pub struct PyReplayBuffer {
    inner: ReplayBuffer<Transition>,
}

type Batch<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray2<f32>>,
);

#[pymethods]
impl PyReplayBuffer {
    #[new]
    fn new(capacity: usize) -> PyResult<Self> {
        Ok(PyReplayBuffer {
            inner: ReplayBuffer::new(capacity).map_err(value_error)?,
        })
    }

    /// Adds a transition; the oldest is overwritten once full. `reward` and `cr` are stored as
    /// float32, as the Rust agent stores them.
    fn push(
        &mut self,
        state: &Bound<'_, PyAny>,
        action: usize,
        reward: f64,
        cr: f64,
        next_state: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        if action >= arena_core::N_ACTIONS {
            return Err(PyValueError::new_err(format!(
                "action {action} out of range 0..{}",
                arena_core::N_ACTIONS
            )));
        }
        self.inner.push(Transition {
            state: f32_array::<STATE_LEN>(state, "a state")?,
            action,
            reward: reward as f32,
            cr: cr as f32,
            next_state: f32_array::<STATE_LEN>(next_state, "a state")?,
        });
        Ok(())
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn capacity(&self) -> usize {
        self.inner.capacity()
    }

    /// Removes every transition.
    fn clear(&mut self) {
        self.inner.clear();
    }

    /// `batch` transitions drawn uniformly with replacement (one `random_range(0..len)` each,
    /// as in Rust), as arrays `(states [B, 11] f32, actions [B] i64, rewards [B] f32,
    /// crs [B] f32, next_states [B, 11] f32)`. Empty arrays if the buffer is empty.
    fn sample<'py>(&self, py: Python<'py>, batch: usize, rng: &mut PyRng) -> PyResult<Batch<'py>> {
        let items = self.inner.sample_refs(batch, &mut rng.inner);
        let n = items.len();
        let mut states = Vec::with_capacity(n * STATE_LEN);
        let mut next = Vec::with_capacity(n * STATE_LEN);
        let mut actions = Vec::with_capacity(n);
        let mut rewards = Vec::with_capacity(n);
        let mut crs = Vec::with_capacity(n);
        for t in items {
            states.extend_from_slice(&t.state);
            next.extend_from_slice(&t.next_state);
            actions.push(t.action as i64);
            rewards.push(t.reward);
            crs.push(t.cr);
        }
        Ok((
            array2(py, states, n, STATE_LEN)?,
            array1(py, actions),
            array1(py, rewards),
            array1(py, crs),
            array2(py, next, n, STATE_LEN)?,
        ))
    }
}

// ---------------------------------------------------------------------------------- history

/// One tick of history: the 8 LSTM features (v, ω, self x, y, θ, other x, y, θ) as float32.
#[pyclass(name = "HistoryRow", module = "arena_agent._native", frozen)]
pub struct PyHistoryRow {
    inner: HistoryRow,
}

#[pymethods]
impl PyHistoryRow {
    /// The row of `tick` from the measured twist and the two arena poses (headings wrapped).
    #[new]
    fn new(
        tick: u64,
        v_mps: f64,
        omega_radps: f64,
        me: &Bound<'_, PyAny>,
        other: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        Ok(PyHistoryRow {
            inner: HistoryRow::new(
                tick,
                v_mps,
                omega_radps,
                parse_pose(me)?,
                parse_pose(other)?,
            ),
        })
    }

    /// A row from its tick and 8 features as they are.
    #[staticmethod]
    fn from_features(tick: u64, features: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(PyHistoryRow {
            inner: HistoryRow {
                tick,
                features: f32_array::<FEATURE_LEN>(features, "a history row")?,
            },
        })
    }

    #[getter]
    fn tick(&self) -> u64 {
        self.inner.tick
    }

    /// The 8 features, float32.
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        array1(py, self.inner.features.to_vec())
    }

    /// The regression target (self x, y, other x, y).
    fn target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        array1(py, self.inner.target().to_vec())
    }
}

/// The last `len` rows of consecutive ticks (a gap empties it), fed to the LSTM online.
#[pyclass(name = "RollingHistory", module = "arena_agent._native")]
pub struct PyRollingHistory {
    inner: RollingHistory,
}

#[pymethods]
impl PyRollingHistory {
    #[new]
    #[pyo3(signature = (len=arena_core::WINDOW_LEN))]
    fn new(len: usize) -> Self {
        PyRollingHistory {
            inner: RollingHistory::new(len),
        }
    }

    /// Appends a row (a tick that does not follow the previous one empties the history first).
    fn push(&mut self, row: &PyHistoryRow) {
        self.inner.push(&row.inner);
    }

    /// Forgets everything.
    fn clear(&mut self) {
        self.inner.clear();
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Whether a full window is held.
    fn is_full(&self) -> bool {
        self.inner.is_full()
    }

    /// The window `[len, 8]` float32, oldest first, once full; else None.
    fn window<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray2<f32>>>> {
        match self.inner.flat() {
            Some(flat) => {
                let rows = flat.len() / FEATURE_LEN;
                Ok(Some(array2(py, flat, rows, FEATURE_LEN)?))
            }
            None => Ok(None),
        }
    }
}

/// Writes a history CSV row by row (the format `train-lstm` reads in both languages).
#[pyclass(name = "HistoryWriter", module = "arena_agent._native")]
pub struct PyHistoryWriter {
    inner: Option<HistoryWriter>,
    path: PathBuf,
}

impl PyHistoryWriter {
    fn writer(&mut self) -> PyResult<&mut HistoryWriter> {
        self.inner
            .as_mut()
            .ok_or_else(|| PyValueError::new_err("the history writer is finished"))
    }
}

#[pymethods]
impl PyHistoryWriter {
    /// Creates (truncates) `path` and writes the header.
    #[new]
    #[pyo3(signature = (path, flush_every_rows=arena_core::DEFAULT_FLUSH_EVERY_ROWS))]
    fn new(path: PathBuf, flush_every_rows: usize) -> PyResult<Self> {
        let inner = HistoryWriter::create_with(&path, flush_every_rows).map_err(dataset_error)?;
        Ok(PyHistoryWriter {
            inner: Some(inner),
            path,
        })
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Rows written so far.
    #[getter]
    fn rows_written(&self) -> u64 {
        self.inner.as_ref().map_or(0, |w| w.rows_written())
    }

    /// Appends a row (non-finite features and non-increasing ticks are refused).
    fn write_row(&mut self, row: &PyHistoryRow) -> PyResult<()> {
        self.writer()?.write_row(&row.inner).map_err(dataset_error)
    }

    /// Flushes buffered rows.
    fn flush(&mut self) -> PyResult<()> {
        self.writer()?.flush().map_err(dataset_error)
    }

    /// Flushes and closes; returns the number of rows written.
    fn finish(&mut self) -> PyResult<u64> {
        match self.inner.take() {
            Some(w) => w.finish().map_err(dataset_error),
            None => Err(PyValueError::new_err("the history writer is finished")),
        }
    }
}

/// A history file for Python: ticks, features, torn rows.
type History<'py> = (Bound<'py, PyArray1<u64>>, Bound<'py, PyArray2<f32>>, usize);

/// Windows for Python: inputs, targets, torn rows.
type Windows<'py> = (Bound<'py, PyArray3<f32>>, Bound<'py, PyArray2<f32>>, usize);

/// Reads a history CSV: `(ticks [N] u64, features [N, 8] f32, torn_rows)`.
#[pyfunction]
fn read_history<'py>(py: Python<'py>, path: PathBuf) -> PyResult<History<'py>> {
    let file = arena_core::read_history_report(&path).map_err(dataset_error)?;
    let n = file.rows.len();
    let ticks = file.rows.iter().map(|r| r.tick).collect();
    let features = file.rows.iter().flat_map(|r| r.features).collect();
    Ok((
        array1(py, ticks),
        array2(py, features, n, FEATURE_LEN)?,
        file.torn_rows,
    ))
}

/// Every `len`-tick window of the history files (in order, never across a tick gap) with the
/// next tick's positions as target: `(inputs [M, len, 8] f32, targets [M, 4] f32, torn_rows)`.
/// `inputs="action"`: each row's (v, ω) replaced by the next row's
/// (`arena_core::action_conditioned_windows`).
#[pyfunction]
#[pyo3(signature = (paths, len=arena_core::WINDOW_LEN, inputs="observed"))]
fn load_windows<'py>(
    py: Python<'py>,
    paths: Vec<PathBuf>,
    len: usize,
    inputs: &str,
) -> PyResult<Windows<'py>> {
    let kind: LstmInputs = inputs.parse().map_err(value_error)?;
    let (mut inputs, mut targets, mut torn, mut m) = (Vec::new(), Vec::new(), 0, 0);
    for path in &paths {
        let file = arena_core::read_history_report(path).map_err(dataset_error)?;
        torn += file.torn_rows;
        for w in arena_core::windows_for(&file.rows, len, kind) {
            for row in &w.input {
                inputs.extend_from_slice(row);
            }
            targets.extend_from_slice(&w.target);
            m += 1;
        }
    }
    Ok((
        array3(py, inputs, [m, len, FEATURE_LEN])?,
        array2(py, targets, m, TARGET_LEN)?,
        torn,
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("STATE_LEN", STATE_LEN)?;
    m.add("N_ACTIONS", arena_core::N_ACTIONS)?;
    m.add("ACTIONS_RADPS", arena_core::ACTIONS_RADPS.to_vec())?;
    m.add("LINEAR_MPS", arena_core::LINEAR_MPS)?;
    m.add("TURN_RADPS", arena_core::TURN_RADPS)?;
    m.add(
        "DEFAULT_KT_PERIOD_STEPS",
        arena_core::DEFAULT_KT_PERIOD_STEPS,
    )?;
    m.add("FEATURE_LEN", FEATURE_LEN)?;
    m.add("TARGET_LEN", TARGET_LEN)?;
    m.add("WINDOW_LEN", arena_core::WINDOW_LEN)?;
    m.add("HISTORY_HEADER", arena_core::HISTORY_HEADER)?;
    m.add("FRONTAL_HALF_ANGLE_DEG", arena_core::FRONTAL_HALF_ANGLE_DEG)?;
    m.add(
        "METRICS",
        Metric::ALL.iter().map(|m| m.as_str()).collect::<Vec<_>>(),
    )?;
    m.add(
        "CR_SOURCES",
        CrSource::ALL.iter().map(|m| m.as_str()).collect::<Vec<_>>(),
    )?;
    m.add("ANTICIPATION_CHOICES", CrSource::CLI_CHOICES.to_vec())?;
    m.add(
        "CR_CREDITS",
        CrCredit::ALL.iter().map(|m| m.as_str()).collect::<Vec<_>>(),
    )?;
    m.add(
        "LSTM_INPUTS",
        LstmInputs::ALL
            .iter()
            .map(|m| m.as_str())
            .collect::<Vec<_>>(),
    )?;
    m.add(
        "SEED_PURPOSES",
        SeedPurpose::ALL
            .iter()
            .map(|p| p.as_str())
            .collect::<Vec<_>>(),
    )?;
    m.add_class::<PyRng>()?;
    m.add_class::<PyStateConfig>()?;
    m.add_class::<PyIdentification>()?;
    m.add_class::<PySelfIdentifier>()?;
    m.add_class::<PyRewardConfig>()?;
    m.add_class::<PyAnticipationConfig>()?;
    m.add_class::<PyCrLedger>()?;
    m.add_class::<PyChoice>()?;
    m.add_class::<PyBoltzmannPolicy>()?;
    m.add_class::<PyOrcaDecision>()?;
    m.add_class::<PyOrcaPolicy>()?;
    m.add_class::<PyReplayBuffer>()?;
    m.add_class::<PyHistoryRow>()?;
    m.add_class::<PyRollingHistory>()?;
    m.add_class::<PyHistoryWriter>()?;
    m.add_function(wrap_pyfunction!(derive_seed, m)?)?;
    m.add_function(wrap_pyfunction!(wrap_angle_rad, m)?)?;
    m.add_function(wrap_pyfunction!(zone_minima, m)?)?;
    m.add_function(wrap_pyfunction!(frontal_min_m, m)?)?;
    m.add_function(wrap_pyfunction!(build_state, m)?)?;
    m.add_function(wrap_pyfunction!(nearest_other, m)?)?;
    m.add_function(wrap_pyfunction!(expected_scan, m)?)?;
    m.add_function(wrap_pyfunction!(metric_distance, m)?)?;
    m.add_function(wrap_pyfunction!(k_t, m)?)?;
    m.add_function(wrap_pyfunction!(boltzmann_probabilities, m)?)?;
    m.add_function(wrap_pyfunction!(sample_action, m)?)?;
    m.add_function(wrap_pyfunction!(action_angular_radps, m)?)?;
    m.add_function(wrap_pyfunction!(read_history, m)?)?;
    m.add_function(wrap_pyfunction!(load_windows, m)?)?;
    m.add_function(wrap_pyfunction!(condition_on_action, m)?)?;
    Ok(())
}
