//! The LSTM predictor's inference of one window, gates in the SIMD lanes: per step the four
//! gates of every unit are one vector-times-matrix product over `[x_t; h_{t−1}]` with the
//! weights stored transposed (`[K + H][4 · Hp]`, each gate padded to `Hp`, a multiple of 16), so
//! one input value broadcast multiplies 16 gates at a time. Padding units have zero weights and
//! biases: their h stays 0 and changes nothing.

// Register blocks are indexed by vector: index loops read better than iterator chains.
#![allow(clippy::needless_range_loop)]

use crate::lstm_kernels::Shape;
use crate::simd::{self, Isa, Kernel, Simd};

/// One layer's transposed weights.
#[derive(Debug, Clone, PartialEq)]
struct Layer {
    /// Inputs (`K`).
    n_in: usize,
    /// `[K + H][4 · Hp]`: row k holds input k's weight for gate block q, unit j at `q · Hp + j`.
    wt: Vec<f32>,
    /// `[4 · Hp]`: `b_ih + b_hh`, padded.
    bias: Vec<f32>,
}

/// The inference copy of the weights, rebuilt after training.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct InferNet {
    hidden: usize,
    /// The hidden width rounded up to 16.
    hp: usize,
    n_out: usize,
    layers: Vec<Layer>,
    /// `[n_out][H]`.
    head_w: Vec<f32>,
    head_b: Vec<f32>,
    isa: Isa,
}

impl InferNet {
    /// From the flat parameters (PyTorch's order, [`Shape`]), running on `isa`.
    pub(crate) fn new(shape: &Shape, params: &[f32], isa: Isa) -> Self {
        let h = shape.hidden;
        let hp = h.next_multiple_of(16);
        let layers = (0..shape.layers)
            .map(|l| {
                let k = shape.layer_in(l);
                let kz = k + h;
                let [w_ih, w_hh, b_ih, b_hh] = shape.layer_tensors(l);
                let mut wt = vec![0f32; kz * 4 * hp];
                let mut bias = vec![0f32; 4 * hp];
                for q in 0..4 {
                    for j in 0..h {
                        let g = q * h + j;
                        let col = q * hp + j;
                        for c in 0..k {
                            wt[c * 4 * hp + col] = params[w_ih + g * k + c];
                        }
                        for c in 0..h {
                            wt[(k + c) * 4 * hp + col] = params[w_hh + g * h + c];
                        }
                        bias[col] = params[b_ih + g] + params[b_hh + g];
                    }
                }
                Layer { n_in: k, wt, bias }
            })
            .collect();
        let o = shape.head_offset();
        Self {
            hidden: h,
            hp,
            n_out: shape.n_out,
            layers,
            head_w: params[o..o + shape.n_out * h].to_vec(),
            head_b: params[o + shape.n_out * h..shape.len()].to_vec(),
            isa,
        }
    }

    /// The forward pass of one sequence (`xs` is `steps × n_in`, standardised) in eval mode:
    /// the head's outputs into `out`.
    pub(crate) fn forward(&self, xs: &[f32], steps: usize, out: &mut [f32]) {
        simd::run(
            self.isa,
            Forward {
                net: self,
                xs,
                steps,
                out,
            },
        );
    }
}

struct Forward<'a> {
    net: &'a InferNet,
    xs: &'a [f32],
    steps: usize,
    out: &'a mut [f32],
}

impl Kernel for Forward<'_> {
    type Output = ();

    #[inline(always)]
    fn run_with<S: Simd>(self, s: S) {
        let Forward {
            net,
            xs,
            steps,
            out,
        } = self;
        let (h, hp) = (net.hidden, net.hp);
        let g = 4 * hp;
        let n_in0 = net.layers.first().map_or(0, |l| l.n_in);
        assert!(xs.len() >= steps * n_in0 && out.len() >= net.n_out && steps > 0);
        // Layer inputs, `steps × K`, and outputs, `steps × H` (unpadded, row-major).
        let mut input: Vec<f32> = xs[..steps * n_in0].to_vec();
        let mut hs = vec![0f32; steps * h];
        let mut pre = vec![0f32; g];
        let mut c = vec![0f32; hp];
        let mut hcur = vec![0f32; hp];
        let kmax = net.layers.iter().map(|l| l.n_in).max().unwrap_or(0);
        let mut z = vec![0f32; kmax + h];
        for layer in &net.layers {
            let (k, kz) = (layer.n_in, layer.n_in + h);
            c.fill(0.0);
            hcur.fill(0.0);
            for t in 0..steps {
                pre.copy_from_slice(&layer.bias);
                // pre += Σ_c z_c · Wᵀ[c] with z = [x_t; h_{t−1}] (h is zero at t = 0).
                z[..k].copy_from_slice(&input[t * k..(t + 1) * k]);
                z[k..kz].copy_from_slice(&hcur[..h]);
                let rows = if t == 0 { k } else { kz };
                let mut vb = 0;
                while vb < g {
                    if g - vb >= 128 {
                        accumulate::<S, 8>(s, &layer.wt, g, vb, &z[..rows], &mut pre);
                        vb += 128;
                    } else {
                        accumulate::<S, 1>(s, &layer.wt, g, vb, &z[..rows], &mut pre);
                        vb += 16;
                    }
                }
                for j in (0..hp).step_by(16) {
                    // SAFETY: j + 16 ≤ hp; pre holds 4 · hp, c and hcur hp floats.
                    unsafe {
                        let p = pre.as_ptr();
                        let i = s.sigmoid(s.load(p.add(j)));
                        let f = s.sigmoid(s.load(p.add(hp + j)));
                        let gg = s.tanh(s.load(p.add(2 * hp + j)));
                        let o = s.sigmoid(s.load(p.add(3 * hp + j)));
                        let cn = s.fma(f, s.load(c.as_ptr().add(j)), s.mul(i, gg));
                        s.store(c.as_mut_ptr().add(j), cn);
                        s.store(hcur.as_mut_ptr().add(j), s.mul(o, s.tanh(cn)));
                    }
                }
                hs[t * h..(t + 1) * h].copy_from_slice(&hcur[..h]);
            }
            std::mem::swap(&mut input, &mut hs);
            hs.resize(steps * h, 0.0);
        }
        // `input` now holds the last layer's outputs.
        let last = &input[(steps - 1) * h..steps * h];
        for (o, dst) in out.iter_mut().take(net.n_out).enumerate() {
            let w = &net.head_w[o * h..(o + 1) * h];
            *dst = crate::fast::dot(w, last) + net.head_b[o];
        }
    }
}

/// `pre[vb..vb + 16·NV] += Σ_r z[r] · wt[r · ld + vb ..][.. 16·NV]`: NV vectors of gates stay
/// in registers over the rows.
#[inline(always)]
fn accumulate<S: Simd, const NV: usize>(
    s: S,
    wt: &[f32],
    ld: usize,
    vb: usize,
    z: &[f32],
    pre: &mut [f32],
) {
    let width = 16 * NV;
    assert!(vb + width <= ld && ld <= pre.len());
    assert!(z.is_empty() || wt.len() >= (z.len() - 1) * ld + vb + width);
    let mut acc = [s.splat(0.0); NV];
    // SAFETY: every load and store is within the bounds asserted above.
    unsafe {
        for v in 0..NV {
            acc[v] = s.load(pre.as_ptr().add(vb + 16 * v));
        }
        for (r, &zr) in z.iter().enumerate() {
            let zr = s.splat(zr);
            let row = wt.as_ptr().add(r * ld + vb);
            for v in 0..NV {
                acc[v] = s.fma(zr, s.load(row.add(16 * v)), acc[v]);
            }
        }
        for v in 0..NV {
            s.store(pre.as_mut_ptr().add(vb + 16 * v), acc[v]);
        }
    }
}
