//! Hand-written f32 kernels for the DQN's single-sample inference.
//!
//! A forward pass of one 11-vector or one 20-step window is too small for the batched training
//! kernels (16 lanes per vector); these loops run it directly on an inference copy of the
//! weights, refreshed from the flat parameters after every update. Every reduction has a fixed
//! order, so results are deterministic.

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

/// Activations up to this width live on the stack in [`Mlp::forward`].
const STACK_WIDTH: usize = 128;

impl Mlp {
    /// The layers `dims[l] = (n_in, n_out)` with their parameters one after the other in
    /// `params`, each layer's weight `[n_out, n_in]` (row-major) then its bias (PyTorch's order of
    /// `nn.Sequential` parameters).
    ///
    /// # Panics
    /// If `params` does not hold exactly that many values.
    pub(crate) fn from_flat(dims: &[(usize, usize)], params: &[f32]) -> Self {
        let mut mlp = Self {
            layers: dims
                .iter()
                .map(|&(n_in, n_out)| Dense {
                    w: vec![0.0; n_out * n_in],
                    b: vec![0.0; n_out],
                    n_in,
                    n_out,
                })
                .collect(),
        };
        mlp.copy_from_flat(params);
        mlp
    }

    /// Copies new parameter values (same layout as [`Mlp::from_flat`]) into the layers, without
    /// allocating.
    ///
    /// # Panics
    /// If `params` does not hold exactly the network's parameter count.
    pub(crate) fn copy_from_flat(&mut self, params: &[f32]) {
        let mut at = 0;
        for l in &mut self.layers {
            let (nw, nb) = (l.w.len(), l.b.len());
            l.w.copy_from_slice(&params[at..at + nw]);
            l.b.copy_from_slice(&params[at + nw..at + nw + nb]);
            at += nw + nb;
        }
        assert_eq!(at, params.len(), "Mlp: parameter count");
    }

    /// The forward pass of one input; `out.len()` must be the last layer's width.
    pub(crate) fn forward(&self, x: &[f32], out: &mut [f32]) {
        let width = self
            .layers
            .iter()
            .map(|l| l.n_out)
            .max()
            .unwrap_or(0)
            .max(x.len());
        if width <= STACK_WIDTH {
            let (mut a, mut b) = ([0f32; STACK_WIDTH], [0f32; STACK_WIDTH]);
            self.forward_in(x, out, &mut a, &mut b);
        } else {
            let (mut a, mut b) = (vec![0f32; width], vec![0f32; width]);
            self.forward_in(x, out, &mut a, &mut b);
        }
    }

    /// [`Mlp::forward`] with two scratch buffers of at least the widest layer's width.
    fn forward_in<'s>(
        &self,
        x: &[f32],
        out: &mut [f32],
        mut a: &'s mut [f32],
        mut b: &'s mut [f32],
    ) {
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
