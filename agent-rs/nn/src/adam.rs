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
    isa: Isa,
}

impl Adam {
    /// A fresh optimiser (zero moments, step 0) for `n_params` parameters.
    pub fn new(n_params: usize, config: AdamConfig) -> Self {
        Self {
            config,
            t: 0,
            m: vec![0.0; n_params],
            v: vec![0.0; n_params],
            isa: Isa::detect(),
        }
    }

    /// Updates on `isa` from now on (or the fastest available path below it); returns the path
    /// chosen. The models set their own path here.
    pub fn set_isa(&mut self, isa: Isa) -> Isa {
        self.isa = isa.best_from();
        self.isa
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
        let scalars = Scalars {
            step_size: (c.lr / (1.0 - c.beta1.powi(t))) as f32,
            bc2_sqrt: (1.0 - c.beta2.powi(t)).sqrt() as f32,
            wd: c.weight_decay as f32,
            w1: (1.0 - c.beta1) as f32,
            b2: c.beta2 as f32,
            w2: (1.0 - c.beta2) as f32,
            eps: c.eps as f32,
        };
        simd::run(
            self.isa,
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

/// The update of every parameter, 16 at a time; the last incomplete group goes through a
/// zero-padded copy, so every parameter sees the same operations.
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
        let n = self.params.len();
        assert!(self.grads.len() == n && self.m.len() == n && self.v.len() == n);
        let full = n - n % 16;
        for i in (0..full).step_by(16) {
            // SAFETY: i + 16 ≤ n, the length of all four slices (asserted).
            unsafe {
                update16(
                    s,
                    &self.scalars,
                    self.params.as_mut_ptr().add(i),
                    self.grads.as_ptr().add(i),
                    self.m.as_mut_ptr().add(i),
                    self.v.as_mut_ptr().add(i),
                );
            }
        }
        if full < n {
            let tail = n - full;
            let mut buf = [[0f32; 16]; 4];
            buf[0][..tail].copy_from_slice(&self.params[full..]);
            buf[1][..tail].copy_from_slice(&self.grads[full..]);
            buf[2][..tail].copy_from_slice(&self.m[full..]);
            buf[3][..tail].copy_from_slice(&self.v[full..]);
            let [p, g, m, v] = &mut buf;
            // SAFETY: four arrays of 16 floats.
            unsafe {
                update16(
                    s,
                    &self.scalars,
                    p.as_mut_ptr(),
                    g.as_ptr(),
                    m.as_mut_ptr(),
                    v.as_mut_ptr(),
                )
            };
            self.params[full..].copy_from_slice(&p[..tail]);
            self.m[full..].copy_from_slice(&m[..tail]);
            self.v[full..].copy_from_slice(&v[..tail]);
        }
    }
}

/// The update of 16 parameters in place (`p`, `m`, `v`) from their gradients `g`.
///
/// # Safety
/// Each pointer must address 16 floats.
#[inline(always)]
unsafe fn update16<S: Simd>(
    s: S,
    c: &Scalars,
    p: *mut f32,
    g: *const f32,
    m: *mut f32,
    v: *mut f32,
) {
    unsafe {
        let theta = s.load(p);
        let mut grad = s.load(g);
        if c.wd != 0.0 {
            grad = s.fma(s.splat(c.wd), theta, grad);
        }
        let m0 = s.load(m);
        let m1 = s.flush_tiny(s.fma(s.splat(c.w1), s.sub(grad, m0), m0));
        let v0 = s.load(v);
        let v1 = s.flush_tiny(s.fma(s.splat(c.w2), s.mul(grad, grad), s.mul(v0, s.splat(c.b2))));
        s.store(m, m1);
        s.store(v, v1);
        let denom = s.add(s.div(s.sqrt(v1), s.splat(c.bc2_sqrt)), s.splat(c.eps));
        s.store(p, s.fma(s.splat(-c.step_size), s.div(m1, denom), theta));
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
