//! The LSTM position predictor: 2 layers × 50, input 20 × 8 standardised, linear head to
//! (x1, y1, x2, y2) at t + 1, with PyTorch's tensor names and layouts.

use std::path::Path;

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{NnError, Result};
use crate::fast::{Dense, LstmLayer, LstmNet};
use crate::init::uniform;
use crate::io::{self, TensorFile};
use crate::lstm_cell::{CellOutput, CellState, GateActivation};
use crate::norm::{Normalization, N_FEATURES, N_OUTPUTS};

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

/// The parameters of one LSTM layer, PyTorch's layout.
#[derive(Debug)]
pub(crate) struct LayerVars {
    pub(crate) w_ih: Var,
    pub(crate) w_hh: Var,
    pub(crate) b_ih: Var,
    pub(crate) b_hh: Var,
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
/// Training runs through candle's autograd (see [`crate::TrainConfig`]): the matmuls are candle
/// ops, the cell's element-wise part three fused custom ops with hand-written backward passes
/// (`lstm_cell.rs`, about 2× faster than plain candle ops here). [`LstmPredictor::predict`] uses
/// a hand-written f32 forward pass over weights copied out of candle after every update; both
/// match PyTorch within 1e-6 (tests/pytorch_parity.rs).
#[derive(Debug)]
pub struct LstmPredictor {
    pub(crate) config: LstmConfig,
    pub(crate) layers: Vec<LayerVars>,
    pub(crate) head_w: Var,
    pub(crate) head_b: Var,
    pub(crate) norm: Normalization,
    pub(crate) fast: LstmNet,
}

impl LstmPredictor {
    /// A freshly initialised predictor with identity [`Normalization`] (PyTorch's default init:
    /// every LSTM tensor U(−1/√H, 1/√H) in the order `weight_ih, weight_hh, bias_ih, bias_hh` per
    /// layer, then `head.weight`, `head.bias` U(−1/√H, 1/√H), drawn row-major from
    /// `ChaCha8Rng::seed_from_u64(config.seed)`).
    pub fn new(config: LstmConfig) -> Result<Self> {
        validate(&config)?;
        let h = config.hidden;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let bound = 1.0 / (h as f32).sqrt();
        let dev = Device::Cpu;
        let mut tensors = Vec::new();
        for l in 0..config.layers {
            let n_in = if l == 0 { N_FEATURES } else { h };
            tensors.push(Tensor::from_vec(
                uniform(&mut rng, 4 * h * n_in, bound),
                (4 * h, n_in),
                &dev,
            )?);
            tensors.push(Tensor::from_vec(
                uniform(&mut rng, 4 * h * h, bound),
                (4 * h, h),
                &dev,
            )?);
            tensors.push(Tensor::from_vec(
                uniform(&mut rng, 4 * h, bound),
                4 * h,
                &dev,
            )?);
            tensors.push(Tensor::from_vec(
                uniform(&mut rng, 4 * h, bound),
                4 * h,
                &dev,
            )?);
        }
        tensors.push(Tensor::from_vec(
            uniform(&mut rng, N_OUTPUTS * h, bound),
            (N_OUTPUTS, h),
            &dev,
        )?);
        tensors.push(Tensor::from_vec(
            uniform(&mut rng, N_OUTPUTS, bound),
            N_OUTPUTS,
            &dev,
        )?);
        Self::from_tensors(config, tensors, Normalization::default())
    }

    /// `tensors`: per layer `w_ih, w_hh, b_ih, b_hh`, then `head.weight, head.bias`.
    fn from_tensors(config: LstmConfig, tensors: Vec<Tensor>, norm: Normalization) -> Result<Self> {
        crate::threads::ensure_single_threaded();
        let mut vars = tensors
            .iter()
            .map(Var::from_tensor)
            .collect::<candle_core::Result<Vec<_>>>()?;
        let head_b = vars
            .pop()
            .ok_or_else(|| NnError::InvalidArgument("no tensors".into()))?;
        let head_w = vars
            .pop()
            .ok_or_else(|| NnError::InvalidArgument("no tensors".into()))?;
        let mut layers = Vec::with_capacity(config.layers);
        let mut it = vars.into_iter();
        while let (Some(w_ih), Some(w_hh), Some(b_ih), Some(b_hh)) =
            (it.next(), it.next(), it.next(), it.next())
        {
            layers.push(LayerVars {
                w_ih,
                w_hh,
                b_ih,
                b_hh,
            });
        }
        let fast = copy_net(&layers, &head_w, &head_b)?;
        Ok(Self {
            config,
            layers,
            head_w,
            head_b,
            norm,
            fast,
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

    /// All trainable variables, in file order.
    pub(crate) fn vars(&self) -> Vec<Var> {
        let mut v = Vec::with_capacity(4 * self.layers.len() + 2);
        for l in &self.layers {
            v.extend([
                l.w_ih.clone(),
                l.w_hh.clone(),
                l.b_ih.clone(),
                l.b_hh.clone(),
            ]);
        }
        v.push(self.head_w.clone());
        v.push(self.head_b.clone());
        v
    }

    /// Refreshes the inference copy of the weights (after they changed in candle).
    pub(crate) fn refresh_fast(&mut self) -> Result<()> {
        self.fast = copy_net(&self.layers, &self.head_w, &self.head_b)?;
        Ok(())
    }

    /// The candle forward pass: `x` `[B, T, 8]` standardised → `[B, 4]` standardised. With `rng`,
    /// training mode: dropout masks on the outputs of every layer but the last, drawn from `rng`.
    pub(crate) fn forward_t(&self, x: &Tensor, mut rng: Option<&mut ChaCha8Rng>) -> Result<Tensor> {
        let (b, steps, _) = x.dims3()?;
        if steps == 0 {
            return Err(NnError::InvalidArgument("empty sequence".into()));
        }
        let h = self.config.hidden;
        let n_layers = self.layers.len();
        let dev = x.device();
        // Per-step inputs [B, n_in]; `x` needs no gradient, so narrowing it costs nothing in
        // the backward pass.
        let mut inputs = (0..steps)
            .map(|s| x.narrow(1, s, 1)?.squeeze(1)?.contiguous())
            .collect::<candle_core::Result<Vec<_>>>()?;
        let zeros = Tensor::zeros((b, h), DType::F32, dev)?;
        for (l, layer) in self.layers.iter().enumerate() {
            let bias = (layer.b_ih.as_tensor() + layer.b_hh.as_tensor())?;
            let w_ih_t = layer.w_ih.as_tensor().t()?;
            let w_hh_t = layer.w_hh.as_tensor().t()?;
            let mut outs = Vec::with_capacity(steps);
            let mut h_t: Option<Tensor> = None;
            let mut c_t = zeros.clone();
            for x_s in &inputs {
                let mut pre = x_s.matmul(&w_ih_t)?;
                if let Some(hp) = &h_t {
                    pre = (pre + hp.matmul(&w_hh_t)?)?;
                }
                let a = pre.apply_op2(&bias, GateActivation)?;
                let c = a.apply_op2(&c_t, CellState)?;
                let hn = a.apply_op2(&c, CellOutput)?;
                if l + 1 < n_layers {
                    outs.push(hn.clone());
                }
                h_t = Some(hn);
                c_t = c;
            }
            let p = self.config.dropout;
            if l + 1 < n_layers {
                if let (Some(rng), true) = (rng.as_deref_mut(), p > 0.0) {
                    // PyTorch's dropout between layers: keep with probability 1 − p, scale 1/(1 − p).
                    let scale = 1.0 / (1.0 - p);
                    for o in &mut outs {
                        let mask: Vec<f32> = (0..b * h)
                            .map(|_| if rng.random::<f32>() < p { 0.0 } else { scale })
                            .collect();
                        *o = (&*o * Tensor::from_vec(mask, (b, h), dev)?)?;
                    }
                }
                inputs = outs;
            } else {
                inputs = vec![h_t.unwrap_or_else(|| zeros.clone())];
            }
        }
        let last = &inputs[0];
        Ok(last
            .matmul(&self.head_w.as_tensor().t()?)?
            .broadcast_add(self.head_b.as_tensor())?)
    }

    /// The network's output (standardised) for a batch of raw windows, in eval mode, through
    /// candle (used for validation; equal to [`LstmPredictor::predict`] up to rounding).
    pub(crate) fn forward_batch(&self, windows: &[Window]) -> Result<Vec<[f32; N_OUTPUTS]>> {
        let mut xs = Vec::with_capacity(windows.len() * WINDOW * N_FEATURES);
        for w in windows {
            for row in w {
                xs.extend_from_slice(&self.norm.standardize_input(row));
            }
        }
        let x = Tensor::from_vec(xs, (windows.len(), WINDOW, N_FEATURES), &Device::Cpu)?;
        let out = self
            .forward_t(&x, None)?
            .to_dtype(DType::F32)?
            .to_vec2::<f32>()?;
        Ok(out
            .into_iter()
            .map(|r| std::array::from_fn(|j| r[j]))
            .collect())
    }

    /// The tensors under PyTorch's names plus the `norm.*` statistics (see the type's docs).
    pub fn named_tensors(&self) -> Result<Vec<(String, Tensor)>> {
        let dev = Device::Cpu;
        let mut out = Vec::new();
        for (k, l) in self.layers.iter().enumerate() {
            out.push((format!("lstm.weight_ih_l{k}"), l.w_ih.as_tensor().clone()));
            out.push((format!("lstm.weight_hh_l{k}"), l.w_hh.as_tensor().clone()));
            out.push((format!("lstm.bias_ih_l{k}"), l.b_ih.as_tensor().clone()));
            out.push((format!("lstm.bias_hh_l{k}"), l.b_hh.as_tensor().clone()));
        }
        out.push(("head.weight".into(), self.head_w.as_tensor().clone()));
        out.push(("head.bias".into(), self.head_b.as_tensor().clone()));
        let n = &self.norm;
        out.push(("norm.input_mean".into(), Tensor::new(&n.input_mean, &dev)?));
        out.push(("norm.input_std".into(), Tensor::new(&n.input_std, &dev)?));
        out.push((
            "norm.target_mean".into(),
            Tensor::new(&n.target_mean, &dev)?,
        ));
        out.push(("norm.target_std".into(), Tensor::new(&n.target_std, &dev)?));
        Ok(out)
    }

    /// Writes the model and its statistics to a safetensors file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        io::write(path.as_ref(), self.named_tensors()?, "arena-lstm")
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
        let mut tensors = Vec::new();
        for k in 0..n_layers {
            let n_in = if k == 0 { N_FEATURES } else { h };
            tensors.push(file.get(&format!("lstm.weight_ih_l{k}"), &[4 * h, n_in])?);
            tensors.push(file.get(&format!("lstm.weight_hh_l{k}"), &[4 * h, h])?);
            tensors.push(file.get(&format!("lstm.bias_ih_l{k}"), &[4 * h])?);
            tensors.push(file.get(&format!("lstm.bias_hh_l{k}"), &[4 * h])?);
        }
        tensors.push(file.get("head.weight", &[N_OUTPUTS, h])?);
        tensors.push(file.get("head.bias", &[N_OUTPUTS])?);
        let vec = |name: &str, n: usize| -> Result<Vec<f32>> {
            Ok(file.get(name, &[n])?.to_vec1::<f32>()?)
        };
        let arr8 = |name: &str| -> Result<[f32; N_FEATURES]> {
            let v = vec(name, N_FEATURES)?;
            Ok(std::array::from_fn(|j| v[j]))
        };
        let arr4 = |name: &str| -> Result<[f32; N_OUTPUTS]> {
            let v = vec(name, N_OUTPUTS)?;
            Ok(std::array::from_fn(|j| v[j]))
        };
        let norm = Normalization {
            input_mean: arr8("norm.input_mean")?,
            input_std: arr8("norm.input_std")?,
            target_mean: arr4("norm.target_mean")?,
            target_std: arr4("norm.target_std")?,
        };
        norm.validate().map_err(bad)?;
        Self::from_tensors(config, tensors, norm)
    }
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

fn copy_net(layers: &[LayerVars], head_w: &Var, head_b: &Var) -> Result<LstmNet> {
    let layers = layers
        .iter()
        .map(|l| {
            LstmLayer::from_tensors(
                l.w_ih.as_tensor(),
                l.w_hh.as_tensor(),
                l.b_ih.as_tensor(),
                l.b_hh.as_tensor(),
            )
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(LstmNet {
        layers,
        head: Dense::from_tensors(head_w.as_tensor(), head_b.as_tensor())?,
    })
}
