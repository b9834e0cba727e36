//! The LSTM position predictor: 2 layers × 50, input 20 × 8 standardised, linear head to
//! (x1, y1, x2, y2) at t + 1, with PyTorch's tensor names and layouts.

use std::collections::BTreeMap;
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{NnError, Result};
use crate::init::uniform;
use crate::io::{self, NamedTensor, TensorFile};
use crate::lstm_infer::InferNet;
use crate::lstm_kernels::{Shape, Workspace};
use crate::norm::{Normalization, N_FEATURES, N_OUTPUTS};
use crate::simd::Isa;

/// Time steps per input window.
pub const WINDOW: usize = 20;

/// One input window: [`WINDOW`] steps of the [`N_FEATURES`] features, oldest first.
pub type Window = [[f32; N_FEATURES]; WINDOW];

/// Architecture of an [`LstmPredictor`]; the defaults are the paper's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LstmConfig {
    /// Hidden width of every layer.
    pub hidden: usize,
    /// Number of stacked LSTM layers.
    pub layers: usize,
    /// Dropout probability on the outputs of every layer but the last, in training only
    /// (PyTorch's `nn.LSTM(dropout=…)`).
    pub dropout: f32,
    /// Seed of the weight initialisation.
    pub seed: u64,
}

impl Default for LstmConfig {
    fn default() -> Self {
        Self {
            hidden: 50,
            layers: 2,
            dropout: 0.3,
            seed: 0,
        }
    }
}

/// PyTorch's `nn.LSTM(8, hidden, num_layers, batch_first=True, dropout)` under the attribute
/// `lstm`, plus `nn.Linear(hidden, 4)` under `head` applied to the last step's hidden state, plus
/// the [`Normalization`] statistics.
///
/// File format (safetensors, f32): `lstm.weight_ih_l{k}` `[4H, in]`, `lstm.weight_hh_l{k}`
/// `[4H, H]`, `lstm.bias_ih_l{k}`, `lstm.bias_hh_l{k}` `[4H]` (gate order i, f, g, o),
/// `head.weight` `[4, H]`, `head.bias` `[4]`, `norm.input_mean`, `norm.input_std` `[8]`,
/// `norm.target_mean`, `norm.target_std` `[4]`. The network's output is the standardised target;
/// [`LstmPredictor::predict`] returns positions in metres.
///
/// The parameters live in one flat vector in the file's order. Training (see
/// [`crate::TrainConfig`]) runs a fused forward/backward pass written for this network
/// (`lstm_kernels.rs`: batch in SIMD lanes, gates packed, runtime choice of AVX-512, AVX2 or a
/// portable path, [`LstmPredictor::set_isa`]); [`LstmPredictor::predict`] a hand-written forward
/// pass of one window. Both match PyTorch within 1e-5 (tests/pytorch_parity.rs).
#[derive(Debug, Clone)]
pub struct LstmPredictor {
    pub(crate) config: LstmConfig,
    pub(crate) shape: Shape,
    /// Every parameter, in the file's order ([`Shape`]).
    pub(crate) params: Vec<f32>,
    pub(crate) norm: Normalization,
    pub(crate) fast: InferNet,
    pub(crate) isa: Isa,
    /// The training buffers of the last [`LstmPredictor::train_batch`] (kept between calls).
    pub(crate) work: Option<Workspace>,
    /// String metadata saved with the model besides `"format"` (e.g. `"inputs"`), read back by
    /// [`LstmPredictor::load`]; not interpreted here.
    pub(crate) metadata: BTreeMap<String, String>,
}

impl LstmPredictor {
    /// A freshly initialised predictor with identity [`Normalization`] (PyTorch's default init:
    /// every LSTM tensor U(−1/√H, 1/√H) in the order `weight_ih, weight_hh, bias_ih, bias_hh` per
    /// layer, then `head.weight`, `head.bias` U(−1/√H, 1/√H), drawn row-major from
    /// `ChaCha8Rng::seed_from_u64(config.seed)`).
    pub fn new(config: LstmConfig) -> Result<Self> {
        validate(&config)?;
        let shape = shape_of(&config);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let bound = 1.0 / (config.hidden as f32).sqrt();
        // Drawn tensor after tensor in file order: one draw per parameter, in order.
        let params = uniform(&mut rng, shape.len(), bound);
        Self::from_params(config, params, Normalization::default())
    }

    fn from_params(config: LstmConfig, params: Vec<f32>, norm: Normalization) -> Result<Self> {
        let shape = shape_of(&config);
        if params.len() != shape.len() {
            return Err(NnError::InvalidArgument(format!(
                "{} parameters for a network of {}",
                params.len(),
                shape.len()
            )));
        }
        let isa = Isa::detect();
        let fast = InferNet::new(&shape, &params, isa);
        Ok(Self {
            config,
            shape,
            params,
            norm,
            fast,
            isa,
            work: None,
            metadata: BTreeMap::new(),
        })
    }

    /// The architecture.
    pub fn config(&self) -> &LstmConfig {
        &self.config
    }

    /// The standardisation statistics.
    pub fn normalization(&self) -> &Normalization {
        &self.norm
    }

    /// Replaces the standardisation statistics (training fits them itself).
    pub fn set_normalization(&mut self, norm: Normalization) -> Result<()> {
        norm.validate().map_err(NnError::InvalidArgument)?;
        self.norm = norm;
        Ok(())
    }

    /// Sets the training-time dropout probability (not stored in the model file; `load` uses
    /// the default 0.3).
    pub fn set_dropout(&mut self, p: f32) -> Result<()> {
        if !(0.0..1.0).contains(&p) {
            return Err(NnError::InvalidArgument(format!(
                "dropout {p} not in [0, 1)"
            )));
        }
        self.config.dropout = p;
        Ok(())
    }

    /// The instruction-set path training and inference run on ([`Isa::detect`] by default).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Trains and predicts on `isa` from now on, or on the fastest available path below it if this CPU
    /// cannot run it; returns the path chosen. (For tests and benchmarks: every path gives the
    /// same results up to rounding.)
    pub fn set_isa(&mut self, isa: Isa) -> Isa {
        self.isa = isa.best_from();
        self.refresh_fast();
        self.isa
    }

    /// Predicts (x1, y1, x2, y2) at t + 1, in metres, from the raw (unstandardised) window ending
    /// at t. Eval mode: no dropout.
    pub fn predict(&self, window: &Window) -> [f32; N_OUTPUTS] {
        let mut xs = [0f32; WINDOW * N_FEATURES];
        for (dst, row) in xs.chunks_exact_mut(N_FEATURES).zip(window) {
            dst.copy_from_slice(&self.norm.standardize_input(row));
        }
        let mut z = [0f32; N_OUTPUTS];
        self.fast.forward(&xs, WINDOW, &mut z);
        self.norm.unstandardize_target(&z)
    }

    /// Refreshes the inference copy of the weights (after they changed).
    pub(crate) fn refresh_fast(&mut self) {
        self.fast = InferNet::new(&self.shape, &self.params, self.isa);
    }

    /// The tensors under PyTorch's names plus the `norm.*` statistics (see the type's docs).
    pub fn named_tensors(&self) -> Vec<NamedTensor> {
        let mut out = tensors_of(&self.shape, &self.params, "");
        let n = &self.norm;
        for (name, values) in [
            ("norm.input_mean", &n.input_mean[..]),
            ("norm.input_std", &n.input_std[..]),
            ("norm.target_mean", &n.target_mean[..]),
            ("norm.target_std", &n.target_std[..]),
        ] {
            out.push(NamedTensor::new(name, &[values.len()], values.to_vec()));
        }
        out
    }

    /// The string metadata of the model file besides `"format"` (what [`LstmPredictor::load`]
    /// read, or what [`LstmPredictor::set_metadata`] set), e.g. `"inputs"`.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// Sets a metadata entry written by [`LstmPredictor::save`] (`"format"` is reserved).
    pub fn set_metadata(&mut self, key: impl Into<String>, value: impl Into<String>) {
        self.metadata.insert(key.into(), value.into());
    }

    /// Writes the model and its statistics to a safetensors file, with `{"format":
    /// "arena-lstm"}` and [`LstmPredictor::metadata`] as its metadata.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        io::write(
            path.as_ref(),
            &self.named_tensors(),
            "arena-lstm",
            &self.metadata,
        )
    }

    /// Reads a model written by [`LstmPredictor::save`] or by PyTorch under the same names. The
    /// hidden width and the number of layers come from the file; dropout is the default 0.3.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let file = TensorFile::read(path)?;
        let bad = |message: String| NnError::BadModelFile {
            path: path.to_path_buf(),
            message,
        };
        let d = file.dims("lstm.weight_hh_l0")?;
        if d.len() != 2 || d[0] != 4 * d[1] || d[1] == 0 {
            return Err(bad(format!(
                "lstm.weight_hh_l0 has shape {d:?}, expected [4H, H]"
            )));
        }
        let h = d[1];
        let mut n_layers = 0;
        while file.dims(&format!("lstm.weight_ih_l{n_layers}")).is_ok() {
            n_layers += 1;
        }
        let config = LstmConfig {
            hidden: h,
            layers: n_layers,
            ..LstmConfig::default()
        };
        let shape = shape_of(&config);
        let mut params = Vec::with_capacity(shape.len());
        for t in tensors_of(&shape, &vec![0.0; shape.len()], "") {
            params.extend(file.get(&t.name, &t.shape)?);
        }
        let arr8 = |name: &str| -> Result<[f32; N_FEATURES]> {
            let v = file.get(name, &[N_FEATURES])?;
            Ok(std::array::from_fn(|j| v[j]))
        };
        let arr4 = |name: &str| -> Result<[f32; N_OUTPUTS]> {
            let v = file.get(name, &[N_OUTPUTS])?;
            Ok(std::array::from_fn(|j| v[j]))
        };
        let norm = Normalization {
            input_mean: arr8("norm.input_mean")?,
            input_std: arr8("norm.input_std")?,
            target_mean: arr4("norm.target_mean")?,
            target_std: arr4("norm.target_std")?,
        };
        norm.validate().map_err(bad)?;
        let mut model = Self::from_params(config, params, norm)?;
        model.metadata = file
            .metadata
            .into_iter()
            .filter(|(k, _)| k != "format")
            .collect();
        Ok(model)
    }
}

/// The kernels' [`Shape`] of a configuration.
fn shape_of(config: &LstmConfig) -> Shape {
    Shape {
        n_in: N_FEATURES,
        hidden: config.hidden,
        layers: config.layers,
        n_out: N_OUTPUTS,
    }
}

/// The network's tensors (no statistics) under PyTorch's names, `prefix` before each name.
pub(crate) fn tensors_of(shape: &Shape, params: &[f32], prefix: &str) -> Vec<NamedTensor> {
    let (h, g4) = (shape.hidden, 4 * shape.hidden);
    let mut out = Vec::with_capacity(4 * shape.layers + 2);
    for l in 0..shape.layers {
        let k = shape.layer_in(l);
        let [w_ih, w_hh, b_ih, b_hh] = shape.layer_tensors(l);
        let t = |name: String, dims: &[usize], at: usize| {
            let n: usize = dims.iter().product();
            NamedTensor::new(format!("{prefix}{name}"), dims, params[at..at + n].to_vec())
        };
        out.push(t(format!("lstm.weight_ih_l{l}"), &[g4, k], w_ih));
        out.push(t(format!("lstm.weight_hh_l{l}"), &[g4, h], w_hh));
        out.push(t(format!("lstm.bias_ih_l{l}"), &[g4], b_ih));
        out.push(t(format!("lstm.bias_hh_l{l}"), &[g4], b_hh));
    }
    let o = shape.head_offset();
    let n_w = shape.n_out * h;
    out.push(NamedTensor::new(
        format!("{prefix}head.weight"),
        &[shape.n_out, h],
        params[o..o + n_w].to_vec(),
    ));
    out.push(NamedTensor::new(
        format!("{prefix}head.bias"),
        &[shape.n_out],
        params[o + n_w..o + n_w + shape.n_out].to_vec(),
    ));
    out
}

fn validate(config: &LstmConfig) -> Result<()> {
    if config.hidden == 0 || config.layers == 0 {
        return Err(NnError::InvalidArgument(
            "LSTM hidden width and layer count must be > 0".into(),
        ));
    }
    if !(0.0..1.0).contains(&config.dropout) {
        return Err(NnError::InvalidArgument(format!(
            "dropout {} not in [0, 1)",
            config.dropout
        )));
    }
    Ok(())
}
