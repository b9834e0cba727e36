//! `Batch`: the batched in-process mode (arena-step's `Batch`) for Python — N arenas of R
//! robots stepped in one call, the GIL released, arenas spread over threads, NumPy arrays out.
//! `arena_agent.batch.BatchRobotEnv` is the Gymnasium vector environment over it.

use arena_core::{action_angular_radps_with, PoseOrder, StateConfig, STATE_LEN};
use arena_sim::{Command, SimConfig};
use arena_step::{Batch, BatchConfig};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::conv::{array1, array2, value_error};

/// With `threads=0`, the fewest arenas a thread is given.
const MIN_ARENAS_PER_THREAD: usize = 64;

/// States `[N·R, 11]` float32, rewards `[N·R]` float64, truncations `[N·R]` bool.
type StepArrays<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
);

/// N arenas of R robots, each as `arena serve --seed S` serves it (see `_native.pyi`).
#[pyclass(name = "Batch", module = "arena_agent._native")]
pub struct PyBatch {
    inner: Batch,
}

impl PyBatch {
    fn rows(&self) -> usize {
        self.inner.n_arenas() * self.inner.robots()
    }

    fn arrays<'py>(&self, py: Python<'py>) -> PyResult<StepArrays<'py>> {
        Ok((
            array2(py, self.inner.states().to_vec(), self.rows(), STATE_LEN)?,
            array1(py, self.inner.rewards().to_vec()),
            array1(py, self.inner.truncated().to_vec()),
        ))
    }

    fn step_with<'py>(
        &mut self,
        py: Python<'py>,
        commands: Vec<Command>,
    ) -> PyResult<StepArrays<'py>> {
        let batch = &mut self.inner;
        py.detach(|| batch.step(&commands)).map_err(value_error)?;
        self.arrays(py)
    }
}

#[pymethods]
impl PyBatch {
    /// `seeds`: one arena per seed. `sim_json`: the world's `[sim]` as JSON (None: the
    /// defaults of `arena serve`; its seed is replaced by each arena's). `threads` 0: one per
    /// available core, each given at least 64 arenas (fewer
    /// arenas: one thread).
    #[new]
    #[pyo3(signature = (seeds, *, episode_ticks=0, threads=0, sim_json=None,
                        pose_order="self_first"))]
    fn new(
        py: Python<'_>,
        seeds: Vec<u64>,
        episode_ticks: u64,
        threads: usize,
        sim_json: Option<&str>,
        pose_order: &str,
    ) -> PyResult<Self> {
        let sim: SimConfig = match sim_json {
            Some(json) => serde_json::from_str(json).map_err(value_error)?,
            None => SimConfig::default(),
        };
        if episode_ticks == 1 {
            return Err(PyValueError::new_err(
                "episode_ticks must be 0 (one continuing episode) or at least 2",
            ));
        }
        let mut config = BatchConfig::new(sim, episode_ticks);
        config.state = StateConfig {
            order: pose_order.parse::<PoseOrder>().map_err(value_error)?,
            ..config.state
        };
        let threads = if threads == 0 {
            // Each step hands the workers their parts and waits for them: on a loaded machine
            // a woken worker waits to be scheduled, so a thread pays only with enough arenas
            // (docs/benchmarks.md, "Batched in-process mode").
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            cores.min(seeds.len() / MIN_ARENAS_PER_THREAD).max(1)
        } else {
            threads
        };
        let inner = py
            .detach(|| Batch::new(config, &seeds, threads))
            .map_err(value_error)?;
        Ok(PyBatch { inner })
    }

    /// Number of arenas.
    #[getter]
    fn n_arenas(&self) -> usize {
        self.inner.n_arenas()
    }

    /// Robots per arena.
    #[getter]
    fn robots(&self) -> usize {
        self.inner.robots()
    }

    /// Starts every arena again from `seeds` (one per arena); returns the states of tick 0.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let batch = &mut self.inner;
        py.detach(|| batch.reset(&seeds)).map_err(value_error)?;
        array2(py, self.inner.states().to_vec(), self.rows(), STATE_LEN)
    }

    /// One tick of every arena with the discrete actions (`[N·R]` ints: angular speed
    /// `[-turn, 0, +turn][a]` at `linear_mps`); returns `(states, rewards, truncated)`.
    #[pyo3(signature = (actions, *, linear_mps, turn_radps))]
    fn step_actions<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        linear_mps: f64,
        turn_radps: f64,
    ) -> PyResult<StepArrays<'py>> {
        let commands = actions
            .as_array()
            .iter()
            .map(|&a| {
                usize::try_from(a)
                    .ok()
                    .and_then(|a| action_angular_radps_with(a, turn_radps))
                    .map(|angular_radps| Command {
                        linear_mps,
                        angular_radps,
                    })
                    .ok_or_else(|| PyValueError::new_err(format!("action {a} out of range 0..3")))
            })
            .collect::<PyResult<Vec<_>>>()?;
        self.step_with(py, commands)
    }

    /// One tick of every arena with raw commands (`[N·R, 2]` float64: linear m/s, angular
    /// rad/s); returns `(states, rewards, truncated)`.
    fn step_commands<'py>(
        &mut self,
        py: Python<'py>,
        commands: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<StepArrays<'py>> {
        let a = commands.as_array();
        if a.ncols() != 2 {
            return Err(PyValueError::new_err(format!(
                "commands must be [N·R, 2], got {:?}",
                a.shape()
            )));
        }
        let commands = a
            .rows()
            .into_iter()
            .map(|r| Command {
                linear_mps: r[0],
                angular_radps: r[1],
            })
            .collect();
        self.step_with(py, commands)
    }

    /// The current states `[N·R, 11]` float32.
    fn states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        array2(py, self.inner.states().to_vec(), self.rows(), STATE_LEN)
    }

    /// Ground-truth poses `[N·R, 3]` (x_m, y_m, heading_rad), arena frame.
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let flat: Vec<f64> = self
            .inner
            .arenas()
            .flat_map(|a| {
                (0..self.inner.robots()).flat_map(move |r| {
                    let p = a.world().truth(r).pose;
                    [p.x_m, p.y_m, p.heading_rad]
                })
            })
            .collect();
        array2(py, flat, self.rows(), 3)
    }

    /// The current observations' scans `[N·R, rays]` float32.
    fn scans<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let rays = self.inner.config().sim.lidar_rays;
        let flat: Vec<f32> = self
            .inner
            .arenas()
            .flat_map(|a| {
                (0..self.inner.robots())
                    .flat_map(move |r| a.observation(r).scan.ranges.iter().copied())
            })
            .collect();
        array2(py, flat, self.rows(), rays)
    }

    /// Each arena's `(tick, episode)`.
    fn ticks(&self) -> Vec<(u64, u32)> {
        self.inner
            .arenas()
            .map(|a| (a.world().tick(), a.episode().0))
            .collect()
    }
}

/// Registers `Batch`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBatch>()
}
