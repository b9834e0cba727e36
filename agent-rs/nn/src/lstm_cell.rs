//! The LSTM cell's element-wise part as three fused candle custom ops with hand-written backward
//! passes.
//!
//! Built from plain candle ops, the cell needs four `narrow`s of the gate tensor per step, which
//! candle differentiates by zero-padding the gradient back to full width, and a broadcast bias
//! add, which it differentiates with a slow strided reduction; at these sizes (batch 32, width
//! 200) that dominated a training step. The fused ops, gate order i, f, g, o (PyTorch's):
//!
//! * [`GateActivation`]: `(pre [B, 4H], bias [4H]) → a = act(pre + bias)`, `act` = σ on the
//!   i, f, o blocks and tanh on the g block;
//! * [`CellState`]: `(a [B, 4H], c_prev [B, H]) → c = a_f·c_prev + a_i·a_g`;
//! * [`CellOutput`]: `(a [B, 4H], c [B, H]) → h = a_o·tanh(c)`.
//!
//! The backward passes of the last two return full-width gate gradients that are zero outside
//! the gates they used; candle's autograd adds them up.

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};

use crate::fast::{sigmoid, tanh};

/// `(pre, bias) → act(pre + bias)`.
pub(crate) struct GateActivation;

/// `(a, c_prev) → c`.
pub(crate) struct CellState;

/// `(a, c) → h`.
pub(crate) struct CellOutput;

/// The f32 contents of a contiguous CPU tensor argument.
fn slice<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    let (start, end) = l
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg("LSTM cell op needs contiguous inputs".into()))?;
    Ok(&s.as_slice::<f32>()?[start..end])
}

fn to_vec(t: &Tensor) -> candle_core::Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

/// `(B, H)` from gates `[B, 4H]` and a state `[B, H]`.
fn dims(gates: &Layout, state: &Layout) -> candle_core::Result<(usize, usize)> {
    let (gr, gc) = gates.shape().dims2()?;
    let (rows, cols) = state.shape().dims2()?;
    if gr != rows || gc != 4 * cols {
        return Err(candle_core::Error::Msg(format!(
            "LSTM cell: gates [{gr}, {gc}] do not fit state [{rows}, {cols}]"
        )));
    }
    Ok((rows, cols))
}

impl CustomOp2 for GateActivation {
    fn name(&self) -> &'static str {
        "lstm-gate-activation"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (pre, bias) = (slice(s1, l1)?, slice(s2, l2)?);
        let (b, g4) = l1.shape().dims2()?;
        if bias.len() != g4 || g4 % 4 != 0 {
            return Err(candle_core::Error::Msg("LSTM gates: bad bias width".into()));
        }
        let h = g4 / 4;
        let mut a = vec![0f32; b * g4];
        for (dst, src) in a.chunks_exact_mut(g4).zip(pre.chunks_exact(g4)) {
            for k in 0..g4 {
                let z = src[k] + bias[k];
                dst[k] = if (2 * h..3 * h).contains(&k) {
                    tanh(z)
                } else {
                    sigmoid(z)
                };
            }
        }
        Ok((CpuStorage::F32(a), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _pre: &Tensor,
        bias: &Tensor,
        a: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, g4) = a.dims2()?;
        let h = g4 / 4;
        let (av, gv) = (to_vec(a)?, to_vec(grad)?);
        let mut dpre = vec![0f32; b * g4];
        let mut dbias = vec![0f32; g4];
        for ((d, a), g) in dpre
            .chunks_exact_mut(g4)
            .zip(av.chunks_exact(g4))
            .zip(gv.chunks_exact(g4))
        {
            for k in 0..g4 {
                let deriv = if (2 * h..3 * h).contains(&k) {
                    1.0 - a[k] * a[k]
                } else {
                    a[k] * (1.0 - a[k])
                };
                d[k] = g[k] * deriv;
                dbias[k] += d[k];
            }
        }
        let dev = a.device();
        Ok((
            Some(Tensor::from_vec(dpre, (b, g4), dev)?),
            Some(Tensor::from_vec(dbias, bias.shape(), dev)?),
        ))
    }
}

impl CustomOp2 for CellState {
    fn name(&self) -> &'static str {
        "lstm-cell-state"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (a, cp) = (slice(s1, l1)?, slice(s2, l2)?);
        let (b, h) = dims(l1, l2)?;
        let mut c = vec![0f32; b * h];
        for n in 0..b {
            let a = &a[n * 4 * h..(n + 1) * 4 * h];
            for j in 0..h {
                c[n * h + j] = a[h + j] * cp[n * h + j] + a[j] * a[2 * h + j];
            }
        }
        Ok((CpuStorage::F32(c), l2.shape().clone()))
    }

    fn bwd(
        &self,
        a: &Tensor,
        c_prev: &Tensor,
        _c: &Tensor,
        grad_c: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, h) = c_prev.dims2()?;
        let (av, cp, dc) = (to_vec(a)?, to_vec(c_prev)?, to_vec(grad_c)?);
        let mut da = vec![0f32; b * 4 * h];
        let mut dcp = vec![0f32; b * h];
        for n in 0..b {
            let (a, da) = (
                &av[n * 4 * h..(n + 1) * 4 * h],
                &mut da[n * 4 * h..(n + 1) * 4 * h],
            );
            for j in 0..h {
                let k = n * h + j;
                let d = dc[k];
                da[j] = d * a[2 * h + j];
                da[h + j] = d * cp[k];
                da[2 * h + j] = d * a[j];
                dcp[k] = d * a[h + j];
            }
        }
        let dev = a.device();
        Ok((
            Some(Tensor::from_vec(da, (b, 4 * h), dev)?),
            Some(Tensor::from_vec(dcp, (b, h), dev)?),
        ))
    }
}

impl CustomOp2 for CellOutput {
    fn name(&self) -> &'static str {
        "lstm-cell-output"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (a, c) = (slice(s1, l1)?, slice(s2, l2)?);
        let (b, h) = dims(l1, l2)?;
        let mut out = vec![0f32; b * h];
        for n in 0..b {
            for j in 0..h {
                out[n * h + j] = a[n * 4 * h + 3 * h + j] * tanh(c[n * h + j]);
            }
        }
        Ok((CpuStorage::F32(out), l2.shape().clone()))
    }

    fn bwd(
        &self,
        a: &Tensor,
        c: &Tensor,
        _h: &Tensor,
        grad_h: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (b, h) = c.dims2()?;
        let (av, cv, dh) = (to_vec(a)?, to_vec(c)?, to_vec(grad_h)?);
        let mut da = vec![0f32; b * 4 * h];
        let mut dc = vec![0f32; b * h];
        for n in 0..b {
            for j in 0..h {
                let k = n * h + j;
                let o = av[n * 4 * h + 3 * h + j];
                let tc = tanh(cv[k]);
                da[n * 4 * h + 3 * h + j] = dh[k] * tc;
                dc[k] = dh[k] * o * (1.0 - tc * tc);
            }
        }
        let dev = a.device();
        Ok((
            Some(Tensor::from_vec(da, (b, 4 * h), dev)?),
            Some(Tensor::from_vec(dc, (b, h), dev)?),
        ))
    }
}
