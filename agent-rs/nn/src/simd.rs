//! Sixteen f32 lanes at a time, on the best instruction set this CPU has, chosen at run time.
//!
//! The training and inference kernels (`lstm_kernels.rs`, [`crate::adam`]) are written once,
//! generic over `Simd`, and compiled three times: for AVX-512 (one `__m512` per 16 lanes), for
//! AVX2 with FMA (two `__m256`) and portably (`[f32; 16]` loops, which the compiler vectorises
//! for the baseline SSE2). [`Isa::detect`] picks the first the CPU supports; [`Isa::Portable`]
//! runs anywhere and a test compares it with the fast paths. Every path computes the same
//! operations in the same order — only the FMA paths round `a·b + c` once where the portable
//! path rounds twice — so results are bit-for-bit reproducible for one path, and agree across
//! paths to rounding.
//!
//! `ARENA_NN_ISA=portable|avx2|avx512` forces a path (an unavailable one falls back to the best
//! available below it).

use std::sync::OnceLock;

/// An instruction-set path of the kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Isa {
    /// AVX-512F (x86-64).
    Avx512,
    /// AVX2 with FMA (x86-64).
    Avx2,
    /// Plain Rust, any CPU.
    Portable,
}

impl Isa {
    /// Every path, fastest first.
    pub const ALL: [Isa; 3] = [Isa::Avx512, Isa::Avx2, Isa::Portable];

    /// Whether this CPU can run the path.
    pub fn is_available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The path the kernels use by default: `ARENA_NN_ISA` if set (or the best available path
    /// below it), else the fastest this CPU supports. Decided once per process.
    pub fn detect() -> Isa {
        static CHOSEN: OnceLock<Isa> = OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let asked = std::env::var("ARENA_NN_ISA")
                .ok()
                .and_then(|v| Isa::parse(&v));
            Isa::best_from(asked.unwrap_or(Isa::Avx512))
        })
    }

    /// `self` if available, else the fastest available path slower than it.
    pub fn best_from(self) -> Isa {
        Isa::ALL
            .into_iter()
            .skip_while(|&i| i != self)
            .find(|i| i.is_available())
            .unwrap_or(Isa::Portable)
    }

    /// The path named `portable`, `avx2` or `avx512`.
    pub fn parse(name: &str) -> Option<Isa> {
        match name.trim() {
            "portable" => Some(Isa::Portable),
            "avx2" => Some(Isa::Avx2),
            "avx512" => Some(Isa::Avx512),
            _ => None,
        }
    }

    /// The name [`Isa::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }
}

/// A computation written once for every `Simd` path; [`run`] compiles and calls it for one.
///
/// `run_with` must be `#[inline(always)]`, and so must every generic function it calls with
/// `S`: they are then compiled inside the `#[target_feature]` function of the path (pulp's
/// `WithSimd` design). A generic function that is not inlined is compiled without the
/// instruction set and runs slowly (still correctly).
pub(crate) trait Kernel {
    /// What the computation returns.
    type Output;
    /// The computation on the path `s`.
    fn run_with<S: Simd>(self, s: S) -> Self::Output;
}

/// Runs `kernel` on the path `isa` (an unavailable path runs the portable one).
pub(crate) fn run<K: Kernel>(isa: Isa, kernel: K) -> K::Output {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 if isa.is_available() => {
            // SAFETY: the CPU has AVX-512F, AVX2 and FMA (checked just above).
            unsafe { x86::run_avx512(kernel) }
        }
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 if isa.is_available() => {
            // SAFETY: the CPU has AVX2 and FMA.
            unsafe { x86::run_avx2(kernel) }
        }
        _ => kernel.run_with(Portable),
    }
}

/// Sixteen lanes and the operations the kernels need. Every method is `#[inline(always)]` so
/// that it compiles into the `#[target_feature]` function [`run`] calls the kernel from.
/// Values of the instruction-set implementations exist only inside those functions.
pub(crate) trait Simd: Copy {
    /// Sixteen lanes.
    type V: Copy;
    /// Whether the path has 32 vector registers of 16 lanes (AVX-512): kernels then use larger
    /// register blocks.
    const WIDE: bool;
    /// Every lane `x`.
    fn splat(self, x: f32) -> Self::V;
    /// Reads 16 floats from `p` (any alignment).
    ///
    /// # Safety
    /// `p..p + 16` must be readable.
    unsafe fn load(self, p: *const f32) -> Self::V;
    /// Writes 16 floats to `p` (any alignment).
    ///
    /// # Safety
    /// `p..p + 16` must be writable.
    unsafe fn store(self, p: *mut f32, v: Self::V);
    /// `a + b`.
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a − b`.
    fn sub(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a · b`.
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a / b`.
    fn div(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a · b + c` (fused where the instruction set has FMA).
    fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// Lane-wise maximum.
    fn max(self, a: Self::V, b: Self::V) -> Self::V;
    /// Lane-wise minimum.
    fn min(self, a: Self::V, b: Self::V) -> Self::V;
    /// Lane-wise square root (correctly rounded).
    fn sqrt(self, a: Self::V) -> Self::V;
    /// Lanes of `a` whose magnitude is below `f32::MIN_POSITIVE` (zero and subnormals) set to 0.
    fn flush_tiny(self, a: Self::V) -> Self::V;
    /// For `t = n + 12582912` with `n` an integer in −126..=127 (the result of the rounding
    /// trick in [`Simd::exp`]): 2ⁿ.
    fn pow2_of_shifted(self, t: Self::V) -> Self::V;
    /// The sum of the lanes, in a fixed order (pairwise: 8 + 8, 4 + 4, 2 + 2, 1 + 1).
    fn sum(self, a: Self::V) -> f32;

    /// eˣ with a relative error below 2e-7 (Cephes' `expf`: x = n·ln 2 + r, |r| ≤ ln 2 / 2,
    /// degree-5 polynomial for eʳ). Inputs are clamped to [−87.3, 88.3], so the result is a
    /// normal float for every input (NaN stays NaN on the FMA paths).
    #[inline(always)]
    fn exp(self, x: Self::V) -> Self::V {
        const SHIFT: f32 = 12_582_912.0; // 1.5 · 2²³: adding it rounds to an integer
        let x = self.min(self.max(x, self.splat(-87.3)), self.splat(88.3));
        let t = self.fma(x, self.splat(std::f32::consts::LOG2_E), self.splat(SHIFT));
        let n = self.sub(t, self.splat(SHIFT));
        let r = self.fma(n, self.splat(-0.693_359_4), x);
        let r = self.fma(n, self.splat(2.121_944_4e-4), r);
        let mut p = self.splat(1.987_569_1e-4);
        for c in [
            1.398_199_9e-3,
            8.333_452e-3,
            4.166_579_6e-2,
            0.166_666_65,
            0.5,
        ] {
            p = self.fma(p, r, self.splat(c));
        }
        let r2 = self.mul(r, r);
        let p = self.add(self.fma(p, r2, r), self.splat(1.0));
        self.mul(p, self.pow2_of_shifted(t))
    }

    /// The logistic function 1 / (1 + e⁻ˣ).
    #[inline(always)]
    fn sigmoid(self, x: Self::V) -> Self::V {
        let one = self.splat(1.0);
        let e = self.exp(self.sub(self.splat(0.0), x));
        self.div(one, self.add(one, e))
    }

    /// tanh x as 1 − 2 / (e²ˣ + 1): exact limits ±1, absolute error ≲ 2e-7.
    #[inline(always)]
    fn tanh(self, x: Self::V) -> Self::V {
        let one = self.splat(1.0);
        let e = self.exp(self.add(x, x));
        self.sub(one, self.div(self.splat(2.0), self.add(e, one)))
    }
}

/// The portable path: `[f32; 16]` loops.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Portable;

macro_rules! lanes {
    (|$($a:ident),+| $e:expr) => {{
        let mut out = [0f32; 16];
        for l in 0..16 {
            $(let $a = $a[l];)+
            out[l] = $e;
        }
        out
    }};
}

impl Simd for Portable {
    type V = [f32; 16];
    const WIDE: bool = false;
    #[inline(always)]
    fn splat(self, x: f32) -> Self::V {
        [x; 16]
    }
    #[inline(always)]
    unsafe fn load(self, p: *const f32) -> Self::V {
        // SAFETY: the caller guarantees 16 readable floats.
        unsafe { std::ptr::read_unaligned(p as *const [f32; 16]) }
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32, v: Self::V) {
        // SAFETY: the caller guarantees 16 writable floats.
        unsafe { std::ptr::write_unaligned(p as *mut [f32; 16], v) }
    }
    #[inline(always)]
    fn add(self, a: Self::V, b: Self::V) -> Self::V {
        lanes!(|a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, a: Self::V, b: Self::V) -> Self::V {
        lanes!(|a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, a: Self::V, b: Self::V) -> Self::V {
        lanes!(|a, b| a * b)
    }
    #[inline(always)]
    fn div(self, a: Self::V, b: Self::V) -> Self::V {
        lanes!(|a, b| a / b)
    }
    #[inline(always)]
    fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        // Two roundings: a fused multiply-add would be a slow libm call without FMA hardware.
        lanes!(|a, b, c| a * b + c)
    }
    #[inline(always)]
    fn max(self, a: Self::V, b: Self::V) -> Self::V {
        lanes!(|a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    fn min(self, a: Self::V, b: Self::V) -> Self::V {
        lanes!(|a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    fn sqrt(self, a: Self::V) -> Self::V {
        lanes!(|a| a.sqrt())
    }
    #[inline(always)]
    fn flush_tiny(self, a: Self::V) -> Self::V {
        lanes!(|a| if a.abs() < f32::MIN_POSITIVE { 0.0 } else { a })
    }
    #[inline(always)]
    fn pow2_of_shifted(self, t: Self::V) -> Self::V {
        lanes!(|t| f32::from_bits((t.to_bits().wrapping_sub(0x4B40_0000 - 127)) << 23))
    }
    #[inline(always)]
    fn sum(self, a: Self::V) -> f32 {
        let mut v = a;
        for half in [8, 4, 2, 1] {
            for l in 0..half {
                v[l] += v[l + half];
            }
        }
        v[0]
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unused_imports)]
pub(crate) use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::{Kernel, Simd};

    /// # Safety
    /// The CPU must have AVX-512F, AVX2 and FMA.
    #[target_feature(enable = "avx512f,avx2,fma")]
    pub(super) unsafe fn run_avx512<K: Kernel>(kernel: K) -> K::Output {
        kernel.run_with(Avx512(()))
    }

    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn run_avx2<K: Kernel>(kernel: K) -> K::Output {
        kernel.run_with(Avx2(()))
    }

    /// The AVX-512 path: one `__m512`.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx512(());

    // SAFETY (every method): an `Avx512` exists only inside `run_avx512`, which runs only on a CPU
    // with AVX-512F; the pointer methods' callers guarantee 16 floats.
    impl Simd for Avx512 {
        type V = __m512;
        const WIDE: bool = true;
        #[inline(always)]
        fn splat(self, x: f32) -> __m512 {
            unsafe { _mm512_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(self, p: *const f32) -> __m512 {
            unsafe { _mm512_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32, v: __m512) {
            unsafe { _mm512_storeu_ps(p, v) }
        }
        #[inline(always)]
        fn add(self, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_add_ps(a, b) }
        }
        #[inline(always)]
        fn sub(self, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_sub_ps(a, b) }
        }
        #[inline(always)]
        fn mul(self, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mul_ps(a, b) }
        }
        #[inline(always)]
        fn div(self, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_div_ps(a, b) }
        }
        #[inline(always)]
        fn fma(self, a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        fn max(self, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_max_ps(a, b) }
        }
        #[inline(always)]
        fn min(self, a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_min_ps(a, b) }
        }
        #[inline(always)]
        fn sqrt(self, a: __m512) -> __m512 {
            unsafe { _mm512_sqrt_ps(a) }
        }
        #[inline(always)]
        fn flush_tiny(self, a: __m512) -> __m512 {
            unsafe {
                let abs = _mm512_abs_ps(a);
                let keep = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(abs, _mm512_set1_ps(f32::MIN_POSITIVE));
                _mm512_maskz_mov_ps(keep, a)
            }
        }
        #[inline(always)]
        fn pow2_of_shifted(self, t: __m512) -> __m512 {
            unsafe {
                let n =
                    _mm512_sub_epi32(_mm512_castps_si512(t), _mm512_set1_epi32(0x4B40_0000 - 127));
                _mm512_castsi512_ps(_mm512_slli_epi32::<23>(n))
            }
        }
        #[inline(always)]
        fn sum(self, a: __m512) -> f32 {
            unsafe {
                let lo = _mm512_castps512_ps256(a);
                let hi = _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(a)));
                sum8(_mm256_add_ps(lo, hi))
            }
        }
    }

    /// 8 + … lanes summed pairwise (4 + 4, 2 + 2, 1 + 1), as the portable path does.
    #[inline(always)]
    unsafe fn sum8(v: __m256) -> f32 {
        unsafe {
            let s4 = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
            let s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
            let s1 = _mm_add_ss(s2, _mm_shuffle_ps::<0b01>(s2, s2));
            _mm_cvtss_f32(s1)
        }
    }

    /// The AVX2 path: two `__m256` (lanes 0–7, 8–15).
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx2(());

    macro_rules! both {
        (|$($a:ident),+| $e:expr) => {{
            let lo = { $(let $a = $a.0;)+ unsafe { $e } };
            let hi = { $(let $a = $a.1;)+ unsafe { $e } };
            (lo, hi)
        }};
    }

    // SAFETY (every method): as for `Avx512`, with AVX2 and FMA.
    impl Simd for Avx2 {
        type V = (__m256, __m256);
        const WIDE: bool = false;
        #[inline(always)]
        fn splat(self, x: f32) -> Self::V {
            let v = unsafe { _mm256_set1_ps(x) };
            (v, v)
        }
        #[inline(always)]
        unsafe fn load(self, p: *const f32) -> Self::V {
            unsafe { (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8))) }
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f32, v: Self::V) {
            unsafe {
                _mm256_storeu_ps(p, v.0);
                _mm256_storeu_ps(p.add(8), v.1);
            }
        }
        #[inline(always)]
        fn add(self, a: Self::V, b: Self::V) -> Self::V {
            both!(|a, b| _mm256_add_ps(a, b))
        }
        #[inline(always)]
        fn sub(self, a: Self::V, b: Self::V) -> Self::V {
            both!(|a, b| _mm256_sub_ps(a, b))
        }
        #[inline(always)]
        fn mul(self, a: Self::V, b: Self::V) -> Self::V {
            both!(|a, b| _mm256_mul_ps(a, b))
        }
        #[inline(always)]
        fn div(self, a: Self::V, b: Self::V) -> Self::V {
            both!(|a, b| _mm256_div_ps(a, b))
        }
        #[inline(always)]
        fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V {
            both!(|a, b, c| _mm256_fmadd_ps(a, b, c))
        }
        #[inline(always)]
        fn max(self, a: Self::V, b: Self::V) -> Self::V {
            both!(|a, b| _mm256_max_ps(a, b))
        }
        #[inline(always)]
        fn min(self, a: Self::V, b: Self::V) -> Self::V {
            both!(|a, b| _mm256_min_ps(a, b))
        }
        #[inline(always)]
        fn sqrt(self, a: Self::V) -> Self::V {
            both!(|a| _mm256_sqrt_ps(a))
        }
        #[inline(always)]
        fn flush_tiny(self, a: Self::V) -> Self::V {
            both!(|a| {
                let abs = _mm256_andnot_ps(_mm256_set1_ps(-0.0), a);
                let keep = _mm256_cmp_ps::<_CMP_GE_OQ>(abs, _mm256_set1_ps(f32::MIN_POSITIVE));
                _mm256_and_ps(a, keep)
            })
        }
        #[inline(always)]
        fn pow2_of_shifted(self, t: Self::V) -> Self::V {
            both!(|t| {
                let n =
                    _mm256_sub_epi32(_mm256_castps_si256(t), _mm256_set1_epi32(0x4B40_0000 - 127));
                _mm256_castsi256_ps(_mm256_slli_epi32::<23>(n))
            })
        }
        #[inline(always)]
        fn sum(self, a: Self::V) -> f32 {
            unsafe { sum8(_mm256_add_ps(a.0, a.1)) }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Applies exp, σ and tanh to 16 lanes; returns the three results.
    struct Apply<'a>(&'a [f32]);

    impl Kernel for Apply<'_> {
        type Output = [[f32; 16]; 3];
        #[inline(always)]
        fn run_with<S: Simd>(self, s: S) -> Self::Output {
            let mut out = [[0f32; 16]; 3];
            // SAFETY: 16 floats each.
            unsafe {
                let v = s.load(self.0.as_ptr());
                s.store(out[0].as_mut_ptr(), s.exp(v));
                s.store(out[1].as_mut_ptr(), s.sigmoid(v));
                s.store(out[2].as_mut_ptr(), s.tanh(v));
            }
            out
        }
    }

    /// The pairwise sum and the flushed lanes of 16 floats.
    struct SumFlush<'a>(&'a [f32; 16]);

    impl Kernel for SumFlush<'_> {
        type Output = (f32, [f32; 16]);
        #[inline(always)]
        fn run_with<S: Simd>(self, s: S) -> Self::Output {
            let mut out = [0f32; 16];
            // SAFETY: 16 floats each.
            unsafe {
                let v = s.load(self.0.as_ptr());
                s.store(out.as_mut_ptr(), s.flush_tiny(v));
                (s.sum(v), out)
            }
        }
    }

    fn available() -> impl Iterator<Item = Isa> {
        Isa::ALL.into_iter().filter(|i| i.is_available())
    }

    #[test]
    fn exp_sigmoid_and_tanh_are_accurate_on_every_available_path() {
        let xs: Vec<f32> = (-87 * 64..88 * 64).map(|i| i as f32 / 64.0).collect();
        for isa in available() {
            for chunk in xs.chunks_exact(16) {
                let [e, sig, th] = run(isa, Apply(chunk));
                for l in 0..16 {
                    let x = chunk[l] as f64;
                    let want = x.exp();
                    let rel = ((e[l] as f64 - want) / want).abs();
                    assert!(rel < 2e-7, "{isa:?} exp({x}) = {} ({rel:e})", e[l]);
                    let sig_want = 1.0 / (1.0 + (-x).exp());
                    assert!((sig[l] as f64 - sig_want).abs() < 2e-7, "{isa:?} σ({x})");
                    assert!((th[l] as f64 - x.tanh()).abs() < 3e-7, "{isa:?} tanh({x})");
                }
            }
        }
    }

    #[test]
    fn exp_of_extremes_is_finite() {
        for isa in available() {
            let mut xs = vec![-1000.0, 1000.0, -87.3, 88.3, 0.0];
            xs.resize(16, 1.0);
            let [e, sig, th] = run(isa, Apply(&xs));
            assert!(e.iter().all(|v| v.is_finite() && *v > 0.0), "{isa:?} {e:?}");
            assert_eq!((sig[1], th[0], th[1]), (1.0, -1.0, 1.0), "{isa:?}");
        }
    }

    #[test]
    fn sums_are_pairwise_and_flush_zeroes_subnormals_only() {
        let mut v: [f32; 16] = std::array::from_fn(|i| 1.0 + i as f32 * 1e-7);
        v[0] = 1e-40;
        v[1] = -1e-40;
        v[2] = f32::MIN_POSITIVE;
        v[3] = -2.5;
        let (want, _) = run(Isa::Portable, SumFlush(&v));
        for isa in available() {
            let (sum, flushed) = run(isa, SumFlush(&v));
            assert_eq!(sum.to_bits(), want.to_bits(), "{isa:?}");
            assert_eq!(
                &flushed[..4],
                &[0.0, 0.0, f32::MIN_POSITIVE, -2.5],
                "{isa:?}"
            );
            assert_eq!(&flushed[4..], &v[4..], "{isa:?}");
        }
    }

    #[test]
    fn an_unavailable_path_falls_back_to_one_below_it() {
        assert_eq!(Isa::Portable.best_from(), Isa::Portable);
        assert!(Isa::Avx512.best_from().is_available());
        assert_eq!(Isa::parse("avx2"), Some(Isa::Avx2));
        assert_eq!(Isa::parse(Isa::Avx512.name()), Some(Isa::Avx512));
        assert_eq!(Isa::parse("sse"), None);
    }
}
