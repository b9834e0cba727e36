//! The DQN's training step, hand-written for its shape: the target network's forward pass on the
//! next states, the Bellman targets, the online network's forward pass, the loss on the taken
//! actions and the gradients of every parameter, in one pass over preallocated buffers, on the
//! best [`Isa`](crate::simd::Isa) path.
//!
//! Layout: the batch lies in the SIMD lanes. Every activation is stored feature-major,
//! `[feature][lane]`, with the batch padded to a multiple of 16 lanes (padding lanes get a zero
//! loss gradient, so they change nothing). The weights are read in place from the flat parameter
//! vector (PyTorch's `[out, in]` row-major layout), one scalar broadcast at a time: `W · x` for
//! the forward pass and `Wᵀ · δ` for the backward pass differ only in the strides. The weight
//! and bias gradients `[dW | db] = δ · [x | 1]ᵀ` are the same product with δ's elements
//! broadcast and each layer's input copied batch-major (`[sample][feature]`, a 1 appended), so
//! no sum runs across lanes. Every sum has a fixed order (over inputs, or over samples, in
//! order): the same inputs on the same path give the same bits.

// Register blocks are indexed by row and column: index loops read better than iterator chains.
#![allow(clippy::needless_range_loop)]

use crate::dqn::{DqnLoss, DqnSample, N_ACTIONS, STATE_DIM};
use crate::simd::{Kernel, Simd};

/// One linear layer: its sizes and where its tensors lie in the flat parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Layer {
    /// Inputs.
    pub(crate) n_in: usize,
    /// Outputs.
    pub(crate) n_out: usize,
    /// Offset of the weight `[n_out, n_in]`.
    pub(crate) w: usize,
    /// Offset of the bias `[n_out]` (right after the weight).
    pub(crate) b: usize,
}

/// The MLP `STATE_DIM → hidden → hidden → hidden → N_ACTIONS` and its parameters' order
/// (PyTorch's: `net.0.weight`, `net.0.bias`, `net.2.weight`, …, `net.6.bias`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Shape {
    /// Width of the three hidden layers.
    pub(crate) hidden: usize,
}

impl Shape {
    /// The four layers, input first.
    pub(crate) fn layers(&self) -> [Layer; 4] {
        let h = self.hidden;
        let dims = [(STATE_DIM, h), (h, h), (h, h), (h, N_ACTIONS)];
        let mut at = 0;
        dims.map(|(n_in, n_out)| {
            let layer = Layer {
                n_in,
                n_out,
                w: at,
                b: at + n_out * n_in,
            };
            at += n_out * (n_in + 1);
            layer
        })
    }

    /// Number of parameters.
    pub(crate) fn len(&self) -> usize {
        let last = self.layers()[3];
        last.b + last.n_out
    }
}

/// Preallocated buffers for one batch, kept between steps (resized when the batch size changes;
/// a `Vec` keeps its capacity when it shrinks).
#[derive(Debug, Clone)]
pub(crate) struct Workspace {
    /// Padded batch width (a multiple of 16).
    lanes: usize,
    /// `[STATE_DIM][lanes]`: the states.
    x: Vec<f32>,
    /// `[STATE_DIM][lanes]`: the next states.
    x_next: Vec<f32>,
    /// `[hidden][lanes]` each: the three hidden layers' outputs (after ReLU), whose signs are
    /// ReLU's derivative.
    act: [Vec<f32>; 3],
    /// `[N_ACTIONS][lanes]`: the network's output, then (backward pass) the loss gradient by it.
    q: Vec<f32>,
    /// `[hidden][lanes]` each: the gradient by a hidden layer's pre-activation (two, alternating).
    delta: [Vec<f32>; 2],
    /// `[batch][width(l)]`, one per layer: the layer's input sample by sample (batch-major, the
    /// transpose of its feature-major input), then a 1 (the bias's "input"), then zeros up to
    /// [`row_width`].
    rows: [Vec<f32>; 4],
    /// `[n_out][width(l)]`: one layer's weight gradient (and bias gradient in column `n_in`).
    dw: Vec<f32>,
    /// The Bellman target of each sample.
    y: Vec<f32>,
    /// The gradient of every parameter (flat, [`Shape`]'s order).
    pub(crate) grads: Vec<f32>,
}

impl Workspace {
    /// Empty buffers for the network `shape` (they grow on first use).
    pub(crate) fn new(shape: Shape) -> Self {
        Self {
            lanes: 0,
            x: Vec::new(),
            x_next: Vec::new(),
            act: [Vec::new(), Vec::new(), Vec::new()],
            q: Vec::new(),
            delta: [Vec::new(), Vec::new()],
            rows: [Vec::new(), Vec::new(), Vec::new(), Vec::new()],
            dw: Vec::new(),
            y: Vec::new(),
            grads: vec![0.0; shape.len()],
        }
    }

    /// Sizes the buffers for `batch` samples and writes their states and next states into the
    /// lanes (padding lanes zero), the states also into the first layer's `rows`.
    fn fill(&mut self, shape: Shape, batch: &[DqnSample]) {
        let n = batch.len();
        let layers = shape.layers();
        if self.rows[0].len() != n * row_width(layers[0].n_in) {
            for (r, ly) in self.rows.iter_mut().zip(&layers) {
                let width = row_width(ly.n_in);
                r.clear();
                r.resize(n * width, 0.0);
                for b in 0..n {
                    r[b * width + ly.n_in] = 1.0;
                }
            }
            let dw = layers.iter().map(|l| l.n_out * row_width(l.n_in)).max();
            self.dw.resize(dw.unwrap_or(0), 0.0);
        }
        let width = row_width(STATE_DIM);
        for (row, s) in self.rows[0].chunks_exact_mut(width).zip(batch) {
            row[..STATE_DIM].copy_from_slice(&s.state);
        }
        let lanes = n.div_ceil(16).max(1) * 16;
        if lanes != self.lanes {
            self.lanes = lanes;
            let hl = shape.hidden * lanes;
            self.x.resize(STATE_DIM * lanes, 0.0);
            self.x_next.resize(STATE_DIM * lanes, 0.0);
            for a in &mut self.act {
                a.resize(hl, 0.0);
            }
            self.q.resize(N_ACTIONS * lanes, 0.0);
            for d in &mut self.delta {
                d.resize(hl, 0.0);
            }
        }
        self.y.resize(batch.len(), 0.0);
        for k in 0..STATE_DIM {
            let row = k * lanes..(k + 1) * lanes;
            let (x, xn) = (&mut self.x[row.clone()], &mut self.x_next[row]);
            for (b, s) in batch.iter().enumerate() {
                x[b] = s.state[k];
                xn[b] = s.next_state[k];
            }
            x[batch.len()..].fill(0.0);
            xn[batch.len()..].fill(0.0);
        }
    }
}

/// One training step's forward and backward pass: the loss of `batch` (returned) and the
/// gradient of every online parameter into `ws.grads`. The caller checks that the batch is not
/// empty and its actions are in range.
pub(crate) struct TrainStep<'a> {
    pub(crate) shape: Shape,
    /// The online network's parameters.
    pub(crate) online: &'a [f32],
    /// The parameters of the network the Bellman targets use.
    pub(crate) target: &'a [f32],
    pub(crate) batch: &'a [DqnSample],
    /// Discount γ.
    pub(crate) gamma: f32,
    /// Weight k of the anticipation term.
    pub(crate) k: f32,
    pub(crate) loss: DqnLoss,
    pub(crate) ws: &'a mut Workspace,
}

impl TrainStep<'_> {
    /// Runs the step on `isa`.
    pub(crate) fn run(self, isa: crate::simd::Isa) -> f32 {
        crate::simd::run(isa, self)
    }
}

impl Kernel for TrainStep<'_> {
    type Output = f32;

    #[inline(always)]
    fn run_with<S: Simd>(self, s: S) -> f32 {
        let TrainStep {
            shape,
            online,
            target,
            batch,
            gamma,
            k,
            loss,
            ws,
        } = self;
        assert!(online.len() == shape.len() && target.len() == shape.len());
        assert!(!batch.is_empty());
        ws.fill(shape, batch);
        let lanes = ws.lanes;
        // y = r + k·Cr + γ·max_a Q_target(s′, a), no gradient.
        forward(s, shape, target, &ws.x_next, &mut ws.act, &mut ws.q, lanes);
        for (b, (y, smp)) in ws.y.iter_mut().zip(batch).enumerate() {
            let max_next = (0..N_ACTIONS)
                .map(|a| ws.q[a * lanes + b])
                .fold(f32::NEG_INFINITY, f32::max);
            *y = smp.reward + k * smp.cr + gamma * max_next;
        }
        forward(s, shape, online, &ws.x, &mut ws.act, &mut ws.q, lanes);
        let loss = loss_gradient(ws, batch, loss);
        backward(s, shape, online, ws, batch.len());
        loss
    }
}

/// The forward pass of the network `p` over the lanes of `x`: the hidden outputs into `act`, the
/// Q-values into `q`.
#[inline(always)]
fn forward<S: Simd>(
    s: S,
    shape: Shape,
    p: &[f32],
    x: &[f32],
    act: &mut [Vec<f32>; 3],
    q: &mut [f32],
    lanes: usize,
) {
    let layers = shape.layers();
    for (l, ly) in layers.iter().enumerate() {
        let (input, out): (&[f32], &mut [f32]) = match l {
            0 => (x, &mut act[0]),
            3 => (&act[2], q),
            _ => {
                let (lo, hi) = act.split_at_mut(l);
                (&lo[l - 1], &mut hi[0])
            }
        };
        gemm(
            s,
            Mat {
                w: &p[ly.w..ly.b],
                row_stride: ly.n_in,
                col_stride: 1,
                rows: ly.n_out,
                cols: ly.n_in,
            },
            input,
            lanes,
            out,
            Some(&p[ly.b..ly.b + ly.n_out]),
            l < 3,
        );
    }
}

/// The loss over the real lanes (mean over the batch) and its gradient by the Q-values into
/// `ws.q`: non-zero only for each sample's taken action, zero on padding lanes. The gradients are
/// PyTorch's (`mse_loss_backward`: 2·d/n; `huber_loss_backward`: clamp(d, −1, 1)/n).
fn loss_gradient(ws: &mut Workspace, batch: &[DqnSample], loss: DqnLoss) -> f32 {
    let (lanes, n) = (ws.lanes, batch.len());
    let norm = match loss {
        DqnLoss::Mse => 2.0 / n as f32,
        DqnLoss::Huber => 1.0 / n as f32,
    };
    let mut sum = 0f64;
    for (b, (smp, y)) in batch.iter().zip(&ws.y).enumerate() {
        let d = ws.q[smp.action * lanes + b] - y;
        let (l, g) = match loss {
            DqnLoss::Mse => (d * d, d),
            DqnLoss::Huber if d.abs() < 1.0 => (0.5 * d * d, d),
            DqnLoss::Huber => (d.abs() - 0.5, d.clamp(-1.0, 1.0)),
        };
        sum += f64::from(l);
        for a in 0..N_ACTIONS {
            ws.q[a * lanes + b] = if a == smp.action { norm * g } else { 0.0 };
        }
    }
    for a in 0..N_ACTIONS {
        ws.q[a * lanes + n..(a + 1) * lanes].fill(0.0);
    }
    (sum / n as f64) as f32
}

/// The width of a layer's batch-major input rows: its `n_in` inputs and a 1, padded to a
/// multiple of 16.
fn row_width(n_in: usize) -> usize {
    (n_in + 1).div_ceil(16) * 16
}

/// Backpropagation from the loss gradient in `ws.q`: every parameter's gradient into `ws.grads`.
///
/// Per layer, from the last: the weight and bias gradients `[dW | db] = δ · [input | 1]ᵀ`, summed
/// over the samples in order (δ's elements broadcast, the batch-major input rows in vectors), then
/// δ of the layer below, `(Wᵀ · δ) ⊙ ReLU′`.
#[inline(always)]
fn backward<S: Simd>(s: S, shape: Shape, p: &[f32], ws: &mut Workspace, n: usize) {
    let lanes = ws.lanes;
    let layers = shape.layers();
    for l in 1..4 {
        transpose_into(&ws.act[l - 1], lanes, n, layers[l].n_in, &mut ws.rows[l]);
    }
    for l in (0..4).rev() {
        let ly = layers[l];
        let width = row_width(ly.n_in);
        let (d0, d1) = ws.delta.split_at_mut(1);
        let (delta, below): (&[f32], &mut [f32]) = match l {
            3 => (&ws.q, &mut d0[0]),
            2 => (&d0[0], &mut d1[0]),
            1 => (&d1[0], &mut d0[0]),
            _ => (&d0[0], &mut d1[0]),
        };
        gemm(
            s,
            Mat {
                w: delta,
                row_stride: lanes,
                col_stride: 1,
                rows: ly.n_out,
                cols: n,
            },
            &ws.rows[l],
            width,
            &mut ws.dw,
            None,
            false,
        );
        for j in 0..ly.n_out {
            let row = &ws.dw[j * width..(j + 1) * width];
            ws.grads[ly.w + j * ly.n_in..ly.w + (j + 1) * ly.n_in].copy_from_slice(&row[..ly.n_in]);
            ws.grads[ly.b + j] = row[ly.n_in];
        }
        if l > 0 {
            gemm(
                s,
                Mat {
                    w: &p[ly.w..ly.b],
                    row_stride: 1,
                    col_stride: ly.n_in,
                    rows: ly.n_in,
                    cols: ly.n_out,
                },
                delta,
                lanes,
                below,
                None,
                false,
            );
            let input = &ws.act[l - 1];
            relu_mask(&mut below[..ly.n_in * lanes], &input[..ly.n_in * lanes]);
        }
    }
}

/// `rows[b·width + i] = a[i·lanes + b]` for the first `n` lanes and `n_in` features: a
/// feature-major activation as batch-major rows (the rest of each row is left alone).
#[inline(always)]
fn transpose_into(a: &[f32], lanes: usize, n: usize, n_in: usize, rows: &mut [f32]) {
    let width = row_width(n_in);
    assert!(a.len() >= n_in * lanes && rows.len() >= n * width && n <= lanes);
    for i in 0..n_in {
        let src = &a[i * lanes..i * lanes + n];
        for (b, x) in src.iter().enumerate() {
            // SAFETY: b < n and i < n_in < width, so b·width + i < n·width ≤ rows.len().
            unsafe { *rows.get_unchecked_mut(b * width + i) = *x };
        }
    }
}

/// `d = 0` where `a ≤ 0` (PyTorch's ReLU backward: the gradient passes where the output is
/// positive). A plain loop the compiler vectorises (a compare and a blend).
#[inline(always)]
fn relu_mask(d: &mut [f32], a: &[f32]) {
    for (d, a) in d.iter_mut().zip(a) {
        *d = if *a > 0.0 { *d } else { 0.0 };
    }
}

/// A matrix read in place: element `(r, c)` is `w[r·row_stride + c·col_stride]`.
#[derive(Clone, Copy)]
struct Mat<'a> {
    w: &'a [f32],
    row_stride: usize,
    col_stride: usize,
    rows: usize,
    cols: usize,
}

/// `out[r][lane] = bias_r + Σ_{c < cols} m(r, c) · v[c][lane]` (rows of `lanes`, a multiple of
/// 16; bias 0 without `bias`), then `max(·, 0)` with `relu`: the matrix elements broadcast, the
/// lanes in vectors, blocks of rows sharing each load of `v`. Sums run over c in order.
#[inline(always)]
fn gemm<S: Simd>(
    s: S,
    m: Mat<'_>,
    v: &[f32],
    lanes: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    relu: bool,
) {
    assert!(lanes.is_multiple_of(16));
    assert!(
        m.rows == 0
            || m.cols == 0
            || (m.rows - 1) * m.row_stride + (m.cols - 1) * m.col_stride < m.w.len()
    );
    assert!(v.len() >= m.cols * lanes && out.len() >= m.rows * lanes);
    assert!(bias.is_none_or(|b| b.len() >= m.rows));
    let mut r = 0;
    while r < m.rows {
        let left = m.rows - r;
        // SAFETY: the asserts above bound every index the blocks touch.
        unsafe {
            if S::WIDE && left >= 5 {
                gemm_rows::<S, 5>(s, m, r, v, lanes, out, bias, relu);
                r += 5;
            } else if left >= 2 {
                gemm_rows::<S, 2>(s, m, r, v, lanes, out, bias, relu);
                r += 2;
            } else {
                gemm_rows::<S, 1>(s, m, r, v, lanes, out, bias, relu);
                r += 1;
            }
        }
    }
}

/// Rows `r0..r0 + R` of [`gemm`], every lane: 32 lanes at a time, then 16.
///
/// # Safety
/// Those rows of `m`, `out`, and rows `0..m.cols` of `v`, all in bounds (`lanes` wide).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_rows<S: Simd, const R: usize>(
    s: S,
    m: Mat<'_>,
    r0: usize,
    v: &[f32],
    lanes: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    relu: bool,
) {
    let mut c = 0;
    while c < lanes {
        if lanes - c >= 32 {
            gemm_block::<S, R, 2>(s, m, r0, c, v, lanes, out, bias, relu);
            c += 32;
        } else {
            gemm_block::<S, R, 1>(s, m, r0, c, v, lanes, out, bias, relu);
            c += 16;
        }
    }
}

/// `R` rows × `C` vectors of lanes of [`gemm`], from row `r0` and lane `c0`.
///
/// # Safety
/// As [`gemm_rows`], with lanes `c0..c0 + 16·C` within `lanes`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_block<S: Simd, const R: usize, const C: usize>(
    s: S,
    m: Mat<'_>,
    r0: usize,
    c0: usize,
    v: &[f32],
    lanes: usize,
    out: &mut [f32],
    bias: Option<&[f32]>,
    relu: bool,
) {
    unsafe {
        let wp = m.w.as_ptr().add(r0 * m.row_stride);
        let vp = v.as_ptr().add(c0);
        let op = out.as_mut_ptr().add(r0 * lanes + c0);
        let mut acc = [[s.splat(0.0); C]; R];
        if let Some(b) = bias {
            for r in 0..R {
                acc[r] = [s.splat(*b.get_unchecked(r0 + r)); C];
            }
        }
        for k in 0..m.cols {
            let mut vk = [s.splat(0.0); C];
            for c in 0..C {
                vk[c] = s.load(vp.add(k * lanes + 16 * c));
            }
            for r in 0..R {
                let w = s.splat(*wp.add(r * m.row_stride + k * m.col_stride));
                for c in 0..C {
                    acc[r][c] = s.fma(w, vk[c], acc[r][c]);
                }
            }
        }
        let zero = s.splat(0.0);
        for r in 0..R {
            for c in 0..C {
                let a = if relu {
                    s.max(acc[r][c], zero)
                } else {
                    acc[r][c]
                };
                s.store(op.add(r * lanes + 16 * c), a);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::simd::Isa;

    /// Q(x, ·) in f64 (the reference forward pass).
    fn q_f64(shape: Shape, p: &[f64], x: &[f32; STATE_DIM]) -> Vec<f64> {
        let mut h: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
        for (l, ly) in shape.layers().iter().enumerate() {
            h = (0..ly.n_out)
                .map(|j| {
                    let row = &p[ly.w + j * ly.n_in..ly.w + (j + 1) * ly.n_in];
                    let z = p[ly.b + j] + row.iter().zip(&h).map(|(w, v)| w * v).sum::<f64>();
                    if l < 3 {
                        z.max(0.0)
                    } else {
                        z
                    }
                })
                .collect();
        }
        h
    }

    /// The loss in f64 with the Bellman targets `y` held fixed.
    fn loss_f64(shape: Shape, p: &[f64], batch: &[DqnSample], y: &[f64], loss: DqnLoss) -> f64 {
        let sum: f64 = batch
            .iter()
            .zip(y)
            .map(|(s, y)| {
                let d = q_f64(shape, p, &s.state)[s.action] - y;
                match loss {
                    DqnLoss::Mse => d * d,
                    DqnLoss::Huber if d.abs() < 1.0 => 0.5 * d * d,
                    DqnLoss::Huber => d.abs() - 0.5,
                }
            })
            .sum();
        sum / batch.len() as f64
    }

    fn random_batch(rng: &mut ChaCha8Rng, n: usize) -> Vec<DqnSample> {
        (0..n)
            .map(|_| DqnSample {
                state: std::array::from_fn(|_| rng.random_range(-1.0..1.0)),
                action: rng.random_range(0..N_ACTIONS),
                reward: rng.random_range(-3.0..3.0),
                cr: rng.random_range(-0.5..0.5),
                next_state: std::array::from_fn(|_| rng.random_range(-1.0..1.0)),
            })
            .collect()
    }

    /// The hand-written gradient equals central differences of an f64 forward pass, for both
    /// losses, batches that fill 16 lanes partly and 32 + 16 lanes, a hidden width that is not
    /// a multiple of 16, and every available instruction-set path.
    #[test]
    fn gradient_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (hidden, n) in [(9, 5), (50, 37), (16, 1)] {
            let shape = Shape { hidden };
            let online: Vec<f32> = (0..shape.len())
                .map(|_| rng.random_range(-0.6..0.6))
                .collect();
            let target: Vec<f32> = (0..shape.len())
                .map(|_| rng.random_range(-0.6..0.6))
                .collect();
            let batch = random_batch(&mut rng, n);
            let (gamma, k) = (0.9f32, 0.7f32);
            let t64: Vec<f64> = target.iter().map(|&v| f64::from(v)).collect();
            let y: Vec<f64> = batch
                .iter()
                .map(|s| {
                    let max = q_f64(shape, &t64, &s.next_state)
                        .into_iter()
                        .fold(f64::NEG_INFINITY, f64::max);
                    f64::from(s.reward) + f64::from(k) * f64::from(s.cr) + f64::from(gamma) * max
                })
                .collect();
            for loss in [DqnLoss::Mse, DqnLoss::Huber] {
                let mut p64: Vec<f64> = online.iter().map(|&v| f64::from(v)).collect();
                let want_loss = loss_f64(shape, &p64, &batch, &y, loss);
                let eps = 1e-6;
                let fd: Vec<f64> = (0..p64.len())
                    .map(|i| {
                        let v = p64[i];
                        p64[i] = v + eps;
                        let up = loss_f64(shape, &p64, &batch, &y, loss);
                        p64[i] = v - eps;
                        let down = loss_f64(shape, &p64, &batch, &y, loss);
                        p64[i] = v;
                        (up - down) / (2.0 * eps)
                    })
                    .collect();
                let huber_both = batch.iter().zip(&y).fold((false, false), |(a, b), (s, y)| {
                    let d = (q_f64(shape, &p64, &s.state)[s.action] - y).abs();
                    (a || d < 1.0, b || d > 1.0)
                });
                assert!(n < 5 || huber_both == (true, true), "both Huber regimes");
                for isa in Isa::ALL.into_iter().filter(|i| i.is_available()) {
                    let mut ws = Workspace::new(shape);
                    let got_loss = TrainStep {
                        shape,
                        online: &online,
                        target: &target,
                        batch: &batch,
                        gamma,
                        k,
                        loss,
                        ws: &mut ws,
                    }
                    .run(isa);
                    let what = format!("hidden {hidden}, batch {n}, {loss:?}, {}", isa.name());
                    let dl = (f64::from(got_loss) - want_loss).abs();
                    assert!(
                        dl <= 1e-5 * want_loss.max(1.0),
                        "{what}: loss {got_loss} vs {want_loss}"
                    );
                    let mut worst = 0f64;
                    for (i, (g, f)) in ws.grads.iter().zip(&fd).enumerate() {
                        let err = (f64::from(*g) - f).abs() / (1.0 + f.abs());
                        assert!(err < 1e-5, "{what}: parameter {i}: {g} vs {f}");
                        worst = worst.max(err);
                    }
                    eprintln!("{what}: worst gradient error {worst:e}");
                }
            }
        }
    }

    /// What a reused workspace holds from a larger batch changes nothing: the same batch gives
    /// the same loss and gradient bits in a fresh workspace and in one used before.
    #[test]
    fn a_reused_workspace_gives_the_same_bits() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let shape = Shape { hidden: 50 };
        let p: Vec<f32> = (0..shape.len())
            .map(|_| rng.random_range(-0.3..0.3))
            .collect();
        let small = random_batch(&mut rng, 7);
        let large = random_batch(&mut rng, 40);
        let run = |ws: &mut Workspace, batch: &[DqnSample]| {
            let loss = TrainStep {
                shape,
                online: &p,
                target: &p,
                batch,
                gamma: 0.9,
                k: 1.0,
                loss: DqnLoss::Huber,
                ws,
            }
            .run(Isa::detect());
            (
                loss.to_bits(),
                ws.grads.iter().map(|g| g.to_bits()).collect::<Vec<_>>(),
            )
        };
        let fresh = run(&mut Workspace::new(shape), &small);
        let mut ws = Workspace::new(shape);
        run(&mut ws, &large);
        assert_eq!(run(&mut ws, &small), fresh);
        assert_eq!(run(&mut ws, &small), fresh);
    }
}
