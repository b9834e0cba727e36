//! Adam with L2 weight decay, as PyTorch's `torch.optim.Adam` (not the decoupled AdamW), over one
//! flat parameter vector, 16 parameters at a time on the best [`Isa`] path.

use crate::simd::{self, Isa, Kernel, Simd};

/// Hyper-parameters of [`Adam`]; the defaults are PyTorch's (`lr` 1e-3, betas (0.9, 0.999),
/// eps 1e-8, no weight decay).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdamConfig {
    /// Learning rate α.
    pub lr: f64,
    /// Decay of the first moment.
    pub beta1: f64,
    /// Decay of the second moment.
    pub beta2: f64,
    /// Added to the denominator.
    pub eps: f64,
    /// L2 penalty: `wd · θ` is added to the gradient before the moments are updated.
    pub weight_decay: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

/// Adam with PyTorch's semantics, step for step (`_single_tensor_adam`, f32 arithmetic):
///
/// ```text
/// g ← g + wd·θ
/// m ← m + (1 − β1)·(g − m)            (torch's lerp)
/// v ← β2·v + (1 − β2)·g²
/// θ ← θ − (α / (1 − β1ᵗ)) · m / (√v / √(1 − β2ᵗ) + ε)
/// ```
///
/// A model keeps all its parameters in one flat `Vec<f32>` (tensor after tensor) and its
/// gradients in another of the same length; [`Adam::step`] is one vectorised loop over both. Every
/// parameter has a gradient (possibly zero), as for PyTorch parameters that took part in the
/// loss.
///
/// One deviation, far below f32 resolution of any update: subnormal moments are flushed to zero
/// (a parameter whose gradient stays exactly zero — a dead ReLU unit — otherwise decays into
/// subnormals, which are ~100× slower to compute with; the effect on θ is below 1e-30).
#[derive(Debug, Clone)]
pub struct Adam {
    config: AdamConfig,
    t: u64,
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Adam {
    /// A fresh optimiser (zero moments, step 0) for `n_params` parameters.
    pub fn new(n_params: usize, config: AdamConfig) -> Self {
        Self {
            config,
            t: 0,
            m: vec![0.0; n_params],
            v: vec![0.0; n_params],
        }
    }

    /// The number of steps taken so far (the `t` of the bias corrections).
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The hyper-parameters.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// The number of parameters it updates.
    pub fn len(&self) -> usize {
        self.m.len()
    }

    /// Whether it updates no parameter.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// Sets the learning rate for the next steps.
    pub fn set_learning_rate(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    /// Forgets the moments and the step count (e.g. after loading new weights).
    pub fn reset(&mut self) {
        self.t = 0;
        self.m.iter_mut().for_each(|x| *x = 0.0);
        self.v.iter_mut().for_each(|x| *x = 0.0);
    }

    /// One update of `params` from `grads` (both of [`Adam::len`] elements).
    ///
    /// # Panics
    /// If `params` or `grads` has another length than the optimiser was made for.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) {
        assert_eq!(params.len(), self.m.len(), "Adam: parameter count");
        assert_eq!(grads.len(), self.m.len(), "Adam: gradient count");
        self.t += 1;
        let c = &self.config;
        let t = self.t as i32;
        // Scalars as PyTorch computes them (Python floats), then used in f32 kernels.
        let step_size = (c.lr / (1.0 - c.beta1.powi(t))) as f32;
        let bc2_sqrt = (1.0 - c.beta2.powi(t)).sqrt() as f32;
        let (wd, w1, b2, w2, eps) = (
            c.weight_decay as f32,
            (1.0 - c.beta1) as f32,
            c.beta2 as f32,
            (1.0 - c.beta2) as f32,
            c.eps as f32,
        );
        let scalars = Scalars {
            step_size,
            bc2_sqrt,
            wd,
            w1,
            b2,
            w2,
            eps,
        };
        simd::run(
            Isa::detect(),
            Update {
                scalars,
                params,
                grads,
                m: &mut self.m,
                v: &mut self.v,
            },
        );
    }
}

/// The per-step constants of the update, f32.
#[derive(Clone, Copy)]
struct Scalars {
    step_size: f32,
    bc2_sqrt: f32,
    wd: f32,
    w1: f32,
    b2: f32,
    w2: f32,
    eps: f32,
}

/// The update of every parameter, 16 at a time (the tail one by one, same operations).
struct Update<'a> {
    scalars: Scalars,
    params: &'a mut [f32],
    grads: &'a [f32],
    m: &'a mut [f32],
    v: &'a mut [f32],
}

impl Kernel for Update<'_> {
    type Output = ();

    #[inline(always)]
    fn run_with<S: Simd>(self, s: S) {
        let Scalars {
            step_size,
            bc2_sqrt,
            wd,
            w1,
            b2,
            w2,
            eps,
        } = self.scalars;
        let n = self.params.len();
        assert!(self.grads.len() == n && self.m.len() == n && self.v.len() == n);
        let full = n - n % 16;
        let (vwd, vw1, vb2, vw2) = (s.splat(wd), s.splat(w1), s.splat(b2), s.splat(w2));
        let (vbc, veps, vstep) = (s.splat(bc2_sqrt), s.splat(eps), s.splat(-step_size));
        for i in (0..full).step_by(16) {
            // SAFETY: i + 16 ≤ n, the length of all four slices (asserted).
            unsafe {
                let pp = self.params.as_mut_ptr().add(i);
                let p = s.load(pp);
                let mut g = s.load(self.grads.as_ptr().add(i));
                if wd != 0.0 {
                    g = s.fma(vwd, p, g);
                }
                let m0 = s.load(self.m.as_ptr().add(i));
                let m = s.flush_tiny(s.fma(vw1, s.sub(g, m0), m0));
                let v0 = s.load(self.v.as_ptr().add(i));
                let v = s.flush_tiny(s.fma(vw2, s.mul(g, g), s.mul(v0, vb2)));
                s.store(self.m.as_mut_ptr().add(i), m);
                s.store(self.v.as_mut_ptr().add(i), v);
                let denom = s.add(s.div(s.sqrt(v), vbc), veps);
                s.store(pp, s.fma(vstep, s.div(m, denom), p));
            }
        }
        for i in full..n {
            let p = self.params[i];
            let g = if wd != 0.0 {
                wd * p + self.grads[i]
            } else {
                self.grads[i]
            };
            let mut m = w1 * (g - self.m[i]) + self.m[i];
            let mut v = w2 * (g * g) + self.v[i] * b2;
            if m.abs() < f32::MIN_POSITIVE {
                m = 0.0;
            }
            if v < f32::MIN_POSITIVE {
                v = 0.0;
            }
            self.m[i] = m;
            self.v[i] = v;
            self.params[i] = -step_size * (m / (v.sqrt() / bc2_sqrt + eps)) + p;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zero_weight_decay_leaves_the_gradient_alone() {
        // wd = 0 must not add 0·θ in a way that changes anything (e.g. for θ = ∞ it would give NaN).
        let mut opt = Adam::new(1, AdamConfig::default());
        let mut p = [1.0f32];
        opt.step(&mut p, &[0.5]);
        assert!((p[0] - (1.0 - 1e-3)).abs() < 1e-7, "{p:?}");
    }

    #[test]
    #[should_panic(expected = "gradient count")]
    fn a_gradient_of_another_length_is_refused() {
        Adam::new(2, AdamConfig::default()).step(&mut [0.0, 0.0], &[1.0]);
    }
}
