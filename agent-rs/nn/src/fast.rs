//! Hand-written f32 kernels for the DQN's single-sample inference.
//!
//! candle spends a few microseconds per op, which dominates a forward pass of one 11-vector or one
//! 20-step window; these loops run the same arithmetic on weights copied out of candle after every
//! update. Every reduction has a fixed order, so results are deterministic.

use candle_core::Tensor;

use crate::error::Result;

/// The dot product of two equally long slices, with eight independent accumulators (so that the
/// compiler can vectorise it) added up in a fixed order.
#[inline]
pub(crate) fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    let mut acc = [0f32; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..8 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut tail = 0f32;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// A dense layer `y = W x + b` with `W` row-major `[n_out, n_in]` (PyTorch's layout).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Dense {
    pub(crate) w: Vec<f32>,
    pub(crate) b: Vec<f32>,
    pub(crate) n_in: usize,
    pub(crate) n_out: usize,
}

impl Dense {
    /// Copies a weight `[n_out, n_in]` and a bias `[n_out]` out of candle.
    pub(crate) fn from_tensors(w: &Tensor, b: &Tensor) -> Result<Self> {
        let (n_out, n_in) = w.dims2()?;
        Ok(Self {
            w: w.flatten_all()?.to_vec1::<f32>()?,
            b: b.to_vec1::<f32>()?,
            n_in,
            n_out,
        })
    }

    /// `out = W x + b`.
    #[inline]
    pub(crate) fn forward(&self, x: &[f32], out: &mut [f32]) {
        for ((o, row), b) in out
            .iter_mut()
            .zip(self.w.chunks_exact(self.n_in))
            .zip(&self.b)
        {
            *o = dot(row, x) + b;
        }
    }
}

/// A ReLU multilayer perceptron (ReLU after every layer but the last).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Mlp {
    pub(crate) layers: Vec<Dense>,
}

impl Mlp {
    /// The forward pass of one input; `out.len()` must be the last layer's width.
    pub(crate) fn forward(&self, x: &[f32], out: &mut [f32]) {
        let width = self
            .layers
            .iter()
            .map(|l| l.n_out)
            .max()
            .unwrap_or(0)
            .max(x.len());
        let mut a = vec![0f32; width];
        let mut b = vec![0f32; width];
        a[..x.len()].copy_from_slice(x);
        let mut n = x.len();
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            if i == last {
                layer.forward(&a[..n], out);
            } else {
                layer.forward(&a[..n], &mut b[..layer.n_out]);
                b[..layer.n_out].iter_mut().for_each(|v| *v = v.max(0.0));
                n = layer.n_out;
                std::mem::swap(&mut a, &mut b);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dot_matches_a_naive_sum() {
        for n in [0, 1, 7, 8, 9, 50, 58, 100] {
            let a: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..n).map(|i| (i as f32 * 0.11).cos()).collect();
            let naive: f64 = a.iter().zip(&b).map(|(x, y)| (x * y) as f64).sum();
            assert!((dot(&a, &b) as f64 - naive).abs() < 1e-5, "n {n}");
        }
    }

    #[test]
    fn mlp_forward_applies_relu_between_layers() {
        let l1 = Dense {
            w: vec![1.0, -1.0],
            b: vec![0.0, 0.0],
            n_in: 1,
            n_out: 2,
        };
        let l2 = Dense {
            w: vec![1.0, 1.0],
            b: vec![0.5],
            n_in: 2,
            n_out: 1,
        };
        let mlp = Mlp {
            layers: vec![l1, l2],
        };
        let mut out = [0f32];
        mlp.forward(&[2.0], &mut out);
        assert_eq!(out, [2.5]); // relu(2) + relu(−2) + 0.5
    }
}
