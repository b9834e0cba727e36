//! PyTorch's default initialisation, drawn from a seeded ChaCha8 generator.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// `n` values from U(−bound, bound), in order, as PyTorch's `nn.Linear` and `nn.LSTM` defaults
/// use (Kaiming-uniform with a = √5 gives bound = 1/√fan_in for `nn.Linear` weights and biases;
/// `nn.LSTM` uses bound = 1/√hidden for every tensor).
pub(crate) fn uniform(rng: &mut ChaCha8Rng, n: usize, bound: f32) -> Vec<f32> {
    (0..n)
        .map(|_| (rng.random::<f32>() * 2.0 - 1.0) * bound)
        .collect()
}
