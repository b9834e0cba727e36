//! The paper's neural networks on candle 0.11, CPU, single-threaded and deterministic:
//! the Q-network ([`Dqn`]), the LSTM position predictor ([`LstmPredictor`]) and the L2 Adam
//! optimiser they train with ([`Adam`]). Model files are safetensors with PyTorch's tensor names
//! and layouts, so the Python agent can read and write the same files.
//!
//! Threads: see [`threads`] — every constructor makes candle single-threaded unless
//! `RAYON_NUM_THREADS` is set.
#![warn(missing_docs)]

pub mod adam;
#[doc(hidden)]
pub mod adam_candle;
pub mod dqn;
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
pub mod threads;

pub use adam::{Adam, AdamConfig};
pub use dqn::{Dqn, DqnConfig, DqnLoss, DqnSample, N_ACTIONS, STATE_DIM};
pub use error::{NnError, Result};
pub use io::NamedTensor;
pub use lstm::{LstmConfig, LstmPredictor, Window, WINDOW};
pub use lstm_train::{EpochReport, TrainConfig, TrainReport};
pub use norm::{Normalization, N_FEATURES, N_OUTPUTS};
pub use threads::ensure_single_threaded;
