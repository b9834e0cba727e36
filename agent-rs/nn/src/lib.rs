//! The paper's neural networks, hand-written in Rust for the CPU, single-threaded and
//! deterministic: the Q-network ([`Dqn`]), the LSTM position predictor ([`LstmPredictor`]) and
//! the L2 Adam optimiser they train with ([`Adam`]). Training runs fused forward/backward kernels
//! on flat parameter vectors, on the best SIMD path of the CPU ([`simd`]); no tensor library is
//! involved and no thread is started. Model files are safetensors with PyTorch's tensor names and
//! layouts, so the Python agent can read and write the same files.
#![warn(missing_docs)]

pub mod adam;
pub mod dqn;
mod dqn_kernels;
pub mod error;
mod fast;
mod init;
mod io;
pub mod lstm;
mod lstm_infer;
mod lstm_kernels;
pub mod lstm_train;
pub mod norm;
pub mod simd;

pub use adam::{Adam, AdamConfig};
pub use dqn::{Dqn, DqnConfig, DqnLoss, DqnSample, N_ACTIONS, STATE_DIM};
pub use error::{NnError, Result};
pub use io::NamedTensor;
pub use lstm::{LstmConfig, LstmPredictor, Window, WINDOW};
pub use lstm_train::{EpochReport, TrainConfig, TrainReport};
pub use norm::{Normalization, N_FEATURES, N_OUTPUTS};
