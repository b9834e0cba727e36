//! `arena-protocol` for Python: observations, commands, telemetry, keys.

use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys::{self, ControlOp};
use arena_protocol::msg::{
    Header, LaserScan, Observation, Odometry, PoseArray, Time, Twist, TwistStamped,
};
use arena_protocol::telemetry::Telemetry;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::conv::{array1, array2, value_error};

/// A decoded `arena_msgs/msg/Observation` (the Rust value; fields are read on demand).
#[pyclass(name = "Observation", module = "arena_agent._native", frozen)]
pub struct PyObservation {
    pub(crate) inner: Observation,
}

#[pymethods]
impl PyObservation {
    /// Decodes CDR bytes (encapsulation header included); `ValueError` if they are not a valid
    /// observation.
    #[staticmethod]
    fn decode(data: &[u8]) -> PyResult<PyObservation> {
        Observation::decode(data)
            .map(|inner| PyObservation { inner })
            .map_err(value_error)
    }

    /// From the JSON of the message (ROS field names, as `to_json` writes it).
    #[staticmethod]
    fn from_json(json: &str) -> PyResult<PyObservation> {
        serde_json::from_str(json)
            .map(|inner| PyObservation { inner })
            .map_err(value_error)
    }

    /// CDR bytes of this observation (the server's encoder).
    fn encode<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.encode())
    }

    /// The whole message as JSON with ROS field names.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(value_error)
    }

    /// Tick number n.
    #[getter]
    fn tick(&self) -> u64 {
        self.inner.tick
    }

    /// The episode this observation belongs to (0 from the run's start, one more at each new
    /// episode).
    #[getter]
    fn episode(&self) -> u32 {
        self.inner.episode
    }

    /// Whether this is the final observation of an episode cut by its time limit (its answer
    /// is not applied; the next tick starts the next episode).
    #[getter]
    fn truncated(&self) -> bool {
        self.inner.truncated
    }

    /// Header stamp as `(sec, nanosec)`.
    #[getter]
    fn stamp(&self) -> (i32, u32) {
        (self.inner.header.stamp.sec, self.inner.header.stamp.nanosec)
    }

    /// Header frame id (`robot_<k>`).
    #[getter]
    fn frame_id(&self) -> &str {
        &self.inner.header.frame_id
    }

    /// Lidar ranges in metres, float32, ray i at i° counter-clockwise from the heading.
    #[getter]
    fn ranges<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        array1(py, self.inner.scan.ranges.clone())
    }

    /// Lidar `(range_min, range_max)` in metres.
    #[getter]
    fn range_limits(&self) -> (f32, f32) {
        (self.inner.scan.range_min, self.inner.scan.range_max)
    }

    /// Odometry pose `(x_m, y_m, heading_rad)` in the robot's own odom frame.
    #[getter]
    fn odom_pose(&self) -> (f64, f64, f64) {
        let p = &self.inner.odom.pose.pose;
        (p.position.x, p.position.y, p.orientation.yaw_rad())
    }

    /// Measured twist `(linear_mps, angular_radps)`.
    #[getter]
    fn odom_twist(&self) -> (f64, f64) {
        let t = &self.inner.odom.twist.twist;
        (t.linear.x, t.angular.z)
    }

    /// The anonymous pose list as an `[N, 3]` float64 array of `(x_m, y_m, heading_rad)` in
    /// the arena frame, in received order.
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let poses = &self.inner.poses.poses;
        let flat: Vec<f64> = poses
            .iter()
            .flat_map(|p| [p.position.x, p.position.y, p.orientation.yaw_rad()])
            .collect();
        array2(py, flat, poses.len(), 3)
    }

    /// Pickling (and `copy.deepcopy`): `(Observation.decode, (CDR bytes,))`, so an observation
    /// in an environment's `info` crosses process boundaries (`AsyncVectorEnv`) as its wire bytes.
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let py = slf.py();
        let decode = slf.get_type().getattr("decode")?;
        Ok((decode, (PyBytes::new(py, &slf.get().inner.encode()),)))
    }

    /// Equal when their messages are equal, field for field.
    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!(
            "Observation(tick={}, frame_id={:?}, rays={}, poses={})",
            self.inner.tick,
            self.inner.header.frame_id,
            self.inner.scan.ranges.len(),
            self.inner.poses.poses.len()
        )
    }
}

/// The `cmd_vel` answering an observation: a `TwistStamped` whose stamp echoes it.
#[pyfunction]
#[pyo3(signature = (stamp, frame_id, linear_mps, angular_radps))]
fn encode_cmd_vel<'py>(
    py: Python<'py>,
    stamp: (i32, u32),
    frame_id: &str,
    linear_mps: f64,
    angular_radps: f64,
) -> Bound<'py, PyBytes> {
    let cmd = TwistStamped {
        header: Header {
            stamp: Time::new(stamp.0, stamp.1),
            frame_id: frame_id.to_string(),
        },
        twist: Twist::planar(linear_mps, angular_radps),
    };
    PyBytes::new(py, &cmd.encode())
}

fn json_of<T: CdrMessage + serde::Serialize>(data: &[u8]) -> PyResult<String> {
    let value = T::decode(data).map_err(value_error)?;
    serde_json::to_string(&value).map_err(value_error)
}

fn cdr_of<T: CdrMessage + serde::de::DeserializeOwned>(json: &str) -> PyResult<Vec<u8>> {
    let value: T = serde_json::from_str(json).map_err(value_error)?;
    Ok(value.encode())
}

const TYPES: &str = "geometry_msgs/msg/TwistStamped, geometry_msgs/msg/PoseArray, \
sensor_msgs/msg/LaserScan, nav_msgs/msg/Odometry, arena_msgs/msg/Observation";

/// Decodes CDR bytes of the ROS type `type_name` into its JSON (ROS field names).
#[pyfunction]
fn decode_to_json(type_name: &str, data: &[u8]) -> PyResult<String> {
    match type_name {
        TwistStamped::TYPE_NAME => json_of::<TwistStamped>(data),
        PoseArray::TYPE_NAME => json_of::<PoseArray>(data),
        LaserScan::TYPE_NAME => json_of::<LaserScan>(data),
        Odometry::TYPE_NAME => json_of::<Odometry>(data),
        Observation::TYPE_NAME => json_of::<Observation>(data),
        other => Err(PyValueError::new_err(format!(
            "unknown type {other:?}: expected one of {TYPES}"
        ))),
    }
}

/// Encodes the JSON of a message of ROS type `type_name` (ROS field names) into CDR bytes.
#[pyfunction]
fn encode_from_json<'py>(
    py: Python<'py>,
    type_name: &str,
    json: &str,
) -> PyResult<Bound<'py, PyBytes>> {
    let bytes = match type_name {
        TwistStamped::TYPE_NAME => cdr_of::<TwistStamped>(json)?,
        PoseArray::TYPE_NAME => cdr_of::<PoseArray>(json)?,
        LaserScan::TYPE_NAME => cdr_of::<LaserScan>(json)?,
        Odometry::TYPE_NAME => cdr_of::<Odometry>(json)?,
        Observation::TYPE_NAME => cdr_of::<Observation>(json)?,
        other => {
            return Err(PyValueError::new_err(format!(
                "unknown type {other:?}: expected one of {TYPES}"
            )))
        }
    };
    Ok(PyBytes::new(py, &bytes))
}

/// Telemetry JSON bytes, exactly as the Rust agent writes them (absent fields are left out).
#[pyfunction]
#[pyo3(signature = (tick, *, reward=None, cr=None, action=None, q_values=None, k_t=None,
                    loss=None, self_index=None, prediction=None))]
#[allow(clippy::too_many_arguments)]
fn encode_telemetry<'py>(
    py: Python<'py>,
    tick: u64,
    reward: Option<f64>,
    cr: Option<f64>,
    action: Option<usize>,
    q_values: Option<Vec<f64>>,
    k_t: Option<f64>,
    loss: Option<f64>,
    self_index: Option<usize>,
    prediction: Option<[f64; 4]>,
) -> Bound<'py, PyBytes> {
    let t = Telemetry {
        tick,
        reward,
        cr,
        action,
        q_values: q_values.unwrap_or_default(),
        k_t,
        loss,
        self_index,
        prediction,
    };
    PyBytes::new(py, &t.encode())
}

/// Validates telemetry bytes (size, schema, finite numbers) and returns their JSON text.
#[pyfunction]
fn decode_telemetry(data: &[u8]) -> PyResult<String> {
    let t = Telemetry::decode(data).map_err(value_error)?;
    Ok(String::from_utf8_lossy(&t.encode()).into_owned())
}

/// Raises `ValueError` if `prefix` cannot start Arena keys.
#[pyfunction]
fn validate_prefix(prefix: &str) -> PyResult<()> {
    keys::validate_prefix(prefix).map_err(value_error)
}

/// `<prefix>/robot_<k>/obs`.
#[pyfunction]
fn key_obs(prefix: &str, k: usize) -> String {
    keys::obs(prefix, k)
}

/// `<prefix>/robot_<k>/cmd_vel`.
#[pyfunction]
fn key_cmd_vel(prefix: &str, k: usize) -> String {
    keys::cmd_vel(prefix, k)
}

/// `<prefix>/robot_<k>/telemetry`.
#[pyfunction]
fn key_telemetry(prefix: &str, k: usize) -> String {
    keys::telemetry(prefix, k)
}

/// `<prefix>/robot_<k>/agent` (liveliness).
#[pyfunction]
fn key_agent_token(prefix: &str, k: usize) -> String {
    keys::agent_token(prefix, k)
}

/// `<prefix>/server` (liveliness).
#[pyfunction]
fn key_server_token(prefix: &str) -> String {
    keys::server_token(prefix)
}

/// `<prefix>/status`.
#[pyfunction]
fn key_status(prefix: &str) -> String {
    keys::status(prefix)
}

/// `<prefix>/truth`.
#[pyfunction]
fn key_truth(prefix: &str) -> String {
    keys::truth(prefix)
}

/// `<prefix>/control/<op>`, op in info, reset, pause, resume, stop.
#[pyfunction]
fn key_control(prefix: &str, op: &str) -> PyResult<String> {
    let op: ControlOp = op.parse().map_err(value_error)?;
    Ok(keys::control(prefix, op))
}

/// The robot index of a key `<prefix>/robot_<k>/…`, or None.
#[pyfunction]
fn robot_of(prefix: &str, key: &str) -> Option<usize> {
    keys::robot_of(prefix, key)
}

/// The state of a `<prefix>/status` payload (`arena_protocol::control::RunState::of_status`:
/// only its `state` field read), or None if it is not a status.
#[pyfunction]
fn status_state(payload: &[u8]) -> Option<&'static str> {
    arena_protocol::control::RunState::of_status(payload).map(|s| s.as_str())
}

/// Whether a status state (as `status_state` gives it) says the run has ended.
#[pyfunction]
fn state_is_over(state: &str) -> bool {
    serde_json::from_value::<arena_protocol::control::RunState>(serde_json::Value::from(state))
        .is_ok_and(|s| s.is_over())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PROTOCOL_VERSION", arena_protocol::PROTOCOL_VERSION)?;
    m.add("DEFAULT_PREFIX", keys::DEFAULT_PREFIX)?;
    m.add("OBSERVATION_MSG", arena_protocol::OBSERVATION_MSG)?;
    m.add(
        "MAX_TELEMETRY_BYTES",
        arena_protocol::telemetry::MAX_TELEMETRY_BYTES,
    )?;
    m.add_class::<PyObservation>()?;
    m.add_function(wrap_pyfunction!(encode_cmd_vel, m)?)?;
    m.add_function(wrap_pyfunction!(decode_to_json, m)?)?;
    m.add_function(wrap_pyfunction!(encode_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(encode_telemetry, m)?)?;
    m.add_function(wrap_pyfunction!(decode_telemetry, m)?)?;
    m.add_function(wrap_pyfunction!(validate_prefix, m)?)?;
    m.add_function(wrap_pyfunction!(key_obs, m)?)?;
    m.add_function(wrap_pyfunction!(key_cmd_vel, m)?)?;
    m.add_function(wrap_pyfunction!(key_telemetry, m)?)?;
    m.add_function(wrap_pyfunction!(key_agent_token, m)?)?;
    m.add_function(wrap_pyfunction!(key_server_token, m)?)?;
    m.add_function(wrap_pyfunction!(key_status, m)?)?;
    m.add_function(wrap_pyfunction!(key_truth, m)?)?;
    m.add_function(wrap_pyfunction!(key_control, m)?)?;
    m.add_function(wrap_pyfunction!(robot_of, m)?)?;
    m.add_function(wrap_pyfunction!(status_state, m)?)?;
    m.add_function(wrap_pyfunction!(state_is_over, m)?)?;
    Ok(())
}
