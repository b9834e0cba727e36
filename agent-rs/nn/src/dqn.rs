//! The paper's Q-network: an MLP 11 → 50 → 50 → 50 → 3 (ReLU), trained with a Bellman target
//! that includes the anticipation term.

use std::path::Path;

use candle_core::{Device, Tensor, Var};
use candle_nn::Optimizer;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::adam::AdamConfig;
use crate::adam_candle::Adam;
use crate::error::{NnError, Result};
use crate::fast::{Dense, Mlp};
use crate::init::uniform;
use crate::io::{self, NamedTensor, TensorFile};

/// Size of the state vector (docs/design.md §6.3).
pub const STATE_DIM: usize = 11;
/// Number of actions (angular speed −0.15, 0, +0.15 rad/s).
pub const N_ACTIONS: usize = 3;

/// The regression loss on the taken action's Q-value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DqnLoss {
    /// Mean squared error (PyTorch `nn.MSELoss`), the default.
    #[default]
    Mse,
    /// Huber with δ = 1 (PyTorch `nn.HuberLoss()` / `smooth_l1_loss`), mean over the batch.
    Huber,
}

/// Hyper-parameters of a [`Dqn`]; the defaults are those of docs/design.md §2.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct DqnConfig {
    /// Discount γ.
    pub gamma: f32,
    /// Adam learning rate α.
    pub lr: f64,
    /// Minibatch size the caller is expected to sample ([`Dqn::train_step`] accepts any size).
    pub batch_size: usize,
    /// Copy the online network into the target network every this many train steps; 0 means no
    /// target network (targets use the online network as it is before the update).
    pub target_sync_steps: u64,
    /// Loss on the taken action's Q-value.
    pub loss: DqnLoss,
    /// Width of the three hidden layers.
    pub hidden: usize,
    /// Weight k of the anticipation term in the target r + k·Cr + γ·max Q(s′).
    pub anticipation_weight: f32,
    /// Seed of the weight initialisation.
    pub seed: u64,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            gamma: 0.9,
            lr: 0.0075,
            batch_size: 32,
            target_sync_steps: 1000,
            loss: DqnLoss::Mse,
            hidden: 50,
            anticipation_weight: 1.0,
            seed: 0,
        }
    }
}

/// One transition of the replay buffer.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DqnSample {
    /// State in which the action was taken.
    pub state: [f32; STATE_DIM],
    /// Index of the action taken, `0..N_ACTIONS`.
    pub action: usize,
    /// Reward R_t (the consequence of the action).
    pub reward: f32,
    /// Anticipation term Cr (0 without anticipation).
    pub cr: f32,
    /// State after the action.
    pub next_state: [f32; STATE_DIM],
}

/// Tensor names, as PyTorch's `nn.Sequential(Linear, ReLU, Linear, ReLU, Linear, ReLU, Linear)`
/// attribute `net` names them.
const LAYER_NAMES: [&str; 4] = ["net.0", "net.2", "net.4", "net.6"];

/// The Q-network with its target network and Adam optimiser.
///
/// Training runs through candle's autograd (single-threaded, see [`crate::threads`]); acting and
/// the Bellman targets use a hand-written f32 forward pass over weights copied out of candle after
/// every update, so [`Dqn::q_values`] costs about a microsecond.
#[derive(Debug)]
pub struct Dqn {
    config: DqnConfig,
    /// `[w0, b0, w1, b1, w2, b2, w3, b3]`, weights `[out, in]`.
    vars: Vec<Var>,
    opt: Adam,
    online: Mlp,
    target: Mlp,
    steps: u64,
}

impl Dqn {
    /// A freshly initialised network (PyTorch's default `nn.Linear` init: weights and biases
    /// U(−1/√fan_in, 1/√fan_in), drawn layer by layer, weight then bias, row-major, from
    /// `ChaCha8Rng::seed_from_u64(config.seed)`). The target network starts as a copy.
    pub fn new(config: DqnConfig) -> Result<Self> {
        validate(&config)?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut tensors = Vec::with_capacity(8);
        for (n_in, n_out) in layer_dims(config.hidden) {
            let bound = 1.0 / (n_in as f32).sqrt();
            let w = uniform(&mut rng, n_out * n_in, bound);
            let b = uniform(&mut rng, n_out, bound);
            tensors.push(Tensor::from_vec(w, (n_out, n_in), &Device::Cpu)?);
            tensors.push(Tensor::from_vec(b, n_out, &Device::Cpu)?);
        }
        Self::from_tensors(config, tensors)
    }

    fn from_tensors(config: DqnConfig, tensors: Vec<Tensor>) -> Result<Self> {
        crate::threads::ensure_single_threaded();
        let vars = tensors
            .iter()
            .map(Var::from_tensor)
            .collect::<candle_core::Result<Vec<_>>>()?;
        let opt = Adam::new(
            vars.clone(),
            AdamConfig {
                lr: config.lr,
                ..AdamConfig::default()
            },
        )?;
        let online = copy_mlp(&vars)?;
        Ok(Self {
            config,
            target: online.clone(),
            online,
            vars,
            opt,
            steps: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DqnConfig {
        &self.config
    }

    /// Number of [`Dqn::train_step`]s done since creation or loading.
    pub fn train_steps(&self) -> u64 {
        self.steps
    }

    /// Q(s, ·) of the online network.
    pub fn q_values(&self, state: &[f32; STATE_DIM]) -> [f32; N_ACTIONS] {
        let mut q = [0f32; N_ACTIONS];
        self.online.forward(state, &mut q);
        q
    }

    /// Q(s, ·) of the network the Bellman targets use (the online one when
    /// `target_sync_steps` is 0).
    pub fn target_q_values(&self, state: &[f32; STATE_DIM]) -> [f32; N_ACTIONS] {
        let net = if self.config.target_sync_steps == 0 {
            &self.online
        } else {
            &self.target
        };
        let mut q = [0f32; N_ACTIONS];
        net.forward(state, &mut q);
        q
    }

    /// Copies the online network into the target network now.
    pub fn sync_target(&mut self) {
        self.target = self.online.clone();
    }

    /// One gradient step on `batch`: target y = r + k·Cr + γ·max_a Q_target(s′, a) (no gradient
    /// through y), loss on Q(s, a_taken) only, averaged over the batch, Adam step. Syncs the target
    /// network after every `target_sync_steps`-th step. Returns the loss before the step.
    pub fn train_step(&mut self, batch: &[DqnSample]) -> Result<f32> {
        let n = batch.len();
        if n == 0 {
            return Err(NnError::InvalidArgument("empty DQN batch".into()));
        }
        let (gamma, k) = (self.config.gamma, self.config.anticipation_weight);
        let mut states = Vec::with_capacity(n * STATE_DIM);
        let mut actions = Vec::with_capacity(n);
        let mut targets = Vec::with_capacity(n);
        for s in batch {
            if s.action >= N_ACTIONS {
                return Err(NnError::InvalidArgument(format!(
                    "action {} out of range 0..{N_ACTIONS}",
                    s.action
                )));
            }
            states.extend_from_slice(&s.state);
            actions.push(s.action as u32);
            let q_next = self.target_q_values(&s.next_state);
            let max_next = q_next.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            targets.push(s.reward + k * s.cr + gamma * max_next);
        }
        let dev = Device::Cpu;
        let x = Tensor::from_vec(states, (n, STATE_DIM), &dev)?;
        let a = Tensor::from_vec(actions, (n, 1), &dev)?;
        let y = Tensor::from_vec(targets, n, &dev)?;
        let q = self.forward(&x)?;
        let q_taken = q.gather(&a, 1)?.squeeze(1)?;
        let diff = (q_taken - y)?;
        let loss = match self.config.loss {
            DqnLoss::Mse => diff.sqr()?.mean_all()?,
            DqnLoss::Huber => {
                let abs = diff.abs()?;
                let quad = abs.minimum(1f64)?;
                ((quad.sqr()? * 0.5)? + (abs - quad)?)?.mean_all()?
            }
        };
        let loss_value = loss.to_scalar::<f32>()?;
        self.opt.backward_step(&loss)?;
        self.online = copy_mlp(&self.vars)?;
        self.steps += 1;
        let sync = self.config.target_sync_steps;
        if sync > 0 && self.steps.is_multiple_of(sync) {
            self.sync_target();
        }
        Ok(loss_value)
    }

    /// The candle forward pass of a batch `[n, 11]` → `[n, 3]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, pair) in self.vars.chunks_exact(2).enumerate() {
            h = h
                .matmul(&pair[0].as_tensor().t()?)?
                .broadcast_add(pair[1].as_tensor())?;
            if i < 3 {
                h = h.relu()?;
            }
        }
        Ok(h)
    }

    /// The online network's tensors under PyTorch's names (`net.0.weight`, `net.0.bias`, …,
    /// `net.6.bias`), weights `[out, in]`.
    pub fn named_tensors(&self) -> Vec<NamedTensor> {
        let mut out = Vec::with_capacity(8);
        for (name, layer) in LAYER_NAMES.iter().zip(&self.online.layers) {
            out.push(NamedTensor::new(
                format!("{name}.weight"),
                &[layer.n_out, layer.n_in],
                layer.w.clone(),
            ));
            out.push(NamedTensor::new(
                format!("{name}.bias"),
                &[layer.n_out],
                layer.b.clone(),
            ));
        }
        out
    }

    /// Writes the online network to a safetensors file with PyTorch's names (see
    /// [`Dqn::named_tensors`]). The target network and the optimiser state are not saved.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        io::write(path.as_ref(), &self.named_tensors(), "arena-dqn")
    }

    /// Reads a network written by [`Dqn::save`] or by PyTorch under the same names; the hidden
    /// width is taken from the file (overriding `config.hidden`). The target network starts as a
    /// copy, the optimiser fresh, the step count at 0.
    pub fn load(path: impl AsRef<Path>, mut config: DqnConfig) -> Result<Self> {
        let file = TensorFile::read(path.as_ref())?;
        let dims = file.dims("net.0.weight")?;
        if dims.len() != 2 || dims[1] != STATE_DIM {
            return Err(NnError::BadModelFile {
                path: path.as_ref().to_path_buf(),
                message: format!("net.0.weight has shape {dims:?}, expected [hidden, {STATE_DIM}]"),
            });
        }
        config.hidden = dims[0];
        validate(&config)?;
        let mut tensors = Vec::with_capacity(8);
        for (name, (n_in, n_out)) in LAYER_NAMES.iter().zip(layer_dims(config.hidden)) {
            let w = file.get(&format!("{name}.weight"), &[n_out, n_in])?;
            let b = file.get(&format!("{name}.bias"), &[n_out])?;
            tensors.push(Tensor::from_vec(w, (n_out, n_in), &Device::Cpu)?);
            tensors.push(Tensor::from_vec(b, n_out, &Device::Cpu)?);
        }
        Self::from_tensors(config, tensors)
    }
}

fn validate(config: &DqnConfig) -> Result<()> {
    if config.hidden == 0 {
        return Err(NnError::InvalidArgument(
            "DQN hidden width must be > 0".into(),
        ));
    }
    Ok(())
}

/// `(fan_in, fan_out)` of the four layers.
fn layer_dims(hidden: usize) -> [(usize, usize); 4] {
    [
        (STATE_DIM, hidden),
        (hidden, hidden),
        (hidden, hidden),
        (hidden, N_ACTIONS),
    ]
}

fn copy_mlp(vars: &[Var]) -> Result<Mlp> {
    let layers = vars
        .chunks_exact(2)
        .map(|p| Dense::from_tensors(p[0].as_tensor(), p[1].as_tensor()))
        .collect::<Result<Vec<_>>>()?;
    Ok(Mlp { layers })
}
