//! The paper's Q-network: an MLP 11 → 50 → 50 → 50 → 3 (ReLU), trained with a Bellman target
//! that includes the anticipation term.

use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::adam::{Adam, AdamConfig};
use crate::dqn_kernels::{Shape, TrainStep, Workspace};
use crate::error::{NnError, Result};
use crate::fast::Mlp;
use crate::init::uniform;
use crate::io::{self, NamedTensor, TensorFile};
use crate::simd::Isa;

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
/// The parameters live in one flat vector in PyTorch's order (`net.0.weight` `[hidden, 11]`,
/// `net.0.bias`, `net.2.weight`, …, `net.6.bias`), the target network's in another. A training
/// step is one hand-written pass (`dqn_kernels.rs`: batch in SIMD lanes, runtime choice of
/// AVX-512, AVX2 or a portable path, [`Dqn::set_isa`]) computing the Bellman targets, the loss
/// and the gradient of every parameter, then a flat [`Adam`] step. Acting uses a hand-written
/// single-sample forward pass over an inference copy of the weights refreshed after every update,
/// so [`Dqn::q_values`] costs about a microsecond. Training matches PyTorch within 1e-5
/// (tests/pytorch_parity.rs).
#[derive(Debug)]
pub struct Dqn {
    config: DqnConfig,
    shape: Shape,
    /// The online network's parameters ([`Shape`]'s order).
    params: Vec<f32>,
    /// The target network's parameters (unused when `target_sync_steps` is 0).
    target_params: Vec<f32>,
    opt: Adam,
    /// Inference copies of `params` and `target_params`.
    online: Mlp,
    target: Mlp,
    isa: Isa,
    /// The training buffers, kept between steps.
    work: Workspace,
    steps: u64,
}

impl Dqn {
    /// A freshly initialised network (PyTorch's default `nn.Linear` init: weights and biases
    /// U(−1/√fan_in, 1/√fan_in), drawn layer by layer, weight then bias, row-major, from
    /// `ChaCha8Rng::seed_from_u64(config.seed)`). The target network starts as a copy.
    pub fn new(config: DqnConfig) -> Result<Self> {
        validate(&config)?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut params = Vec::with_capacity(
            Shape {
                hidden: config.hidden,
            }
            .len(),
        );
        for (n_in, n_out) in layer_dims(config.hidden) {
            let bound = 1.0 / (n_in as f32).sqrt();
            params.extend(uniform(&mut rng, n_out * n_in, bound));
            params.extend(uniform(&mut rng, n_out, bound));
        }
        Ok(Self::from_params(config, params))
    }

    /// A network with these parameters (of `Shape { hidden: config.hidden }.len()` values).
    fn from_params(config: DqnConfig, params: Vec<f32>) -> Self {
        let shape = Shape {
            hidden: config.hidden,
        };
        debug_assert_eq!(params.len(), shape.len());
        let online = Mlp::from_flat(&layer_dims(config.hidden), &params);
        let opt = Adam::new(
            params.len(),
            AdamConfig {
                lr: config.lr,
                ..AdamConfig::default()
            },
        );
        Self {
            config,
            shape,
            target_params: params.clone(),
            params,
            opt,
            target: online.clone(),
            online,
            isa: Isa::detect(),
            work: Workspace::new(shape),
            steps: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &DqnConfig {
        &self.config
    }

    /// Number of [`Dqn::train_step`]s done since creation or loading.
    pub fn train_steps(&self) -> u64 {
        self.steps
    }

    /// The instruction-set path training runs on ([`Isa::detect`] by default).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Trains on `isa` from now on, or on the fastest available path below it if this CPU
    /// cannot run it; returns the path chosen. (For tests and benchmarks: every path gives the
    /// same results up to rounding.)
    pub fn set_isa(&mut self, isa: Isa) -> Isa {
        self.isa = self.opt.set_isa(isa);
        self.isa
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
        self.target_params.copy_from_slice(&self.params);
        self.target.copy_from_flat(&self.target_params);
    }

    /// One gradient step on `batch`: target y = r + k·Cr + γ·max_a Q_target(s′, a) (no gradient
    /// through y), loss on Q(s, a_taken) only, averaged over the batch, Adam step. Syncs the target
    /// network after every `target_sync_steps`-th step. Returns the loss before the step.
    pub fn train_step(&mut self, batch: &[DqnSample]) -> Result<f32> {
        if batch.is_empty() {
            return Err(NnError::InvalidArgument("empty DQN batch".into()));
        }
        if let Some(s) = batch.iter().find(|s| s.action >= N_ACTIONS) {
            return Err(NnError::InvalidArgument(format!(
                "action {} out of range 0..{N_ACTIONS}",
                s.action
            )));
        }
        let sync = self.config.target_sync_steps;
        let loss = TrainStep {
            shape: self.shape,
            online: &self.params,
            target: if sync == 0 {
                &self.params
            } else {
                &self.target_params
            },
            batch,
            gamma: self.config.gamma,
            k: self.config.anticipation_weight,
            loss: self.config.loss,
            ws: &mut self.work,
        }
        .run(self.isa);
        self.opt.step(&mut self.params, &self.work.grads);
        self.online.copy_from_flat(&self.params);
        self.steps += 1;
        if sync > 0 && self.steps.is_multiple_of(sync) {
            self.sync_target();
        }
        Ok(loss)
    }

    /// The online network's tensors under PyTorch's names (`net.0.weight`, `net.0.bias`, …,
    /// `net.6.bias`), weights `[out, in]`.
    pub fn named_tensors(&self) -> Vec<NamedTensor> {
        let mut out = Vec::with_capacity(8);
        for (name, ly) in LAYER_NAMES.iter().zip(self.shape.layers()) {
            out.push(NamedTensor::new(
                format!("{name}.weight"),
                &[ly.n_out, ly.n_in],
                self.params[ly.w..ly.b].to_vec(),
            ));
            out.push(NamedTensor::new(
                format!("{name}.bias"),
                &[ly.n_out],
                self.params[ly.b..ly.b + ly.n_out].to_vec(),
            ));
        }
        out
    }

    /// Writes the online network to a safetensors file with PyTorch's names (see
    /// [`Dqn::named_tensors`]). The target network and the optimiser state are not saved.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        io::write(
            path.as_ref(),
            &self.named_tensors(),
            "arena-dqn",
            &Default::default(),
        )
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
        let mut params = Vec::with_capacity(
            Shape {
                hidden: config.hidden,
            }
            .len(),
        );
        for (name, (n_in, n_out)) in LAYER_NAMES.iter().zip(layer_dims(config.hidden)) {
            params.extend(file.get(&format!("{name}.weight"), &[n_out, n_in])?);
            params.extend(file.get(&format!("{name}.bias"), &[n_out])?);
        }
        Ok(Self::from_params(config, params))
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
