//! Reading and writing safetensors model files.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};

use crate::error::{NnError, Result};

/// The tensors of one safetensors file, by name.
pub(crate) struct TensorFile {
    path: PathBuf,
    tensors: HashMap<String, Tensor>,
}

impl TensorFile {
    /// Reads and parses a whole file.
    pub(crate) fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| NnError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let tensors = candle_core::safetensors::load_buffer(&bytes, &Device::Cpu).map_err(|e| {
            NnError::BadModelFile {
                path: path.to_path_buf(),
                message: format!("not a readable safetensors file: {e}"),
            }
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            tensors,
        })
    }

    fn bad(&self, message: String) -> NnError {
        NnError::BadModelFile {
            path: self.path.clone(),
            message,
        }
    }

    /// The tensor `name` as f32 (converted from any float type), which must have `shape`.
    pub(crate) fn get(&self, name: &str, shape: &[usize]) -> Result<Tensor> {
        let t = self
            .tensors
            .get(name)
            .ok_or_else(|| self.bad(format!("no tensor named `{name}`")))?;
        if t.dims() != shape {
            return Err(self.bad(format!(
                "tensor `{name}` has shape {:?}, expected {shape:?}",
                t.dims()
            )));
        }
        if !t.dtype().is_float() {
            return Err(self.bad(format!(
                "tensor `{name}` has dtype {:?}, expected a float",
                t.dtype()
            )));
        }
        Ok(t.to_dtype(DType::F32)?.contiguous()?)
    }

    /// The shape of tensor `name`.
    pub(crate) fn dims(&self, name: &str) -> Result<Vec<usize>> {
        self.tensors
            .get(name)
            .map(|t| t.dims().to_vec())
            .ok_or_else(|| self.bad(format!("no tensor named `{name}`")))
    }
}

/// Writes `tensors` to `path` with `{"format": kind}` as metadata.
pub(crate) fn write(path: &Path, tensors: Vec<(String, Tensor)>, kind: &str) -> Result<()> {
    let metadata = HashMap::from([("format".to_string(), kind.to_string())]);
    let bytes =
        safetensors::serialize(tensors, Some(metadata)).map_err(|e| NnError::BadModelFile {
            path: path.to_path_buf(),
            message: format!("cannot serialise: {e}"),
        })?;
    std::fs::write(path, bytes).map_err(|source| NnError::Io {
        path: path.to_path_buf(),
        source,
    })
}
