//! The LSTM predictor's training step, fused and written for its shape: forward with dropout,
//! the loss, backpropagation through time and the gradients, in one pass over preallocated
//! buffers, on the best [`Isa`](crate::simd::Isa) path.
//!
//! Layout: the batch lies in the SIMD lanes. Every activation is stored feature-major,
//! `[feature][lane]`, with the batch padded to a multiple of [`CHUNK`] lanes (padding lanes
//! carry zero targets' gradients, so they change nothing). Per layer and step the input and the
//! previous hidden state are one vector `z = [x_t; h_{t−1}]` and the four gates one matrix
//! product `W_z · z` with `W_z = [W_ih | W_hh]` (gates packed, rows i, f, g, o as PyTorch's);
//! the backward pass multiplies by `W_zᵀ`, reading `W_z` by columns. The weight gradients
//! (`dW_z = Σ_t dpre_t · z_tᵀ`, and the head's) are accumulated step by step as outer products
//! while their operands are in cache, in a fixed order: the same inputs give the same bits.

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
                let [w_ih, w_hh, b_ih, b_hh] = shape.layer_tensors(l);
                let mut wz = Vec::with_capacity(g4 * (k + h));
                for g in 0..g4 {
                    wz.extend_from_slice(&params[w_ih + g * k..w_ih + (g + 1) * k]);
                    wz.extend_from_slice(&params[w_hh + g * h..w_hh + (g + 1) * h]);
                }
                let bias = params[b_ih..b_ih + g4]
                    .iter()
                    .zip(&params[b_hh..b_hh + g4])
                    .map(|(a, b)| a + b)
                    .collect();
                PackedLayer { n_in: k, wz, bias }
            })
            .collect();
        let o = shape.head_offset();
        Self {
            shape,
            layers,
            head_w: params[o..o + shape.n_out * h].to_vec(),
            head_b: params[o + shape.n_out * h..shape.len()].to_vec(),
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

impl LayerWork {
    /// The hidden state at the last step, `[H][lanes]` (`hl` = H · lanes): what the layer above
    /// or the head reads.
    fn last_hidden(&self, hl: usize, steps: usize, lanes: usize) -> Rows<'_> {
        Rows {
            data: &self.h[(steps - 1) * hl..steps * hl],
            stride: lanes,
        }
    }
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
    /// `[lanes][K + H rounded up to 16]`: `z_t` transposed.
    zt: Vec<f32>,
    /// `[4H][K + H rounded up to 16]`: one layer's weight gradient.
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
            zt: vec![0.0; lanes * (kmax + h).next_multiple_of(16)],
            dwz: vec![0.0; g4 * (kmax + h).next_multiple_of(16)],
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
        m.resize(n, 0.0);
        m
    }

    /// Forgets the dropout masks (eval mode; the memory is kept for the next masks).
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

/// A matrix read element by element: `(r, k)` at `data[r·row + k·col]`.
#[derive(Clone, Copy)]
struct Strided<'a> {
    data: &'a [f32],
    row: usize,
    col: usize,
}

/// A matrix of rows of `lanes` floats: `data[r·stride ..][.. lanes]` is row r.
#[derive(Clone, Copy)]
struct Rows<'a> {
    data: &'a [f32],
    stride: usize,
}

/// `out[r·ldo + lane] = init_r + Σ_{k < kdim} w[r·w.row + k·w.col] · v[k·ldv + lane]` for `rows`
/// rows and every lane of `lanes`: the weights broadcast, the lanes in vectors, blocks of rows
/// sharing each load of `v`. `w` is read through strides, so `W` and `Wᵀ` are the same buffer.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gemm<S: Simd>(
    s: S,
    w: Strided<'_>,
    rows: usize,
    kdim: usize,
    v: Rows<'_>,
    out: &mut [f32],
    ldo: usize,
    lanes: usize,
    init: Init<'_>,
) {
    if rows == 0 {
        return;
    }
    assert!(kdim > 0 && w.data.len() > (rows - 1) * w.row + (kdim - 1) * w.col);
    assert!(lanes.is_multiple_of(CHUNK) && lanes <= ldo && lanes <= v.stride);
    assert!(kdim == 0 || v.data.len() >= (kdim - 1) * v.stride + lanes);
    assert!(out.len() >= (rows - 1) * ldo + lanes);
    if let Init::Bias(b) = init {
        assert!(b.len() >= rows);
    }
    let args = GemmArgs {
        w: w.data.as_ptr(),
        wrow: w.row,
        wcol: w.col,
        kdim,
        v: v.data.as_ptr(),
        ldv: v.stride,
        out: out.as_mut_ptr(),
        ldo,
        lanes,
    };
    let mut r = 0;
    while r < rows {
        let left = rows - r;
        // SAFETY: the asserts above bound every index the blocks touch.
        unsafe {
            if S::WIDE && left >= 6 {
                gemm_block::<S, 6>(s, &args, r, init);
                r += 6;
            } else if left >= 2 {
                gemm_block::<S, 2>(s, &args, r, init);
                r += 2;
            } else {
                gemm_block::<S, 1>(s, &args, r, init);
                r += 1;
            }
        }
    }
}

/// The raw operands of [`gemm`].
struct GemmArgs {
    w: *const f32,
    wrow: usize,
    wcol: usize,
    kdim: usize,
    v: *const f32,
    ldv: usize,
    out: *mut f32,
    ldo: usize,
    lanes: usize,
}

/// `R` rows of [`gemm`] from row `r0`, every chunk of lanes.
///
/// # Safety
/// The rows `r0..r0 + R` of `w` and `out` and the rows `0..kdim` of `v` must be in bounds.
#[inline(always)]
unsafe fn gemm_block<S: Simd, const R: usize>(s: S, a: &GemmArgs, r0: usize, init: Init<'_>) {
    let wp = a.w.add(r0 * a.wrow);
    let op = a.out.add(r0 * a.ldo);
    for c in (0..a.lanes).step_by(CHUNK) {
        let mut acc0 = [s.splat(0.0); R];
        let mut acc1 = [s.splat(0.0); R];
        if let Init::Bias(b) = init {
            for r in 0..R {
                acc0[r] = s.splat(*b.get_unchecked(r0 + r));
                acc1[r] = acc0[r];
            }
        }
        let mut vp = a.v.add(c);
        for k in 0..a.kdim {
            let v0 = s.load(vp);
            let v1 = s.load(vp.add(16));
            vp = vp.add(a.ldv);
            for r in 0..R {
                let wr = s.splat(*wp.add(r * a.wrow + k * a.wcol));
                acc0[r] = s.fma(wr, v0, acc0[r]);
                acc1[r] = s.fma(wr, v1, acc1[r]);
            }
        }
        for r in 0..R {
            s.store(op.add(r * a.ldo + c), acc0[r]);
            s.store(op.add(r * a.ldo + c + 16), acc1[r]);
        }
    }
}

/// `c[g·ldc + j] += Σ_{b < lanes} p[g·ldp + b] · qt[b·ldc + j]` for `grows` rows and the
/// `kvecs · 16` columns `j` (`qt` is `[lanes][ldc]`, the transpose of the other operand, padded
/// with zero columns): the weight gradient of one step, accumulated step after step while its
/// operands are still in the cache. Scalars of `p` broadcast, columns in vectors.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gemm_outer<S: Simd>(
    s: S,
    p: Rows<'_>,
    grows: usize,
    qt: &[f32],
    kvecs: usize,
    lanes: usize,
    c: &mut [f32],
    ldc: usize,
) {
    if grows == 0 || kvecs == 0 {
        return;
    }
    assert!(kvecs * 16 <= ldc && lanes <= p.stride);
    assert!(p.data.len() >= (grows - 1) * p.stride + lanes);
    assert!(qt.len() >= lanes * ldc && c.len() >= grows * ldc);
    let args = OuterArgs {
        p: p.data.as_ptr(),
        ldp: p.stride,
        qt: qt.as_ptr(),
        lanes,
        c: c.as_mut_ptr(),
        ldc,
    };
    let (gb, kb) = if S::WIDE { (6, 4) } else { (2, 2) };
    let mut g = 0;
    while g < grows {
        let gr = if grows - g >= gb {
            gb
        } else if grows - g >= 2 {
            2
        } else {
            1
        };
        let mut kv = 0;
        while kv < kvecs {
            let kr = if kvecs - kv >= kb { kb } else { 1 };
            // SAFETY: the asserts above bound every index the blocks read and write.
            unsafe {
                match (gr, kr) {
                    (6, 4) => outer_block::<S, 6, 4>(s, &args, g, kv),
                    (6, _) => outer_block::<S, 6, 1>(s, &args, g, kv),
                    (2, 4) => outer_block::<S, 2, 4>(s, &args, g, kv),
                    (2, 2) => outer_block::<S, 2, 2>(s, &args, g, kv),
                    (2, _) => outer_block::<S, 2, 1>(s, &args, g, kv),
                    (_, 4) => outer_block::<S, 1, 4>(s, &args, g, kv),
                    (_, 2) => outer_block::<S, 1, 2>(s, &args, g, kv),
                    _ => outer_block::<S, 1, 1>(s, &args, g, kv),
                }
            }
            kv += kr;
        }
        g += gr;
    }
}

/// The raw operands of [`gemm_outer`].
struct OuterArgs {
    p: *const f32,
    ldp: usize,
    qt: *const f32,
    lanes: usize,
    c: *mut f32,
    ldc: usize,
}

/// A block of `G` rows × `K` column vectors of [`gemm_outer`] at `(g0, kv0)`.
///
/// # Safety
/// The block's rows of `p`, the columns of `qt` and the block of `c` must be in bounds.
#[inline(always)]
unsafe fn outer_block<S: Simd, const G: usize, const K: usize>(
    s: S,
    a: &OuterArgs,
    g0: usize,
    kv0: usize,
) {
    let cp = a.c.add(g0 * a.ldc + kv0 * 16);
    let mut acc = [[s.splat(0.0); K]; G];
    for g in 0..G {
        for k in 0..K {
            acc[g][k] = s.load(cp.add(g * a.ldc + k * 16));
        }
    }
    let pp = a.p.add(g0 * a.ldp);
    let mut qp = a.qt.add(kv0 * 16);
    for b in 0..a.lanes {
        let mut qv = [s.splat(0.0); K];
        for k in 0..K {
            qv[k] = s.load(qp.add(k * 16));
        }
        qp = qp.add(a.ldc);
        for g in 0..G {
            let pb = s.splat(*pp.add(g * a.ldp + b));
            for k in 0..K {
                acc[g][k] = s.fma(pb, qv[k], acc[g][k]);
            }
        }
    }
    for g in 0..G {
        for k in 0..K {
            s.store(cp.add(g * a.ldc + k * 16), acc[g][k]);
        }
    }
}

/// `qt[b·ldq + k] = z[k·ldz + b]` for `k < rows`, `b < lanes`; columns `rows..ldq` zero.
#[inline(always)]
fn transpose_into(z: &[f32], ldz: usize, rows: usize, lanes: usize, qt: &mut [f32], ldq: usize) {
    assert!(rows <= ldq && qt.len() >= lanes * ldq);
    assert!(rows == 0 || z.len() >= (rows - 1) * ldz + lanes);
    for (b, row) in qt.chunks_exact_mut(ldq).take(lanes).enumerate() {
        for (k, dst) in row[..rows].iter_mut().enumerate() {
            // SAFETY: k < rows and b < lanes (asserted bounds).
            *dst = unsafe { *z.get_unchecked(k * ldz + b) };
        }
        row[rows..].fill(0.0);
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
                for j in 0..h {
                    let src = &prev.h[t * hl + j * lanes..][..lanes];
                    let dst = &mut cur.z[(t * kz + j) * lanes..][..lanes];
                    if prev.mask.is_empty() {
                        dst.copy_from_slice(src);
                    } else {
                        mul_into(s, dst, src, &prev.mask[t * hl + j * lanes..][..lanes]);
                    }
                }
            }
        }
        let lw = &mut ws.layers[l];
        for t in 0..steps {
            if t > 0 {
                lw.z[(t * kz + k) * lanes..(t + 1) * kz * lanes]
                    .copy_from_slice(&lw.h[(t - 1) * hl..t * hl]);
            }
            let kdim = if t == 0 { k } else { kz };
            let a = &mut lw.a[t * g4 * lanes..(t + 1) * g4 * lanes];
            let z_t = Rows {
                data: &lw.z[t * kz * lanes..(t + 1) * kz * lanes],
                stride: lanes,
            };
            let wz = Strided {
                data: &pl.wz,
                row: kz,
                col: 1,
            };
            gemm(s, wz, g4, kdim, z_t, a, lanes, lanes, Init::Bias(&pl.bias));
            let (c_prev, c_rest) = lw.c.split_at_mut(t * hl);
            let c_prev = if t == 0 {
                None
            } else {
                Some(&c_prev[(t - 1) * hl..])
            };
            cell_forward(
                s,
                hl,
                a,
                c_prev,
                &mut c_rest[..hl],
                &mut lw.tc[t * hl..(t + 1) * hl],
                &mut lw.h[t * hl..(t + 1) * hl],
            );
        }
    }
    let h_last = ws.layers[shape.layers - 1].last_hidden(hl, steps, lanes);
    let head_w = Strided {
        data: &packed.head_w,
        row: h,
        col: 1,
    };
    gemm(
        s,
        head_w,
        shape.n_out,
        h,
        h_last,
        &mut ws.out,
        lanes,
        lanes,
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

/// The gates' activations in place (σ, σ, tanh, σ), then c, tanh c and h; `hl` = H · lanes.
#[inline(always)]
fn cell_forward<S: Simd>(
    s: S,
    hl: usize,
    a: &mut [f32],
    c_prev: Option<&[f32]>,
    c: &mut [f32],
    tc: &mut [f32],
    hs: &mut [f32],
) {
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
    let h_last = ws.layers[shape.layers - 1].last_hidden(hl, steps, lanes);
    let dy = Rows {
        data: &ws.dy,
        stride: lanes,
    };
    // dW_head = dy · h_lastᵀ by the same outer products as the layers' weights.
    let hp = h.next_multiple_of(16);
    transpose_into(h_last.data, lanes, h, lanes, &mut ws.zt, hp);
    let dwh = &mut ws.dwz[..n_out * hp];
    dwh.fill(0.0);
    gemm_outer(s, dy, n_out, &ws.zt, hp / 16, lanes, dwh, hp);
    let grads = &mut ws.grads;
    for o in 0..n_out {
        grads[ho + o * h..ho + (o + 1) * h].copy_from_slice(&dwh[o * hp..o * hp + h]);
    }
    for o in 0..n_out {
        grads[ho + n_out * h + o] = lane_sum(s, &ws.dy[o * lanes..], 1, lanes, lanes);
    }
    // The gradient by the last layer's output at the last step, the only one the head reads.
    ws.below[..(steps - 1) * hl].fill(0.0);
    let head_wt = Strided {
        data: &packed.head_w,
        row: 1,
        col: h,
    };
    gemm(
        s,
        head_wt,
        h,
        n_out,
        dy,
        &mut ws.below[(steps - 1) * hl..steps * hl],
        lanes,
        lanes,
        Init::Zero,
    );
    for l in (0..shape.layers).rev() {
        let pl = &packed.layers[l];
        let (k, kz) = (pl.n_in, pl.n_in + h);
        let kzp = kz.next_multiple_of(16);
        ws.dc[..hl].fill(0.0);
        ws.dwz[..g4 * kzp].fill(0.0);
        for t in (0..steps).rev() {
            // dh = from above + through the recurrence (W_hhᵀ · dpre_{t+1}).
            let dh = &mut ws.dh[..hl];
            dh.copy_from_slice(&ws.below[t * hl..(t + 1) * hl]);
            if t + 1 < steps {
                add_into(s, dh, &ws.dz[k * lanes..kz * lanes]);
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
                lanes,
                &lw.a[t * g4 * lanes..(t + 1) * g4 * lanes],
                c_prev,
                &lw.tc[t * hl..(t + 1) * hl],
                &ws.dh[..hl],
                &mut ws.dc[..hl],
                &mut lw.dpre[t * g4 * lanes..(t + 1) * g4 * lanes],
            );
            // dz = W_zᵀ · dpre_t: the h rows for step t − 1, the x rows for the layer below.
            let need_x = l > 0;
            let need_h = t > 0;
            let (r0, r1) = match (need_x, need_h) {
                (true, true) => (0, kz),
                (true, false) => (0, k),
                (false, true) => (k, kz),
                (false, false) => (0, 0),
            };
            let dpre_t = Rows {
                data: &lw.dpre[t * g4 * lanes..(t + 1) * g4 * lanes],
                stride: lanes,
            };
            // W_zᵀ row c = W_z column c.
            let wzt = Strided {
                data: &pl.wz[r0..],
                row: 1,
                col: kz,
            };
            gemm(
                s,
                wzt,
                r1 - r0,
                g4,
                dpre_t,
                &mut ws.dz[r0 * lanes..],
                lanes,
                lanes,
                Init::Zero,
            );
            // dW_z += dpre_t · z_tᵀ; at step 0 the h rows of z are zero: only the x columns.
            let cols = if t == 0 { k } else { kz };
            transpose_into(&lw.z[t * kz * lanes..], lanes, cols, lanes, &mut ws.zt, kzp);
            let kvecs = cols.div_ceil(16);
            gemm_outer(s, dpre_t, g4, &ws.zt, kvecs, lanes, &mut ws.dwz, kzp);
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
        // The weights (summed above), the biases: Σ_t Σ_lanes dpre_t.
        let lw = &ws.layers[l];
        let dwz = &ws.dwz[..g4 * kzp];
        let [w_ih, w_hh, b_ih, b_hh] = shape.layer_tensors(l);
        let grads = &mut ws.grads;
        for g in 0..g4 {
            grads[w_ih + g * k..w_ih + (g + 1) * k].copy_from_slice(&dwz[g * kzp..g * kzp + k]);
            grads[w_hh + g * h..w_hh + (g + 1) * h]
                .copy_from_slice(&dwz[g * kzp + k..g * kzp + kz]);
            let db = lane_sum(s, &lw.dpre[g * lanes..], steps, g4 * lanes, lanes);
            grads[b_ih + g] = db;
            grads[b_hh + g] = db;
        }
    }
}

/// `Σ_{t < steps} Σ_{lane < lanes} x[t·stride + lane]`, in a fixed order (`lanes` a multiple
/// of 16).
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
/// by the gradient for step t − 1), the gradient by the four pre-activations into `dpre`
/// (row g at `g · ldd`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn cell_backward<S: Simd>(
    s: S,
    h: usize,
    lanes: usize,
    ldd: usize,
    a: &[f32],
    c_prev: Option<&[f32]>,
    tc: &[f32],
    dh: &[f32],
    dc: &mut [f32],
    dpre: &mut [f32],
) {
    let hl = h * lanes;
    assert!(a.len() >= 4 * hl && lanes.is_multiple_of(16) && lanes <= ldd);
    assert!(dpre.len() >= (4 * h - 1) * ldd + lanes);
    assert!(tc.len() >= hl && dh.len() >= hl && dc.len() >= hl);
    assert!(c_prev.is_none_or(|p| p.len() >= hl));
    let one = s.splat(1.0);
    let ap = a.as_ptr();
    let dp = dpre.as_mut_ptr();
    for j in 0..h {
        for c in (0..lanes).step_by(16) {
            let n = j * lanes + c;
            // SAFETY: n + 16 ≤ hl, row 3H + j of dpre is in bounds (asserted).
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
                let row = |g: usize| dp.add(g * ldd + c);
                s.store(row(j), s.mul(di, s.mul(i, s.sub(one, i))));
                s.store(row(h + j), s.mul(df, s.mul(f, s.sub(one, f))));
                s.store(row(2 * h + j), s.mul(dg, s.sub(one, s.mul(g, g))));
                s.store(row(3 * h + j), s.mul(d_o, s.mul(o, s.sub(one, o))));
            }
        }
    }
}
