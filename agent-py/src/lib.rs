//! `arena_agent._native`: the Rust half of the Python agent.
//!
//! Thin `Py…` wrappers, nothing else: every computation is the `arena-protocol`, `arena-core` or
//! `arena-records` code the Rust agent runs, so that a Python agent and a Rust agent in the same
//! arena follow exactly the same rules and write the same records. The Python package
//! (`arena_agent`) re-exports these names; their documentation for Python users is
//! `python/arena_agent/_native.pyi`.
//!
//! Conventions: poses cross the boundary as `(x_m, y_m, heading_rad)` tuples or `[N, 3]` float64
//! arrays; scans and state vectors as float32 NumPy arrays (made from Rust vectors without a
//! Python loop); errors of the Rust code become `ValueError` (`OSError` for file errors) with the
//! Rust message.

mod batch;
mod conv;
mod core;
mod protocol;
mod records;

use pyo3::prelude::*;

/// The native module; see `_native.pyi`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    protocol::register(m)?;
    batch::register(m)?;
    core::register(m)?;
    records::register(m)?;
    Ok(())
}
