//! Reading and writing safetensors model files (f32 tensors under PyTorch's names).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;

use crate::error::{NnError, Result};

/// One tensor of a model: its name in the file (PyTorch's), its shape and its values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedTensor {
    /// The name, e.g. `lstm.weight_ih_l0`.
    pub name: String,
    /// The dimensions, outermost first.
    pub shape: Vec<usize>,
    /// The values, row-major (`shape.iter().product()` of them).
    pub values: Vec<f32>,
}

impl NamedTensor {
    /// A tensor; `values` must hold `shape.iter().product()` elements.
    pub fn new(name: impl Into<String>, shape: &[usize], values: Vec<f32>) -> Self {
        debug_assert_eq!(shape.iter().product::<usize>(), values.len());
        Self {
            name: name.into(),
            shape: shape.to_vec(),
            values,
        }
    }
}

/// The tensors of one safetensors file, by name, as f32.
pub(crate) struct TensorFile {
    path: PathBuf,
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    /// The file's `__metadata__` (string to string; empty if it has none).
    pub(crate) metadata: HashMap<String, String>,
}

impl TensorFile {
    /// Reads and parses a whole file; every float tensor (f16, bf16, f32, f64) is converted to
    /// f32, tensors of other types are kept as unusable (`get` refuses them).
    pub(crate) fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| NnError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let bad = |message: String| NnError::BadModelFile {
            path: path.to_path_buf(),
            message,
        };
        let file = SafeTensors::deserialize(&bytes)
            .map_err(|e| bad(format!("not a readable safetensors file: {e}")))?;
        let (_, header) = SafeTensors::read_metadata(&bytes)
            .map_err(|e| bad(format!("not a readable safetensors file: {e}")))?;
        let metadata = header.metadata().clone().unwrap_or_default();
        let mut tensors = HashMap::new();
        for (name, view) in file.tensors() {
            let values = to_f32(&view).ok_or_else(|| {
                bad(format!(
                    "tensor `{name}` has dtype {:?}, expected a float",
                    view.dtype()
                ))
            });
            match values {
                Ok(v) => {
                    tensors.insert(name, (view.shape().to_vec(), v));
                }
                // Non-float tensors are only an error if a model asks for them.
                Err(_) => {
                    tensors.insert(name, (view.shape().to_vec(), Vec::new()));
                }
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            tensors,
            metadata,
        })
    }

    fn bad(&self, message: String) -> NnError {
        NnError::BadModelFile {
            path: self.path.clone(),
            message,
        }
    }

    /// The values of tensor `name`, which must be a float tensor of shape `shape`.
    pub(crate) fn get(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let (dims, values) = self
            .tensors
            .get(name)
            .ok_or_else(|| self.bad(format!("no tensor named `{name}`")))?;
        if dims != shape {
            return Err(self.bad(format!(
                "tensor `{name}` has shape {dims:?}, expected {shape:?}"
            )));
        }
        if values.len() != shape.iter().product::<usize>() {
            return Err(self.bad(format!("tensor `{name}` is not a float tensor")));
        }
        Ok(values.clone())
    }

    /// The shape of tensor `name`.
    pub(crate) fn dims(&self, name: &str) -> Result<Vec<usize>> {
        self.tensors
            .get(name)
            .map(|(d, _)| d.clone())
            .ok_or_else(|| self.bad(format!("no tensor named `{name}`")))
    }
}

/// The little-endian values of a float tensor as f32; None for other types.
fn to_f32(view: &TensorView<'_>) -> Option<Vec<f32>> {
    let data = view.data();
    let v = match view.dtype() {
        Dtype::F32 => data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect(),
        Dtype::F64 => data
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32)
            .collect(),
        Dtype::F16 => data
            .chunks_exact(2)
            .map(|b| half::f16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect(),
        Dtype::BF16 => data
            .chunks_exact(2)
            .map(|b| half::bf16::from_le_bytes([b[0], b[1]]).to_f32())
            .collect(),
        _ => return None,
    };
    Some(v)
}

/// Writes `tensors` (f32) to `path` with `{"format": kind}` plus `extra` as metadata.
pub(crate) fn write(
    path: &Path,
    tensors: &[NamedTensor],
    kind: &str,
    extra: &BTreeMap<String, String>,
) -> Result<()> {
    let bad = |message: String| NnError::BadModelFile {
        path: path.to_path_buf(),
        message,
    };
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|t| t.values.iter().flat_map(|v| v.to_le_bytes()).collect())
        .collect();
    let views = tensors
        .iter()
        .zip(&bytes)
        .map(|(t, b)| {
            TensorView::new(Dtype::F32, t.shape.clone(), b)
                .map(|v| (t.name.clone(), v))
                .map_err(|e| bad(format!("tensor `{}`: {e}", t.name)))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut metadata: HashMap<String, String> = extra.clone().into_iter().collect();
    metadata.insert("format".to_string(), kind.to_string());
    let bytes = safetensors::serialize(views, Some(metadata))
        .map_err(|e| bad(format!("cannot serialise: {e}")))?;
    let bytes = sorted_header(bytes).map_err(|e| bad(format!("cannot serialise: {e}")))?;
    std::fs::write(path, bytes).map_err(|source| NnError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The same file with its JSON header's keys in sorted order (`__metadata__`'s entries
/// included): `safetensors::serialize` takes the metadata as a `HashMap`, whose order changes
/// from process to process, so two trainings of the same seed wrote different bytes. The header
/// stays padded with spaces to a multiple of 8 bytes, as the format asks; the tensors' bytes and
/// offsets do not move.
fn sorted_header(bytes: Vec<u8>) -> std::result::Result<Vec<u8>, String> {
    let len_bytes: [u8; 8] = bytes
        .get(..8)
        .and_then(|b| b.try_into().ok())
        .ok_or("no header length")?;
    let len = usize::try_from(u64::from_le_bytes(len_bytes)).map_err(|e| e.to_string())?;
    let header = bytes.get(8..8 + len).ok_or("header beyond the file")?;
    let value: serde_json::Value = serde_json::from_slice(header).map_err(|e| e.to_string())?;
    let mut text = serde_json::to_string(&sorted(value)).map_err(|e| e.to_string())?;
    while text.len() % 8 != 0 {
        text.push(' ');
    }
    let mut out = Vec::with_capacity(8 + text.len() + bytes.len() - 8 - len);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(&bytes[8 + len..]);
    Ok(out)
}

/// `value` with every object's keys in sorted order, whatever serde_json's map features.
fn sorted(value: serde_json::Value) -> serde_json::Value {
    match value {
        serde_json::Value::Object(map) => {
            let mut entries: Vec<(String, serde_json::Value)> = map.into_iter().collect();
            entries.sort_by(|a, b| a.0.cmp(&b.0));
            serde_json::Value::Object(entries.into_iter().map(|(k, v)| (k, sorted(v))).collect())
        }
        serde_json::Value::Array(items) => {
            serde_json::Value::Array(items.into_iter().map(sorted).collect())
        }
        other => other,
    }
}
