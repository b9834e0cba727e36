//! The LSTM predictor's training step, fused and written for its shape: forward with dropout,
//! the loss, backpropagation through time and the gradients, in one pass over preallocated
//! buffers, on the best [`Isa`](crate::simd::Isa) path.
//!
//! Layout: the batch lies in the SIMD lanes. Every activation is stored feature-major,
//! `[feature][lane]`, with the batch padded to a multiple of [`CHUNK`] lanes (padding lanes
//! carry zero targets' gradients, so they change nothing). Per layer and step the input and the
//! previous hidden state are one vector `z = [x_t; h_{t−1}]` and the four gates one matrix
//! product `W_z · z` with `W_z = [W_ih | W_hh]` (gates packed, rows i, f, g, o as PyTorch's);
//! the backward pass multiplies by `W_zᵀ`, transposed once per optimiser step ([`Packed`]).
//! The weight gradients are one product per layer over all steps and lanes
//! (`dW_z = Σ_t dpre_t · z_tᵀ`), summed in a fixed order: the same inputs give the same bits.

// Register blocks are indexed by row and column: index loops read better than iterator chains.
#![allow(clippy::needless_range_loop)]

use crate::simd::{Kernel, Simd};

/// Batch lanes per chunk: two 16-lane vectors.
pub(crate) const CHUNK: usize = 32;

/// The architecture and where each tensor lies in the flat parameter vector (PyTorch's order:
/// per layer `weight_ih`, `weight_hh`, `bias_ih`, `bias_hh`, then `head.weight`, `head.bias`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Shape {
    /// Inputs of the first layer.
    pub(crate) n_in: usize,
    /// Hidden width of every layer.
    pub(crate) hidden: usize,
    /// Stacked layers.
    pub(crate) layers: usize,
    /// Outputs of the head.
    pub(crate) n_out: usize,
}

impl Shape {
    /// Inputs of layer `l`.
    pub(crate) fn layer_in(&self, l: usize) -> usize {
        if l == 0 {
            self.n_in
        } else {
            self.hidden
        }
    }

    /// Parameters of layer `l`.
    fn layer_len(&self, l: usize) -> usize {
        let g = 4 * self.hidden;
        g * self.layer_in(l) + g * self.hidden + 2 * g
    }

    /// Offset of layer `l`'s `weight_ih` (then `weight_hh`, `bias_ih`, `bias_hh` follow).
    pub(crate) fn layer_offset(&self, l: usize) -> usize {
        (0..l).map(|k| self.layer_len(k)).sum()
    }

    /// Offsets of layer `l`'s four tensors.
    pub(crate) fn layer_tensors(&self, l: usize) -> [usize; 4] {
        let g = 4 * self.hidden;
        let w_ih = self.layer_offset(l);
        let w_hh = w_ih + g * self.layer_in(l);
        let b_ih = w_hh + g * self.hidden;
        [w_ih, w_hh, b_ih, b_ih + g]
    }

    /// Offset of `head.weight` (`head.bias` follows).
    pub(crate) fn head_offset(&self) -> usize {
        self.layer_offset(self.layers)
    }

    /// Number of parameters.
    pub(crate) fn len(&self) -> usize {
        self.head_offset() + self.n_out * self.hidden + self.n_out
    }
}

/// One layer's weights as the kernels read them.
#[derive(Debug, Clone)]
struct PackedLayer {
    /// Inputs (`K`).
    n_in: usize,
    /// `[4H][K + H]`: row g is `[W_ih[g] | W_hh[g]]`.
    wz: Vec<f32>,
    /// `[K + H][4H]`: the transpose of `wz`.
    wzt: Vec<f32>,
    /// `b_ih + b_hh`, `[4H]`.
    bias: Vec<f32>,
}

/// The weights in the kernels' layout, rebuilt from the flat parameters after every update.
#[derive(Debug, Clone)]
pub(crate) struct Packed {
    shape: Shape,
    layers: Vec<PackedLayer>,
    /// `[n_out][H]`.
    head_w: Vec<f32>,
    /// `[H][n_out]`.
    head_wt: Vec<f32>,
    /// `[n_out]`.
    head_b: Vec<f32>,
}

impl Packed {
    /// Packs `params` (of `shape.len()` values).
    pub(crate) fn new(shape: Shape, params: &[f32]) -> Self {
        debug_assert_eq!(params.len(), shape.len());
        let (h, g4) = (shape.hidden, 4 * shape.hidden);
        let layers = (0..shape.layers)
            .map(|l| {
                let k = shape.layer_in(l);
                let kz = k + h;
                let [w_ih, w_hh, b_ih, b_hh] = shape.layer_tensors(l);
                let mut wz = vec![0f32; g4 * kz];
                let mut wzt = vec![0f32; kz * g4];
                for g in 0..g4 {
                    for c in 0..kz {
                        let w = if c < k {
                            params[w_ih + g * k + c]
                        } else {
                            params[w_hh + g * h + (c - k)]
                        };
                        wz[g * kz + c] = w;
                        wzt[c * g4 + g] = w;
                    }
                }
                let bias = (0..g4)
                    .map(|g| params[b_ih + g] + params[b_hh + g])
                    .collect();
                PackedLayer {
                    n_in: k,
                    wz,
                    wzt,
                    bias,
                }
            })
            .collect();
        let o = shape.head_offset();
        let head_w = params[o..o + shape.n_out * h].to_vec();
        let mut head_wt = vec![0f32; h * shape.n_out];
        for r in 0..shape.n_out {
            for j in 0..h {
                head_wt[j * shape.n_out + r] = head_w[r * h + j];
            }
        }
        let head_b = params[o + shape.n_out * h..shape.len()].to_vec();
        Self {
            shape,
            layers,
            head_w,
            head_wt,
            head_b,
        }
    }
}

/// One layer's activations over a batch, for the backward pass.
#[derive(Debug, Clone)]
struct LayerWork {
    /// `[T][K + H][lanes]`: `z_t = [x_t; h_{t−1}]` (the `h` part of step 0 stays zero).
    z: Vec<f32>,
    /// `[T][4H][lanes]`: the gates after their activations (i, f, g, o).
    a: Vec<f32>,
    /// `[T][H][lanes]`: the cell state.
    c: Vec<f32>,
    /// `[T][H][lanes]`: tanh of the cell state.
    tc: Vec<f32>,
    /// `[T][H][lanes]`: the hidden state (the layer's output).
    h: Vec<f32>,
    /// `[T][4H][lanes]`: the gradient of the loss by the gates' pre-activations.
    dpre: Vec<f32>,
    /// `[T][H][lanes]`: the dropout multipliers on this layer's output (0 or 1/(1 − p)); empty for
    /// the last layer or without dropout.
    mask: Vec<f32>,
}

/// Preallocated buffers for batches of up to `lanes` windows of `steps` steps.
#[derive(Debug, Clone)]
pub(crate) struct Workspace {
    shape: Shape,
    /// Padded batch width (a multiple of [`CHUNK`]).
    lanes: usize,
    steps: usize,
    layers: Vec<LayerWork>,
    /// `[n_out][lanes]`: the network's output (standardised targets).
    pub(crate) out: Vec<f32>,
    /// `[n_out][lanes]`: the targets (standardised), then the loss gradient.
    pub(crate) dy: Vec<f32>,
    /// `[H][lanes]` each: the running gradients by h and c, and the gradient from above.
    dh: Vec<f32>,
    dc: Vec<f32>,
    /// `[K + H][lanes]`: `W_zᵀ · dpre_t`.
    dz: Vec<f32>,
    /// `[T][H][lanes]`: the gradient by the layer's output coming from the layer above.
    below: Vec<f32>,
    /// `[4H][K + H]`: one layer's weight gradient.
    dwz: Vec<f32>,
    /// The gradient of every parameter (flat, [`Shape`]'s order).
    pub(crate) grads: Vec<f32>,
}

impl Workspace {
    /// Buffers for `batch` windows (padded up to a multiple of [`CHUNK`]) of `steps` steps.
    pub(crate) fn new(shape: Shape, batch: usize, steps: usize) -> Self {
        let lanes = batch.div_ceil(CHUNK).max(1) * CHUNK;
        let (h, g4) = (shape.hidden, 4 * shape.hidden);
        let kmax = (0..shape.layers)
            .map(|l| shape.layer_in(l))
            .max()
            .unwrap_or(0);
        let layers = (0..shape.layers)
            .map(|l| {
                let kz = shape.layer_in(l) + h;
                LayerWork {
                    z: vec![0.0; steps * kz * lanes],
                    a: vec![0.0; steps * g4 * lanes],
                    c: vec![0.0; steps * h * lanes],
                    tc: vec![0.0; steps * h * lanes],
                    h: vec![0.0; steps * h * lanes],
                    dpre: vec![0.0; steps * g4 * lanes],
                    mask: Vec::new(),
                }
            })
            .collect();
        Self {
            shape,
            lanes,
            steps,
            layers,
            out: vec![0.0; shape.n_out * lanes],
            dy: vec![0.0; shape.n_out * lanes],
            dh: vec![0.0; h * lanes],
            dc: vec![0.0; h * lanes],
            dz: vec![0.0; (kmax + h) * lanes],
            below: vec![0.0; steps * h * lanes],
            dwz: vec![0.0; g4 * (kmax + h)],
            grads: vec![0.0; shape.len()],
        }
    }

    /// Padded batch width.
    pub(crate) fn lanes(&self) -> usize {
        self.lanes
    }

    /// Steps per window.
    pub(crate) fn steps(&self) -> usize {
        self.steps
    }

    /// Sets input `k` of step `t` of lane `b` (standardised).
    #[inline]
    pub(crate) fn set_input(&mut self, t: usize, k: usize, b: usize, x: f32) {
        let kz = self.shape.n_in + self.shape.hidden;
        self.layers[0].z[(t * kz + k) * self.lanes + b] = x;
    }

    /// Zeroes the inputs of lanes `from..` (padding).
    pub(crate) fn clear_lanes_from(&mut self, from: usize) {
        let kz = self.shape.n_in + self.shape.hidden;
        for t in 0..self.steps {
            for k in 0..self.shape.n_in {
                let row = (t * kz + k) * self.lanes;
                self.layers[0].z[row + from..row + self.lanes].fill(0.0);
            }
        }
    }

    /// The dropout multipliers of layer `l`'s output (`[T][H][lanes]`), allocated on first use.
    pub(crate) fn mask_mut(&mut self, l: usize) -> &mut Vec<f32> {
        let n = self.steps * self.shape.hidden * self.lanes;
        let m = &mut self.layers[l].mask;
        if m.len() != n {
            *m = vec![0.0; n];
        }
        m
    }

    /// Forgets the dropout masks (eval mode).
    pub(crate) fn clear_masks(&mut self) {
        for l in &mut self.layers {
            l.mask.clear();
        }
    }
}

/// The forward pass (and, with `backward`, the loss and the gradients) of one batch of
/// `batch` windows already in the workspace (inputs by [`Workspace::set_input`], targets in
/// `dy`). Returns the mean squared error over the real lanes (0 without `backward`).
pub(crate) struct Step<'a> {
    pub(crate) packed: &'a Packed,
    pub(crate) ws: &'a mut Workspace,
    /// Real windows (the rest of the lanes is padding).
    pub(crate) batch: usize,
    /// Whether to compute the loss and the gradients into `ws.grads`.
    pub(crate) backward: bool,
}

impl Kernel for Step<'_> {
    type Output = f64;

    #[inline(always)]
    fn run_with<S: Simd>(self, s: S) -> f64 {
        let Step {
            packed,
            ws,
            batch,
            backward,
        } = self;
        forward(s, packed, ws);
        if backward {
            let loss = loss_gradient(ws, batch);
            backprop(s, packed, ws);
            loss
        } else {
            0.0
        }
    }
}

/// How [`gemm`] starts its sums.
#[derive(Clone, Copy)]
enum Init<'a> {
    /// From zero.
    Zero,
    /// From `bias[r]` for row r.
    Bias(&'a [f32]),
}

/// `out[r][lane] = init_r + Σ_{k < kdim} w[r·ldw + k] · v[k][lane]` for `rows` rows and every
/// lane of `lanes` (row strides `lanes`): the weights broadcast, the lanes in vectors, blocks of
/// rows sharing each load of `v`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gemm<S: Simd>(
    s: S,
    w: &[f32],
    ldw: usize,
    rows: usize,
    kdim: usize,
    v: &[f32],
    lanes: usize,
    out: &mut [f32],
    init: Init<'_>,
) {
    assert!(kdim <= ldw || rows <= 1);
    assert!(rows == 0 || w.len() >= (rows - 1) * ldw + kdim);
    assert!(v.len() >= kdim * lanes && out.len() >= rows * lanes);
    if let Init::Bias(b) = init {
        assert!(b.len() >= rows);
    }
    let wide = S::WIDE;
    let mut r = 0;
    while r < rows {
        let left = rows - r;
        // SAFETY: the asserts above bound every index the blocks touch.
        unsafe {
            if wide && left >= 4 {
                gemm_block::<S, 4>(s, w, ldw, r, kdim, v, lanes, out, init);
                r += 4;
            } else if left >= 2 {
                gemm_block::<S, 2>(s, w, ldw, r, kdim, v, lanes, out, init);
                r += 2;
            } else {
                gemm_block::<S, 1>(s, w, ldw, r, kdim, v, lanes, out, init);
                r += 1;
            }
        }
    }
}

/// `R` rows of [`gemm`] from row `r0`, every chunk of lanes.
///
/// # Safety
/// Rows `r0..r0 + R` and columns `0..kdim` of `w`, rows `0..kdim` of `v` and rows
/// `r0..r0 + R` of `out` (all `lanes` wide) must be in bounds.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gemm_block<S: Simd, const R: usize>(
    s: S,
    w: &[f32],
    ldw: usize,
    r0: usize,
    kdim: usize,
    v: &[f32],
    lanes: usize,
    out: &mut [f32],
    init: Init<'_>,
) {
    let wp = w.as_ptr().add(r0 * ldw);
    let vp = v.as_ptr();
    let op = out.as_mut_ptr().add(r0 * lanes);
    for c in (0..lanes).step_by(CHUNK) {
        let mut acc0 = [s.splat(0.0); R];
        let mut acc1 = [s.splat(0.0); R];
        if let Init::Bias(b) = init {
            for r in 0..R {
                acc0[r] = s.splat(*b.get_unchecked(r0 + r));
                acc1[r] = acc0[r];
            }
        }
        for k in 0..kdim {
            let v0 = s.load(vp.add(k * lanes + c));
            let v1 = s.load(vp.add(k * lanes + c + 16));
            for r in 0..R {
                let wr = s.splat(*wp.add(r * ldw + k));
                acc0[r] = s.fma(wr, v0, acc0[r]);
                acc1[r] = s.fma(wr, v1, acc1[r]);
            }
        }
        for r in 0..R {
            s.store(op.add(r * lanes + c), acc0[r]);
            s.store(op.add(r * lanes + c + 16), acc1[r]);
        }
    }
}

/// `out[g·ldo + k] = Σ_{t < steps} Σ_lane p[t·pstride + g·lanes + lane] · q[t·qstride + k·lanes + lane]`
/// for `grows × qrows` outputs: the weight gradients, sums over steps and lanes in one vector per
/// output, added up across lanes at the end ([`Simd::sum`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gemm_nt<S: Simd>(
    s: S,
    p: &[f32],
    pstride: usize,
    grows: usize,
    q: &[f32],
    qstride: usize,
    qrows: usize,
    steps: usize,
    lanes: usize,
    out: &mut [f32],
    ldo: usize,
) {
    if steps == 0 {
        out.iter_mut().for_each(|x| *x = 0.0);
        return;
    }
    assert!(grows * lanes <= pstride || steps == 1);
    assert!(p.len() >= (steps - 1) * pstride + grows * lanes);
    assert!(q.len() >= (steps - 1) * qstride + qrows * lanes);
    assert!(grows == 0 || out.len() >= (grows - 1) * ldo + qrows);
    let args = NtArgs {
        p: p.as_ptr(),
        pstride,
        q: q.as_ptr(),
        qstride,
        steps,
        lanes,
        out: out.as_mut_ptr(),
        ldo,
    };
    let (gb, kb) = if S::WIDE { (4, 3) } else { (2, 2) };
    let mut g = 0;
    while g < grows {
        let g_full = grows - g >= gb;
        let mut k = 0;
        while k < qrows {
            let k_full = qrows - k >= kb;
            // SAFETY: the asserts above bound every index the blocks read and write.
            unsafe {
                match (S::WIDE, g_full, k_full) {
                    (true, true, true) => nt_block::<S, 4, 3>(s, &args, g, k),
                    (true, true, false) => nt_block::<S, 4, 1>(s, &args, g, k),
                    (false, true, true) => nt_block::<S, 2, 2>(s, &args, g, k),
                    (false, true, false) => nt_block::<S, 2, 1>(s, &args, g, k),
                    (_, false, _) => nt_block::<S, 1, 1>(s, &args, g, k),
                }
            }
            k += match (g_full, k_full) {
                (true, true) => kb,
                _ => 1,
            };
        }
        g += if g_full { gb } else { 1 };
    }
}

/// The raw operands of [`gemm_nt`].
struct NtArgs {
    p: *const f32,
    pstride: usize,
    q: *const f32,
    qstride: usize,
    steps: usize,
    lanes: usize,
    out: *mut f32,
    ldo: usize,
}

/// A `G × K` block of [`gemm_nt`] at `(g0, k0)`.
///
/// # Safety
/// The block's rows of `p`, `q` and `out` must be in bounds.
#[inline(always)]
unsafe fn nt_block<S: Simd, const G: usize, const K: usize>(
    s: S,
    a: &NtArgs,
    g0: usize,
    k0: usize,
) {
    let mut acc = [[s.splat(0.0); K]; G];
    for t in 0..a.steps {
        let pt = a.p.add(t * a.pstride + g0 * a.lanes);
        let qt = a.q.add(t * a.qstride + k0 * a.lanes);
        for c in (0..a.lanes).step_by(16) {
            let mut pv = [s.splat(0.0); G];
            for g in 0..G {
                pv[g] = s.load(pt.add(g * a.lanes + c));
            }
            for k in 0..K {
                let qv = s.load(qt.add(k * a.lanes + c));
                for g in 0..G {
                    acc[g][k] = s.fma(pv[g], qv, acc[g][k]);
                }
            }
        }
    }
    for g in 0..G {
        for k in 0..K {
            *a.out.add((g0 + g) * a.ldo + k0 + k) = s.sum(acc[g][k]);
        }
    }
}

/// The forward pass over the workspace's inputs: every layer's activations, then `ws.out`.
#[inline(always)]
fn forward<S: Simd>(s: S, packed: &Packed, ws: &mut Workspace) {
    let shape = packed.shape;
    let (h, g4, lanes, steps) = (shape.hidden, 4 * shape.hidden, ws.lanes, ws.steps);
    let hl = h * lanes;
    for l in 0..shape.layers {
        let pl = &packed.layers[l];
        let (k, kz) = (pl.n_in, pl.n_in + h);
        if l > 0 {
            // The input of layer l: the output of layer l − 1, times its dropout mask.
            let (lower, upper) = ws.layers.split_at_mut(l);
            let (prev, cur) = (&lower[l - 1], &mut upper[0]);
            for t in 0..steps {
                let src = &prev.h[t * hl..(t + 1) * hl];
                let dst = &mut cur.z[t * kz * lanes..t * kz * lanes + hl];
                if prev.mask.is_empty() {
                    dst.copy_from_slice(src);
                } else {
                    mul_into(s, dst, src, &prev.mask[t * hl..(t + 1) * hl]);
                }
            }
        }
        let lw = &mut ws.layers[l];
        for t in 0..steps {
            if t > 0 {
                let (zs, hs) = (&mut lw.z, &lw.h);
                zs[(t * kz + k) * lanes..(t + 1) * kz * lanes]
                    .copy_from_slice(&hs[(t - 1) * hl..t * hl]);
            }
            let kdim = if t == 0 { k } else { kz };
            let a = &mut lw.a[t * g4 * lanes..(t + 1) * g4 * lanes];
            gemm(
                s,
                &pl.wz,
                kz,
                g4,
                kdim,
                &lw.z[t * kz * lanes..(t + 1) * kz * lanes],
                lanes,
                a,
                Init::Bias(&pl.bias),
            );
            let (c_prev, c_rest) = lw.c.split_at_mut(t * hl);
            let c_prev = if t == 0 {
                None
            } else {
                Some(&c_prev[(t - 1) * hl..])
            };
            cell_forward(
                s,
                h,
                lanes,
                a,
                c_prev,
                &mut c_rest[..hl],
                &mut lw.tc[t * hl..(t + 1) * hl],
                &mut lw.h[t * hl..(t + 1) * hl],
            );
        }
    }
    let last = &ws.layers[shape.layers - 1];
    gemm(
        s,
        &packed.head_w,
        h,
        shape.n_out,
        h,
        &last.h[(steps - 1) * hl..steps * hl],
        lanes,
        &mut ws.out,
        Init::Bias(&packed.head_b),
    );
}

/// `dst = a · b`, lane-wise (lengths multiples of 16).
#[inline(always)]
fn mul_into<S: Simd>(s: S, dst: &mut [f32], a: &[f32], b: &[f32]) {
    assert!(dst.len().is_multiple_of(16) && a.len() >= dst.len() && b.len() >= dst.len());
    for i in (0..dst.len()).step_by(16) {
        // SAFETY: i + 16 ≤ the length of all three (asserted).
        unsafe {
            let v = s.mul(s.load(a.as_ptr().add(i)), s.load(b.as_ptr().add(i)));
            s.store(dst.as_mut_ptr().add(i), v);
        }
    }
}

/// The gates' activations in place (σ, σ, tanh, σ), then c, tanh c and h.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn cell_forward<S: Simd>(
    s: S,
    h: usize,
    lanes: usize,
    a: &mut [f32],
    c_prev: Option<&[f32]>,
    c: &mut [f32],
    tc: &mut [f32],
    hs: &mut [f32],
) {
    let hl = h * lanes;
    assert!(a.len() >= 4 * hl && c.len() >= hl && tc.len() >= hl && hs.len() >= hl);
    assert!(c_prev.is_none_or(|p| p.len() >= hl));
    let ap = a.as_mut_ptr();
    for n in (0..hl).step_by(16) {
        // SAFETY: n + 16 ≤ hl and every buffer holds the rows asserted above.
        unsafe {
            let i = s.sigmoid(s.load(ap.add(n)));
            let f = s.sigmoid(s.load(ap.add(hl + n)));
            let g = s.tanh(s.load(ap.add(2 * hl + n)));
            let o = s.sigmoid(s.load(ap.add(3 * hl + n)));
            s.store(ap.add(n), i);
            s.store(ap.add(hl + n), f);
            s.store(ap.add(2 * hl + n), g);
            s.store(ap.add(3 * hl + n), o);
            let ig = s.mul(i, g);
            let cn = match c_prev {
                Some(p) => s.fma(f, s.load(p.as_ptr().add(n)), ig),
                None => ig,
            };
            let t = s.tanh(cn);
            s.store(c.as_mut_ptr().add(n), cn);
            s.store(tc.as_mut_ptr().add(n), t);
            s.store(hs.as_mut_ptr().add(n), s.mul(o, t));
        }
    }
}

/// The mean squared error over the first `batch` lanes of `ws.out` against the targets in
/// `ws.dy`, and its gradient by the output into `ws.dy` (zero on padding lanes).
fn loss_gradient(ws: &mut Workspace, batch: usize) -> f64 {
    let n_out = ws.shape.n_out;
    let scale = 2.0 / (batch * n_out) as f32;
    let mut sum = 0f64;
    for o in 0..n_out {
        let row = o * ws.lanes;
        for b in 0..ws.lanes {
            let i = row + b;
            if b < batch {
                let d = ws.out[i] - ws.dy[i];
                sum += (d as f64) * (d as f64);
                ws.dy[i] = d * scale;
            } else {
                ws.dy[i] = 0.0;
            }
        }
    }
    sum / (batch * n_out) as f64
}

/// Backpropagation through time from `ws.dy`: every parameter's gradient into `ws.grads`.
#[inline(always)]
fn backprop<S: Simd>(s: S, packed: &Packed, ws: &mut Workspace) {
    let shape = packed.shape;
    let (h, g4, lanes, steps) = (shape.hidden, 4 * shape.hidden, ws.lanes, ws.steps);
    let hl = h * lanes;
    let n_out = shape.n_out;
    // The head: dW = dy · h_lastᵀ, db = Σ dy, dh_last = Wᵀ · dy.
    let ho = shape.head_offset();
    let last = &ws.layers[shape.layers - 1];
    let h_last = &last.h[(steps - 1) * hl..steps * hl];
    gemm_nt(
        s,
        &ws.dy,
        0,
        n_out,
        h_last,
        0,
        h,
        1,
        lanes,
        &mut ws.grads[ho..ho + n_out * h],
        h,
    );
    for o in 0..n_out {
        ws.grads[ho + n_out * h + o] = lane_sum(s, &ws.dy[o * lanes..(o + 1) * lanes], 1, 0, lanes);
    }
    // The gradient by the last layer's output at the last step, the only one the head reads.
    let below_last = &mut ws.below[(steps - 1) * hl..steps * hl];
    gemm(
        s,
        &packed.head_wt,
        n_out,
        h,
        n_out,
        &ws.dy,
        lanes,
        below_last,
        Init::Zero,
    );
    if shape.layers > 0 {
        ws.below[..(steps - 1) * hl].fill(0.0);
    }
    for l in (0..shape.layers).rev() {
        let pl = &packed.layers[l];
        let (k, kz) = (pl.n_in, pl.n_in + h);
        ws.dc[..hl].fill(0.0);
        for t in (0..steps).rev() {
            // dh = from above + through the recurrence (W_hhᵀ · dpre_{t+1}).
            {
                let dh = &mut ws.dh[..hl];
                dh.copy_from_slice(&ws.below[t * hl..(t + 1) * hl]);
                if t + 1 < steps {
                    add_into(s, dh, &ws.dz[k * lanes..kz * lanes]);
                }
            }
            let lw = &mut ws.layers[l];
            let c_prev = if t == 0 {
                None
            } else {
                Some(&lw.c[(t - 1) * hl..t * hl])
            };
            cell_backward(
                s,
                h,
                lanes,
                &lw.a[t * g4 * lanes..(t + 1) * g4 * lanes],
                c_prev,
                &lw.tc[t * hl..(t + 1) * hl],
                &ws.dh[..hl],
                &mut ws.dc[..hl],
                &mut lw.dpre[t * g4 * lanes..(t + 1) * g4 * lanes],
            );
            let dpre_t = &lw.dpre[t * g4 * lanes..(t + 1) * g4 * lanes];
            // dz = W_zᵀ · dpre_t: the h rows for step t − 1, the x rows for the layer below.
            let need_x = l > 0;
            let need_h = t > 0;
            let (r0, r1) = match (need_x, need_h) {
                (true, true) => (0, kz),
                (true, false) => (0, k),
                (false, true) => (k, kz),
                (false, false) => (0, 0),
            };
            if r1 > r0 {
                gemm(
                    s,
                    &pl.wzt[r0 * g4..],
                    g4,
                    r1 - r0,
                    g4,
                    dpre_t,
                    lanes,
                    &mut ws.dz[r0 * lanes..r1 * lanes],
                    Init::Zero,
                );
            }
            if need_x {
                // The gradient by the lower layer's output: dx through this layer's input mask.
                let mask = &ws.layers[l - 1].mask;
                let dst = &mut ws.below[t * hl..(t + 1) * hl];
                if mask.is_empty() {
                    dst.copy_from_slice(&ws.dz[..hl]);
                } else {
                    mul_into(s, dst, &ws.dz[..hl], &mask[t * hl..(t + 1) * hl]);
                }
            }
        }
        // The weights: dW_z = Σ_t dpre_t · z_tᵀ; the biases: Σ_t Σ_lanes dpre_t.
        let lw = &ws.layers[l];
        let dwz = &mut ws.dwz[..g4 * kz];
        gemm_nt(
            s,
            &lw.dpre,
            g4 * lanes,
            g4,
            &lw.z,
            kz * lanes,
            kz,
            steps,
            lanes,
            dwz,
            kz,
        );
        let [w_ih, w_hh, b_ih, b_hh] = shape.layer_tensors(l);
        for g in 0..g4 {
            ws.grads[w_ih + g * k..w_ih + (g + 1) * k].copy_from_slice(&dwz[g * kz..g * kz + k]);
            ws.grads[w_hh + g * h..w_hh + (g + 1) * h]
                .copy_from_slice(&dwz[g * kz + k..(g + 1) * kz]);
            let db = lane_sum(s, &lw.dpre[g * lanes..], steps, g4 * lanes, lanes);
            ws.grads[b_ih + g] = db;
            ws.grads[b_hh + g] = db;
        }
    }
}

/// `Σ_{t < steps} Σ_{lane < lanes} x[t·stride + lane]`, in a fixed order (`lanes` a multiple of
/// 16).
#[inline(always)]
fn lane_sum<S: Simd>(s: S, x: &[f32], steps: usize, stride: usize, lanes: usize) -> f32 {
    assert!(lanes.is_multiple_of(16) && steps > 0 && x.len() >= (steps - 1) * stride + lanes);
    let mut acc = s.splat(0.0);
    for t in 0..steps {
        for c in (0..lanes).step_by(16) {
            // SAFETY: t·stride + c + 16 ≤ x.len() (asserted).
            acc = s.add(acc, unsafe { s.load(x.as_ptr().add(t * stride + c)) });
        }
    }
    s.sum(acc)
}

/// `dst += src`, lane-wise (lengths multiples of 16).
#[inline(always)]
fn add_into<S: Simd>(s: S, dst: &mut [f32], src: &[f32]) {
    assert!(dst.len().is_multiple_of(16) && src.len() >= dst.len());
    for i in (0..dst.len()).step_by(16) {
        // SAFETY: i + 16 ≤ both lengths (asserted).
        unsafe {
            let v = s.add(s.load(dst.as_ptr().add(i)), s.load(src.as_ptr().add(i)));
            s.store(dst.as_mut_ptr().add(i), v);
        }
    }
}

/// One step of the cell's backward pass: from dh (this step's) and dc (from step t + 1, replaced
/// by the gradient for step t − 1), the gradient by the four pre-activations.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn cell_backward<S: Simd>(
    s: S,
    h: usize,
    lanes: usize,
    a: &[f32],
    c_prev: Option<&[f32]>,
    tc: &[f32],
    dh: &[f32],
    dc: &mut [f32],
    dpre: &mut [f32],
) {
    let hl = h * lanes;
    assert!(a.len() >= 4 * hl && dpre.len() >= 4 * hl);
    assert!(tc.len() >= hl && dh.len() >= hl && dc.len() >= hl);
    assert!(c_prev.is_none_or(|p| p.len() >= hl));
    let one = s.splat(1.0);
    let ap = a.as_ptr();
    let dp = dpre.as_mut_ptr();
    for n in (0..hl).step_by(16) {
        // SAFETY: n + 16 ≤ hl and every buffer holds the rows asserted above.
        unsafe {
            let i = s.load(ap.add(n));
            let f = s.load(ap.add(hl + n));
            let g = s.load(ap.add(2 * hl + n));
            let o = s.load(ap.add(3 * hl + n));
            let t = s.load(tc.as_ptr().add(n));
            let dhv = s.load(dh.as_ptr().add(n));
            let d_o = s.mul(dhv, t);
            let dcv = s.add(
                s.load(dc.as_ptr().add(n)),
                s.mul(s.mul(dhv, o), s.sub(one, s.mul(t, t))),
            );
            let di = s.mul(dcv, g);
            let dg = s.mul(dcv, i);
            let df = match c_prev {
                Some(p) => s.mul(dcv, s.load(p.as_ptr().add(n))),
                None => s.splat(0.0),
            };
            s.store(dc.as_mut_ptr().add(n), s.mul(dcv, f));
            s.store(dp.add(n), s.mul(di, s.mul(i, s.sub(one, i))));
            s.store(dp.add(hl + n), s.mul(df, s.mul(f, s.sub(one, f))));
            s.store(dp.add(2 * hl + n), s.mul(dg, s.sub(one, s.mul(g, g))));
            s.store(dp.add(3 * hl + n), s.mul(d_o, s.mul(o, s.sub(one, o))));
        }
    }
}
