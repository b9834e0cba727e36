//! Conversions at the Python boundary: arrays and sequences in, arrays out.

use arena_core::Pose2;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A float32 vector from a float32 NumPy array (one memcpy) or any sequence of numbers.
pub fn f32_vec(obj: &Bound<'_, PyAny>) -> PyResult<Vec<f32>> {
    if let Ok(array) = obj.extract::<PyReadonlyArray1<'_, f32>>() {
        if let Ok(slice) = array.as_slice() {
            return Ok(slice.to_vec());
        }
        return Ok(array.as_array().iter().copied().collect());
    }
    obj.extract::<Vec<f32>>()
}

/// Exactly `N` float32 values.
pub fn f32_array<const N: usize>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f32; N]> {
    let v = f32_vec(obj)?;
    let len = v.len();
    v.try_into()
        .map_err(|_| PyValueError::new_err(format!("{what} needs {N} values, got {len}")))
}

/// A pose from `(x_m, y_m, heading_rad)`.
pub fn parse_pose(obj: &Bound<'_, PyAny>) -> PyResult<Pose2> {
    let (x, y, h) = obj.extract::<(f64, f64, f64)>()?;
    Ok(Pose2::new(x, y, h))
}

/// Poses from an `[N, 3]` float64 array or a sequence of `(x, y, heading)` triples.
pub fn parse_poses(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Pose2>> {
    if let Ok(array) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        let a = array.as_array();
        if a.ncols() != 3 {
            return Err(PyValueError::new_err(format!(
                "a pose array must be [N, 3] (x, y, heading), got {:?}",
                a.shape()
            )));
        }
        return Ok(a
            .rows()
            .into_iter()
            .map(|r| Pose2::new(r[0], r[1], r[2]))
            .collect());
    }
    let triples = obj.extract::<Vec<(f64, f64, f64)>>()?;
    Ok(triples
        .into_iter()
        .map(|(x, y, h)| Pose2::new(x, y, h))
        .collect())
}

/// `(x_m, y_m, heading_rad)`.
pub fn pose_tuple(p: Pose2) -> (f64, f64, f64) {
    (p.x_m, p.y_m, p.heading_rad)
}

/// A 1-D NumPy array owning `v`.
pub fn array1<T: numpy::Element>(py: Python<'_>, v: Vec<T>) -> Bound<'_, PyArray1<T>> {
    PyArray1::from_vec(py, v)
}

/// A 2-D `[rows, cols]` NumPy array owning the row-major `flat`.
pub fn array2<T: numpy::Element>(
    py: Python<'_>,
    flat: Vec<T>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'_, PyArray2<T>>> {
    let a = Array2::from_shape_vec((rows, cols), flat)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

/// A 3-D `[a, b, c]` NumPy array owning the row-major `flat`.
pub fn array3<T: numpy::Element>(
    py: Python<'_>,
    flat: Vec<T>,
    dims: [usize; 3],
) -> PyResult<Bound<'_, numpy::PyArray3<T>>> {
    let a = numpy::ndarray::Array3::from_shape_vec((dims[0], dims[1], dims[2]), flat)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py))
}

/// A `ValueError` carrying the Display of `e`.
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}
