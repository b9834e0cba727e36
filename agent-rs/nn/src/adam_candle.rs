//! The candle-Var Adam the candle-trained networks still use (to be removed with candle).

use candle_core::{backprop::GradStore, Tensor, Var};

use crate::adam::AdamConfig;
use candle_nn::Optimizer;

#[derive(Debug)]
struct Slot {
    var: Var,
    m: Vec<f32>,
    v: Vec<f32>,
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
/// One deviation, far below f32 resolution of any update: subnormal moments are flushed to zero.
///
/// The moments live in plain `Vec<f32>`s and the update runs as one loop per parameter, which is
/// much cheaper than a dozen candle ops per tensor at these sizes. Parameters without a gradient
/// in the [`GradStore`] are left alone (their moments too), as in PyTorch.
#[derive(Debug)]
pub struct Adam {
    slots: Vec<Slot>,
    config: AdamConfig,
    t: u64,
}

impl Adam {
    /// The number of steps taken so far (the `t` of the bias corrections).
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The hyper-parameters.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// Forgets the moments and the step count (e.g. after loading new weights).
    pub fn reset(&mut self) {
        self.t = 0;
        for s in &mut self.slots {
            s.m.iter_mut().for_each(|x| *x = 0.0);
            s.v.iter_mut().for_each(|x| *x = 0.0);
        }
    }
}

impl Optimizer for Adam {
    type Config = AdamConfig;

    fn new(vars: Vec<Var>, config: AdamConfig) -> candle_core::Result<Self> {
        let slots = vars
            .into_iter()
            .filter(|v| v.dtype().is_float())
            .map(|var| {
                let n = var.elem_count();
                Slot {
                    var,
                    m: vec![0.0; n],
                    v: vec![0.0; n],
                }
            })
            .collect();
        Ok(Self {
            slots,
            config,
            t: 0,
        })
    }

    fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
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
        for slot in &mut self.slots {
            let Some(grad) = grads.get(slot.var.as_tensor()) else {
                continue;
            };
            let g = grad.flatten_all()?.to_vec1::<f32>()?;
            let mut p = slot.var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
            for (((p, g), m), v) in p
                .iter_mut()
                .zip(g)
                .zip(slot.m.iter_mut())
                .zip(slot.v.iter_mut())
            {
                let g = if wd != 0.0 { g + wd * *p } else { g };
                *m += w1 * (g - *m);
                *v = *v * b2 + w2 * g * g;
                // Flush subnormal moments to zero: a parameter whose gradient stays exactly zero
                // (a dead ReLU unit) otherwise decays into subnormals, which are ~100× slower
                // to compute with; the effect on θ is below 1e-30.
                if m.abs() < f32::MIN_POSITIVE {
                    *m = 0.0;
                }
                if *v < f32::MIN_POSITIVE {
                    *v = 0.0;
                }
                let denom = v.sqrt() / bc2_sqrt + eps;
                *p += -step_size * (*m / denom);
            }
            let shape = slot.var.shape().clone();
            slot.var
                .set(&Tensor::from_vec(p, shape, slot.var.device())?)?;
        }
        Ok(())
    }

    fn learning_rate(&self) -> f64 {
        self.config.lr
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.config.lr = lr;
    }
}
