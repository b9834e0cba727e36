//! Statistics over seeds: mean with a 95 % confidence interval (Student's t), paired and Welch
//! t-tests, the Wilcoxon signed-rank test, the exact sign-flip permutation test, Holm–Bonferroni
//! adjustment, the power and minimum detectable effect of the paired t-test, relative change
//! with Fieller's and a paired-bootstrap interval, the correlation of paired samples and the
//! variance their pairing removes, rolling mean and its spread. (The optimum segment is
//! `arena_records::optimum_segment`.)

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Arithmetic mean; `None` for no values.
pub fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// Sample standard deviation (n − 1 in the denominator); `None` for fewer than two values.
pub fn sample_std(values: &[f64]) -> Option<f64> {
    if values.len() < 2 {
        return None;
    }
    let m = mean(values)?;
    let ss: f64 = values.iter().map(|x| (x - m) * (x - m)).sum();
    Some((ss / (values.len() - 1) as f64).sqrt())
}

/// The two-sided `1 − alpha` quantile of Student's t with `df` degrees of freedom, e.g.
/// `t_critical(0.05, 4.0)` = 2.776.
pub fn t_critical(alpha: f64, df: f64) -> f64 {
    StudentsT::new(0.0, 1.0, df)
        .expect("degrees of freedom must be positive")
        .inverse_cdf(1.0 - alpha / 2.0)
}

/// Two-sided p-value of a t statistic with `df` degrees of freedom.
pub fn t_two_sided_p(t: f64, df: f64) -> f64 {
    if t.is_infinite() {
        return 0.0;
    }
    let dist = StudentsT::new(0.0, 1.0, df).expect("degrees of freedom must be positive");
    (2.0 * (1.0 - dist.cdf(t.abs()))).clamp(0.0, 1.0)
}

/// A quantity estimated over seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// Number of seeds with a value.
    pub n: usize,
    /// Mean over seeds.
    pub mean: f64,
    /// Sample standard deviation over seeds (`None` with one seed).
    pub std: Option<f64>,
    /// Half-width of the 95 % confidence interval of the mean (`None` with one seed).
    pub ci95: Option<f64>,
}

/// Mean ± 95 % confidence interval (t-distribution, n − 1 degrees of freedom) of `values`;
/// `None` for no values.
pub fn estimate(values: &[f64]) -> Option<Estimate> {
    let mean = mean(values)?;
    let std = sample_std(values);
    let n = values.len();
    let ci95 = std.map(|s| t_critical(0.05, (n - 1) as f64) * s / (n as f64).sqrt());
    Some(Estimate { n, mean, std, ci95 })
}

/// Which t-test.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TestKind {
    /// Paired t-test on the per-seed differences (the seeds pair the tests).
    Paired,
    /// Welch's unequal-variance t-test on the two samples.
    Welch,
}

/// Result of a two-sided t-test of `b` against `a`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TTest {
    /// Which test.
    pub kind: TestKind,
    /// Pairs (paired) or the smaller sample size (Welch).
    pub n: usize,
    /// Mean of `b` minus mean of `a`.
    pub mean_difference: f64,
    /// The t statistic (infinite when every difference is the same non-zero number).
    pub t: f64,
    /// Degrees of freedom (Welch–Satterthwaite for Welch).
    pub df: f64,
    /// Two-sided p-value.
    pub p: f64,
}

/// Paired two-sided t-test of `b[i] − a[i]`; `None` with fewer than two pairs or unequal lengths.
/// When every difference is equal the variance is zero: p = 0 if they are non-zero, 1 if zero.
pub fn paired_t_test(a: &[f64], b: &[f64]) -> Option<TTest> {
    if a.len() != b.len() || a.len() < 2 {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let n = d.len();
    let md = mean(&d)?;
    let sd = sample_std(&d)?;
    let df = (n - 1) as f64;
    let (t, p) = if sd == 0.0 {
        if md == 0.0 {
            (0.0, 1.0)
        } else {
            (f64::INFINITY.copysign(md), 0.0)
        }
    } else {
        let t = md / (sd / (n as f64).sqrt());
        (t, t_two_sided_p(t, df))
    };
    Some(TTest {
        kind: TestKind::Paired,
        n,
        mean_difference: md,
        t,
        df,
        p,
    })
}

/// Welch's two-sided t-test of mean(b) − mean(a); `None` if a sample has fewer than two values
/// or both variances are zero.
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Option<TTest> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (ma, mb) = (mean(a)?, mean(b)?);
    let (va, vb) = (sample_std(a)?.powi(2), sample_std(b)?.powi(2));
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (qa, qb) = (va / na, vb / nb);
    let se2 = qa + qb;
    if se2 == 0.0 {
        return None;
    }
    let t = (mb - ma) / se2.sqrt();
    let df = se2 * se2 / (qa * qa / (na - 1.0) + qb * qb / (nb - 1.0));
    Some(TTest {
        kind: TestKind::Welch,
        n: a.len().min(b.len()),
        mean_difference: mb - ma,
        t,
        df,
        p: t_two_sided_p(t, df),
    })
}

/// Relative change of `new` against `base`, (new − base) / |base|: it has the sign of the
/// difference whatever the sign of `base` (a negative baseline reward does not flip it); `None`
/// when base is 0.
pub fn relative_change(base: f64, new: f64) -> Option<f64> {
    (base != 0.0).then(|| (new - base) / base.abs())
}

/// Trailing rolling mean: element i is the mean of values[i+1−w ..= i] (fewer at the start).
pub fn rolling_mean(values: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for (i, v) in values.iter().enumerate() {
        sum += v;
        if i >= window {
            sum -= values[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// The most frequent value, the earliest (in `values` order) on ties, with its count.
pub fn mode<T: PartialEq + Clone>(values: &[T]) -> Option<(T, usize)> {
    let mut best: Option<(T, usize)> = None;
    for v in values {
        let count = values.iter().filter(|w| *w == v).count();
        if best.as_ref().is_none_or(|(_, c)| count > *c) {
            best = Some((v.clone(), count));
        }
    }
    best
}

/// Population standard deviation (n in the denominator) of `values`; `None` for no values.
pub fn population_std(values: &[f64]) -> Option<f64> {
    let m = mean(values)?;
    let ss: f64 = values.iter().map(|x| (x - m) * (x - m)).sum();
    Some((ss / values.len() as f64).sqrt())
}

/// Population standard deviation (n in the denominator) of the trailing `window`-point rolling
/// mean of `values`, taken over full windows only: the means of `values[i+1−window ..= i]` for
/// `i = window−1, …, len−1` (unlike [`rolling_mean`], the shorter windows at the start are left
/// out). `None` when `window` is 0 or longer than `values`; `Some(0.0)` with one full window.
pub fn rolling_mean_std(values: &[f64], window: usize) -> Option<f64> {
    if window == 0 || window > values.len() {
        return None;
    }
    let full = &rolling_mean(values, window)[window - 1..];
    population_std(full)
}

/// How [`wilcoxon_signed_rank`] computed its p-value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WilcoxonMethod {
    /// The exact null distribution of W+ (no ties, n ≤ 50).
    Exact,
    /// The normal approximation with tie-corrected variance and a continuity correction.
    Normal,
}

/// Result of a two-sided Wilcoxon signed-rank test of paired differences.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Wilcoxon {
    /// Number of non-zero differences (the zeros are dropped before ranking).
    pub n: usize,
    /// W+: the sum of the ranks of |d| over the positive differences (average ranks on ties).
    pub w_plus: f64,
    /// Two-sided p-value, at most 1.
    pub p_two_sided: f64,
    /// How the p-value was computed.
    pub method: WilcoxonMethod,
}

/// Largest n for which [`wilcoxon_signed_rank`] enumerates the exact null distribution.
pub const WILCOXON_EXACT_MAX_N: usize = 50;

/// Wilcoxon signed-rank test of the paired differences `diffs` (e.g. `b[i] − a[i]`), two-sided.
///
/// - Zero differences are dropped before ranking (Wilcoxon's convention, scipy's
///   `zero_method="wilcox"`); `n` is the number left.
/// - The |d| are ranked 1..n, tied |d| (exactly equal values) getting the average of the ranks
///   they span; W+ is the sum of the ranks of the positive differences.
/// - Without ties and with n ≤ [`WILCOXON_EXACT_MAX_N`] (50) the p-value is exact: the null
///   distribution of W+ (each rank's sign + or − with probability ½, independently) is
///   enumerated by dynamic programming over the ranks (the number of subsets of {1, …, n} with
///   each sum), and p = 2 · min(P(W+ ≤ w), P(W+ ≥ w)), capped at 1 (as scipy's
///   `wilcoxon(..., method="exact")`).
/// - Otherwise (ties, or n > 50) the normal approximation: E[W+] = n(n+1)/4,
///   Var[W+] = n(n+1)(2n+1)/24 − Σ(t³ − t)/48 over the groups of t tied |d|, a continuity
///   correction of ½ towards the mean, z = max(|W+ − E| − ½, 0)/√Var and p = 2·(1 − Φ(z))
///   (as scipy's `method="approx"` with `correction=True`).
///
/// `None` when no difference is non-zero, or when a difference is not finite.
pub fn wilcoxon_signed_rank(diffs: &[f64]) -> Option<Wilcoxon> {
    if diffs.iter().any(|d| !d.is_finite()) {
        return None;
    }
    let mut d: Vec<f64> = diffs.iter().copied().filter(|d| *d != 0.0).collect();
    let n = d.len();
    if n == 0 {
        return None;
    }
    d.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    // Average ranks over runs of equal |d|; W+ and the tie term Σ(t³ − t).
    let (mut w_plus, mut tie_term, mut ties) = (0.0, 0.0, false);
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && d[j].abs() == d[i].abs() {
            j += 1;
        }
        let t = (j - i) as f64;
        let rank = (i + 1 + j) as f64 / 2.0; // mean of ranks i+1 ..= j
        w_plus += rank * d[i..j].iter().filter(|x| **x > 0.0).count() as f64;
        if j - i > 1 {
            ties = true;
            tie_term += t * t * t - t;
        }
        i = j;
    }
    let nf = n as f64;
    let (p, method) = if !ties && n <= WILCOXON_EXACT_MAX_N {
        let counts = signed_rank_counts(n);
        let w = w_plus as usize;
        let below: u64 = counts[..=w].iter().sum();
        let above: u64 = counts[w..].iter().sum();
        let total = (1u64 << n) as f64;
        let p = 2.0 * below.min(above) as f64 / total;
        (p.min(1.0), WilcoxonMethod::Exact)
    } else {
        let mean = nf * (nf + 1.0) / 4.0;
        let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie_term / 48.0;
        let z = ((w_plus - mean).abs() - 0.5).max(0.0) / var.sqrt();
        let p = statrs::function::erf::erfc(z / std::f64::consts::SQRT_2);
        (p.min(1.0), WilcoxonMethod::Normal)
    };
    Some(Wilcoxon {
        n,
        w_plus,
        p_two_sided: p,
        method,
    })
}

/// `counts[w]` = the number of subsets of {1, …, n} whose sum is w (w = 0 ..= n(n+1)/2), i.e.
/// 2ⁿ · P(W+ = w) under the null. Exact in u64 for n ≤ 63.
fn signed_rank_counts(n: usize) -> Vec<u64> {
    let max = n * (n + 1) / 2;
    let mut counts = vec![0u64; max + 1];
    counts[0] = 1;
    for r in 1..=n {
        for s in (r..=r * (r + 1) / 2).rev() {
            counts[s] += counts[s - r];
        }
    }
    counts
}

/// Holm–Bonferroni adjusted p-values (Holm 1979, step-down), in the order given.
///
/// With the m present p-values sorted ascending, p₍₁₎ ≤ … ≤ p₍ₘ₎, the adjusted value of p₍ᵢ₎ is
/// min(1, max over j ≤ i of (m − j + 1) · p₍ⱼ₎): monotone in the sorted order and capped at 1.
/// Rejecting where the adjusted value is ≤ α controls the family-wise error rate at α.
/// `None` entries (and NaN ones) stay `None` and do not count in m.
pub fn holm(p_values: &[Option<f64>]) -> Vec<Option<f64>> {
    let mut present: Vec<(usize, f64)> = p_values
        .iter()
        .enumerate()
        .filter_map(|(i, p)| p.filter(|p| !p.is_nan()).map(|p| (i, p)))
        .collect();
    present.sort_by(|a, b| a.1.total_cmp(&b.1));
    let m = present.len();
    let mut out = vec![None; p_values.len()];
    let mut running = 0.0f64;
    for (j, (i, p)) in present.into_iter().enumerate() {
        running = running.max(((m - j) as f64 * p).min(1.0));
        out[i] = Some(running);
    }
    out
}

/// Pearson's correlation of the paired samples `a` and `b`; `None` with fewer than three pairs
/// (two points are always on a line: r = ±1 says nothing), unequal lengths or a sample without
/// spread.
pub fn correlation(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.len() != b.len() || a.len() < 3 {
        return None;
    }
    let (ma, mb) = (mean(a)?, mean(b)?);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    (saa > 0.0 && sbb > 0.0).then(|| (sab / (saa * sbb).sqrt()).clamp(-1.0, 1.0))
}

/// The share of the variance that pairing removed from the comparison of `a` and `b`:
/// 1 − Var(b − a) / (Var(a) + Var(b)) (sample variances of the paired values). It is what the
/// paired analysis gains over comparing the two samples as independent ones with the same n:
/// 0 when the pairs are uncorrelated, the correlation r itself when both variances are equal,
/// negative when they are anti-correlated (pairing then adds variance). `None` with fewer than
/// two pairs, unequal lengths, or both samples without spread.
pub fn variance_removed(a: &[f64], b: &[f64]) -> Option<f64> {
    if a.len() != b.len() || a.len() < 2 {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let (va, vb, vd) = (
        sample_std(a)?.powi(2),
        sample_std(b)?.powi(2),
        sample_std(&d)?.powi(2),
    );
    (va + vb > 0.0).then(|| 1.0 - vd / (va + vb))
}

/// How [`sign_flip_test`] computed its p-value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SignFlipMethod {
    /// Every one of the 2ⁿ sign assignments (n ≤ [`SIGN_FLIP_EXACT_MAX_N`]).
    Exact,
    /// [`SIGN_FLIP_DRAWS`] seeded random sign assignments ([`SIGN_FLIP_SEED`]).
    MonteCarlo,
}

/// Largest number of pairs for which [`sign_flip_test`] enumerates every sign assignment.
pub const SIGN_FLIP_EXACT_MAX_N: usize = 20;
/// Random sign assignments [`sign_flip_test`] draws beyond [`SIGN_FLIP_EXACT_MAX_N`] pairs.
pub const SIGN_FLIP_DRAWS: u64 = 100_000;
/// Seed of those draws (SplitMix64), so the report is reproducible.
pub const SIGN_FLIP_SEED: u64 = 0x5167_f11b;

/// Result of a two-sided sign-flip permutation test of paired differences.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SignFlip {
    /// Pairs (zero differences included: flipping them changes nothing).
    pub n: usize,
    /// The statistic: the mean difference.
    pub mean_difference: f64,
    /// Two-sided p-value: the share of sign assignments whose |mean| is at least the observed
    /// one (exact), or (1 + such draws) / (1 + draws) (Monte Carlo).
    pub p_two_sided: f64,
    /// How the p-value was computed.
    pub method: SignFlipMethod,
    /// Sign assignments counted: 2ⁿ (exact) or the draws (Monte Carlo).
    pub assignments: u64,
    /// The smallest p-value the test can give with n pairs, whatever the data: 2/2ⁿ (exact; the
    /// observed signs and their mirror image), 1/(1 + draws) (Monte Carlo).
    pub min_p: f64,
}

/// The smallest two-sided p-value of the exact sign-flip test with `n` pairs: 2/2ⁿ (1 for n ≤ 1).
/// With 8 pairs it is 2/256 = 0.0078: a family of more than 6 such tests cannot reject anything
/// after Holm's correction at 0.05 (its smallest adjusted p is m times that).
pub fn sign_flip_min_p(n: usize) -> f64 {
    if n <= SIGN_FLIP_EXACT_MAX_N {
        (2.0f64.powi(1 - n as i32)).min(1.0)
    } else {
        1.0 / (SIGN_FLIP_DRAWS as f64 + 1.0)
    }
}

/// The sign-flip (randomisation) test of the paired differences `diffs`, two-sided: under the
/// null hypothesis that each difference is as likely to have either sign (the variant and the
/// baseline exchangeable within a seed), every assignment of signs to the |dᵢ| is equally
/// likely; the p-value is the probability of a mean at least as far from 0 as the observed one.
/// It assumes no distribution (neither normality nor symmetry of shape beyond the sign
/// exchangeability), unlike the t-test, and uses the differences' magnitudes, unlike the
/// Wilcoxon test's ranks.
///
/// - n ≤ [`SIGN_FLIP_EXACT_MAX_N`] (20): exact, every one of the 2ⁿ assignments (in Gray-code
///   order, one sign flipped per step); ties with the observed |sum| count as at least as
///   extreme (within a relative 1e-9, for sums of non-integers).
/// - Beyond: [`SIGN_FLIP_DRAWS`] assignments drawn with SplitMix64 from [`SIGN_FLIP_SEED`],
///   p = (1 + count) / (1 + draws), a valid p-value.
///
/// `None` without differences or with a non-finite one.
pub fn sign_flip_test(diffs: &[f64]) -> Option<SignFlip> {
    let n = diffs.len();
    if n == 0 || diffs.iter().any(|d| !d.is_finite()) {
        return None;
    }
    let observed: f64 = diffs.iter().sum();
    let scale: f64 = diffs.iter().map(|d| d.abs()).sum();
    let threshold = observed.abs() - 1e-9 * scale;
    let (p, method, assignments) = if n <= SIGN_FLIP_EXACT_MAX_N {
        let total = 1u64 << n;
        let mut signs = vec![1.0f64; n];
        let mut sum = observed;
        let mut extreme = u64::from(sum.abs() >= threshold);
        for k in 1..total {
            let i = k.trailing_zeros() as usize;
            sum -= 2.0 * signs[i] * diffs[i];
            signs[i] = -signs[i];
            extreme += u64::from(sum.abs() >= threshold);
        }
        (extreme as f64 / total as f64, SignFlipMethod::Exact, total)
    } else {
        let mut rng = SplitMix64(SIGN_FLIP_SEED);
        let mut extreme = 0u64;
        for _ in 0..SIGN_FLIP_DRAWS {
            let mut sum = 0.0;
            let mut bits = 0u64;
            for (j, d) in diffs.iter().enumerate() {
                if j % 64 == 0 {
                    bits = rng.next_u64();
                }
                sum += if bits & 1 == 1 { *d } else { -*d };
                bits >>= 1;
            }
            extreme += u64::from(sum.abs() >= threshold);
        }
        (
            (1 + extreme) as f64 / (1 + SIGN_FLIP_DRAWS) as f64,
            SignFlipMethod::MonteCarlo,
            SIGN_FLIP_DRAWS,
        )
    };
    Some(SignFlip {
        n,
        mean_difference: observed / n as f64,
        p_two_sided: p.min(1.0),
        method,
        assignments,
        min_p: sign_flip_min_p(n),
    })
}

/// SplitMix64 (Steele, Lea & Flood 2014): a small seeded generator for the report's resampling,
/// so that the report needs no random-number crate and gives the same numbers everywhere.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n (Lemire's multiply-shift; the bias is below n/2⁶⁴).
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64()) * n as u128) >> 64) as usize
    }
}

/// A confidence interval.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Interval {
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// Fieller's 1 − `alpha` confidence interval of the relative change of the mean of `b` against
/// the mean of `a`, (mean b − mean a) / |mean a|, for paired samples (pair i is (a[i], b[i])).
///
/// Fieller's theorem for the ratio ρ = μ_b / μ_a: the set of ρ with
/// (b̄ − ρ ā)² ≤ t² · (s_bb − 2ρ s_ab + ρ² s_aa) / n, t = t_{1−α/2, n−1} and s the sample
/// (co)variances (n − 1 denominators), the covariance carrying the pairing. It is exact for
/// bivariate normal pairs, and consistent with the paired t-test: ρ = 1 (no change) is inside
/// exactly when the paired t-test's interval of the mean difference contains 0. The change is
/// ρ − 1 for a positive baseline mean and 1 − ρ for a negative one (the sign of the difference).
///
/// `None` with fewer than two pairs, unequal lengths, a zero baseline mean, or when the set is
/// unbounded (the baseline mean is not distinguishable from 0 at that level:
/// ā² ≤ t² s_aa / n).
pub fn fieller_change(a: &[f64], b: &[f64], alpha: f64) -> Option<Interval> {
    let n = a.len();
    if n != b.len() || n < 2 {
        return None;
    }
    let (ma, mb) = (mean(a)?, mean(b)?);
    if ma == 0.0 {
        return None;
    }
    let nf = n as f64;
    let cov = |x: &[f64], mx: f64, y: &[f64], my: f64| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (p - mx) * (q - my))
            .sum::<f64>()
            / (nf - 1.0)
            / nf
    };
    let (v11, v22, v12) = (cov(a, ma, a, ma), cov(b, mb, b, mb), cov(a, ma, b, mb));
    let t2 = t_critical(alpha, nf - 1.0).powi(2);
    // a ρ² + b ρ + c ≤ 0.
    let qa = ma * ma - t2 * v11;
    let qb = -2.0 * (ma * mb - t2 * v12);
    let qc = mb * mb - t2 * v22;
    if qa <= 0.0 {
        return None;
    }
    let disc = (qb * qb - 4.0 * qa * qc).max(0.0);
    let (r1, r2) = (
        (-qb - disc.sqrt()) / (2.0 * qa),
        (-qb + disc.sqrt()) / (2.0 * qa),
    );
    Some(if ma > 0.0 {
        Interval {
            lo: r1 - 1.0,
            hi: r2 - 1.0,
        }
    } else {
        Interval {
            lo: 1.0 - r2,
            hi: 1.0 - r1,
        }
    })
}

/// Resamples of [`bootstrap_change`].
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;
/// Seed of [`bootstrap_change`]'s resampling (SplitMix64).
pub const BOOTSTRAP_SEED: u64 = 0xb007_5eed;

/// A percentile bootstrap interval.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BootstrapInterval {
    /// Lower bound (the α/2 quantile of the resampled statistic).
    pub lo: f64,
    /// Upper bound (the 1 − α/2 quantile).
    pub hi: f64,
    /// Resamples drawn.
    pub resamples: usize,
    /// Resamples left out because their baseline mean was 0 (the change undefined).
    pub undefined: usize,
    /// The generator's seed.
    pub seed: u64,
}

/// The paired percentile bootstrap 1 − `alpha` interval of the relative change
/// (mean b − mean a) / |mean a|: `resamples` times, n pairs drawn with replacement (SplitMix64
/// from `seed`), the change of their means; the interval is the α/2 and 1 − α/2 quantiles of
/// those changes (linear interpolation between order statistics, R's type 7). Resamples whose
/// baseline mean is 0 are left out and counted. It assumes no distribution, but with few pairs
/// it is too narrow: it resamples the observed pairs (the spread of a resampled mean is
/// √((n − 1)/n) of the usual standard error) and its quantiles are the normal-like ones where
/// Student's t is wider (2.36 against 1.96 standard errors at 8 pairs). `None` with fewer than
/// two pairs, unequal lengths, or no defined resample.
pub fn bootstrap_change(
    a: &[f64],
    b: &[f64],
    alpha: f64,
    resamples: usize,
    seed: u64,
) -> Option<BootstrapInterval> {
    let n = a.len();
    if n != b.len() || n < 2 || resamples == 0 {
        return None;
    }
    let mut rng = SplitMix64(seed);
    let mut changes = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        let (mut sa, mut sb) = (0.0, 0.0);
        for _ in 0..n {
            let i = rng.below(n);
            sa += a[i];
            sb += b[i];
        }
        if let Some(c) = relative_change(sa / n as f64, sb / n as f64) {
            changes.push(c);
        }
    }
    if changes.is_empty() {
        return None;
    }
    changes.sort_by(f64::total_cmp);
    Some(BootstrapInterval {
        lo: quantile_sorted(&changes, alpha / 2.0),
        hi: quantile_sorted(&changes, 1.0 - alpha / 2.0),
        resamples,
        undefined: resamples - changes.len(),
        seed,
    })
}

/// The `q` quantile of sorted `values` by linear interpolation between order statistics (R's
/// type 7): h = (n − 1) q, x₍⌊h⌋₎ + (h − ⌊h⌋)(x₍⌊h⌋+1₎ − x₍⌊h⌋₎).
fn quantile_sorted(values: &[f64], q: f64) -> f64 {
    let h = (values.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(values.len() - 1);
    values[lo] + (h - lo as f64) * (values[hi] - values[lo])
}

/// Standard normal CDF Φ.
fn normal_cdf(x: f64) -> f64 {
    0.5 * statrs::function::erf::erfc(-x / std::f64::consts::SQRT_2)
}

/// ∫ g(s) f(s) ds over the distribution of S = √(χ²_ν / ν) (the t statistic's denominator over
/// σ/√n), by composite Simpson's rule on [max(0, 1 − 12/√ν), 1 + 12/√ν] with at least 2000
/// intervals and at most 0.02/`scale` wide (`scale` is how steep g is in s). The density is
/// f(s) = 2 (ν/2)^{ν/2} / Γ(ν/2) · s^{ν−1} e^{−ν s²/2}; the mass outside the interval is below
/// 1e-30.
fn integrate_over_chi(df: f64, scale: f64, g: impl Fn(f64) -> f64) -> f64 {
    let half = df / 2.0;
    let log_c = std::f64::consts::LN_2 + half * half.ln() - statrs::function::gamma::ln_gamma(half);
    let density = |s: f64| {
        if s <= 0.0 {
            if df == 1.0 {
                log_c.exp()
            } else {
                0.0
            }
        } else {
            (log_c + (df - 1.0) * s.ln() - df * s * s / 2.0).exp()
        }
    };
    let spread = 12.0 / df.sqrt();
    let (lo, hi) = ((1.0 - spread).max(0.0), 1.0 + spread);
    let by_steepness = ((hi - lo) * scale.max(1.0) / 0.02).ceil() as usize;
    let intervals = by_steepness.clamp(2000, 2_000_000).next_multiple_of(2);
    let h = (hi - lo) / intervals as f64;
    let mut sum = 0.0;
    for k in 0..=intervals {
        let s = lo + k as f64 * h;
        let w = if k == 0 || k == intervals {
            1.0
        } else if k % 2 == 1 {
            4.0
        } else {
            2.0
        };
        sum += w * g(s) * density(s);
    }
    sum * h / 3.0
}

/// The smallest number of pairs (2 … `max_n`) with which a two-sided paired t-test at `alpha`
/// detects a true mean difference of `delta_over_sd` standard deviations of the differences with
/// probability at least `power` ([`power_paired_t`]); `None` beyond `max_n` or for a zero or
/// non-finite effect.
pub fn pairs_needed(delta_over_sd: f64, alpha: f64, power: f64, max_n: usize) -> Option<usize> {
    if !(delta_over_sd.is_finite() && delta_over_sd != 0.0) {
        return None;
    }
    // Power grows with n: bisection over [2, max_n].
    let enough = |n: usize| power_paired_t(delta_over_sd, n, alpha).is_some_and(|p| p >= power);
    if !enough(max_n) {
        return None;
    }
    let (mut lo, mut hi) = (2, max_n);
    if enough(lo) {
        return Some(lo);
    }
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if enough(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// Power of the two-sided paired (one-sample) t-test at level `alpha` with `n` pairs when the
/// true mean difference is `delta_over_sd` standard deviations of the differences.
///
/// Exact: with df = n − 1, critical value c = t_{1−α/2, df} and noncentrality
/// δ = `delta_over_sd`·√n, the statistic is T′ = (Z + δ)/S with Z standard normal and
/// S = √(χ²_df/df) independent, so power = P(T′ > c) + P(T′ < −c)
/// = E_S[Φ(δ − cS) + Φ(−δ − cS)], computed as a 1-D integral over the distribution of S
/// (composite Simpson's rule; absolute error below 1e-7). Both tails are counted, as R's
/// `power.t.test(..., strict = TRUE)`; R's default (`strict = FALSE`) counts only P(T′ > c),
/// smaller by the far tail P(T′ < −c): 6.5e-7 at n = 10, Δ/sd = 1, α = 0.05 (power 0.8030969
/// here, 0.8030962 in R's default).
/// `None` for n < 2, `alpha` outside (0, 1), or a non-finite `delta_over_sd`.
pub fn power_paired_t(delta_over_sd: f64, n: usize, alpha: f64) -> Option<f64> {
    if n < 2 || !(alpha > 0.0 && alpha < 1.0) || !delta_over_sd.is_finite() {
        return None;
    }
    let df = (n - 1) as f64;
    let c = t_critical(alpha, df);
    let delta = delta_over_sd.abs() * (n as f64).sqrt();
    let p = integrate_over_chi(df, c, |s| {
        normal_cdf(delta - c * s) + normal_cdf(-delta - c * s)
    });
    Some(p.clamp(0.0, 1.0))
}

/// Minimum detectable effect of a two-sided paired t-test: the smallest true mean paired
/// difference Δ ≥ 0 that the test at level `alpha` with `n` pairs detects with probability
/// `power`, when the paired differences have standard deviation `sd_diff`.
///
/// Exact (noncentral t, see [`power_paired_t`]): solves power_paired_t(Δ/sd, n, α) = `power`
/// by bisection on Δ/sd to a relative 1e-10, after doubling an upper bracket; returns Δ in the
/// units of `sd_diff`. It is larger than the normal approximation (z_{1−α/2} + z_{power})·sd/√n
/// and close to the central-t approximation (t_{1−α/2,df} + t_{power,df})·sd/√n, slightly above
/// it: at n = 8, α = 0.05, power 0.8 it is 1.15603·sd against 0.99049·sd and 1.15282·sd.
/// `None` for n < 2, `sd_diff` not finite and positive, `alpha` outside (0, 1), or `power`
/// outside (alpha, 1) (power α is reached at Δ = 0).
pub fn paired_mde(sd_diff: f64, n: usize, alpha: f64, power: f64) -> Option<f64> {
    if n < 2 || !(sd_diff.is_finite() && sd_diff > 0.0) || !(alpha > 0.0 && alpha < 1.0) {
        return None;
    }
    if !(power > alpha && power < 1.0) {
        return None;
    }
    let at = |e: f64| power_paired_t(e, n, alpha).expect("n and alpha checked");
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut doublings = 0;
    while at(hi) < power {
        lo = hi;
        hi *= 2.0;
        doublings += 1;
        if doublings > 60 {
            return None;
        }
    }
    for _ in 0..200 {
        if hi - lo <= 1e-10 * hi {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if at(mid) < power {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(hi * sd_diff)
}

#[cfg(test)]
mod pairs_tests {
    use super::*;

    #[test]
    fn pairs_needed_is_the_first_n_with_enough_power() {
        // Δ/sd = 1 at α = 0.05: power 0.803 with 10 pairs (R's power.t.test), less with 9.
        assert_eq!(pairs_needed(1.0, 0.05, 0.8, 1000), Some(10));
        assert!(power_paired_t(1.0, 9, 0.05).unwrap() < 0.8);
        assert_eq!(
            pairs_needed(-1.0, 0.05, 0.8, 1000),
            Some(10),
            "the sign does not matter"
        );
        let small = pairs_needed(0.2, 0.05, 0.8, 1000).unwrap();
        assert!(
            (190..=202).contains(&small),
            "{small}: about (1.96 + 0.84)² / 0.04"
        );
        assert_eq!(pairs_needed(0.01, 0.05, 0.8, 100), None, "beyond max_n");
        assert_eq!(pairs_needed(0.0, 0.05, 0.8, 100), None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn t_quantiles_match_tables() {
        // Two-sided 95 % critical values from any t table.
        assert!(close(t_critical(0.05, 1.0), 12.706, 1e-3));
        assert!(close(t_critical(0.05, 2.0), 4.303, 1e-3));
        assert!(close(t_critical(0.05, 4.0), 2.776, 1e-3));
        assert!(close(t_critical(0.05, 9.0), 2.262, 1e-3));
        assert!(close(t_critical(0.05, 30.0), 2.042, 1e-3));
    }

    #[test]
    fn ci_of_fixed_numbers() {
        // 1, 2, 3, 4, 5: mean 3, s = sqrt(2.5) = 1.5811, t(0.975, 4) = 2.7764,
        // half-width = 2.7764 * 1.5811 / sqrt(5) = 1.9632.
        let e = estimate(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert_eq!(e.n, 5);
        assert!(close(e.mean, 3.0, 1e-12));
        assert!(close(e.std.unwrap(), 2.5f64.sqrt(), 1e-12));
        assert!(close(e.ci95.unwrap(), 1.9632, 1e-4));
        // Two values 10, 20: s = 7.0711, t(0.975, 1) = 12.7062, half-width = 63.531.
        let e = estimate(&[10.0, 20.0]).unwrap();
        assert!(close(e.ci95.unwrap(), 63.531, 1e-2));
        // One value: no interval.
        let e = estimate(&[0.9]).unwrap();
        assert_eq!((e.n, e.std, e.ci95), (1, None, None));
        assert!(estimate(&[]).is_none());
    }

    #[test]
    fn paired_t_test_known_value() {
        // Differences 1, 2, 3, 4: mean 2.5, s = 1.2910, t = 2.5 / (1.2910 / 2) = 3.8730,
        // df = 3, two-sided p = 0.030466 (numerical integration of the t density).
        let a = [10.0, 20.0, 30.0, 40.0];
        let b = [11.0, 22.0, 33.0, 44.0];
        let t = paired_t_test(&a, &b).unwrap();
        assert_eq!(t.kind, TestKind::Paired);
        assert!(close(t.t, 3.872983, 1e-5));
        assert_eq!(t.df, 3.0);
        assert!(close(t.p, 0.030466, 1e-5), "p = {}", t.p);
        assert!(close(t.mean_difference, 2.5, 1e-12));
        // t = 2, df = 10: two-sided p = 0.073388 (numerical integration).
        assert!(close(t_two_sided_p(2.0, 10.0), 0.073388, 1e-5));
        // Constant non-zero differences: p = 0; all zero: p = 1.
        let c = paired_t_test(&[1.0, 2.0], &[0.0, 1.0]).unwrap();
        assert_eq!((c.p, c.t), (0.0, f64::NEG_INFINITY));
        assert_eq!(paired_t_test(&[1.0, 2.0], &[1.0, 2.0]).unwrap().p, 1.0);
        assert!(paired_t_test(&[1.0], &[2.0]).is_none());
    }

    #[test]
    fn welch_t_test_known_value() {
        // a = 1..5 (mean 3, var 2.5), b = 2, 4, 6, 8, 10 (mean 6, var 10):
        // se² = 0.5 + 2 = 2.5, t = 3 / 1.5811 = 1.897367,
        // df = 2.5² / (0.25/4 + 4/4) = 5.882353, p = 0.107531 (numerical integration of the t density).
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        let b = [2.0, 4.0, 6.0, 8.0, 10.0];
        let t = welch_t_test(&a, &b).unwrap();
        assert!(close(t.t, 1.897367, 1e-5));
        assert!(close(t.df, 5.882353, 1e-5));
        assert!(close(t.p, 0.107531, 1e-5), "p = {}", t.p);
    }

    #[test]
    fn relative_change_and_rolling_mean() {
        // The paper: 204 → 85 collisions is −58.3 %.
        assert!(close(
            relative_change(204.0, 85.0).unwrap(),
            -0.583333,
            1e-6
        ));
        assert!(close(
            relative_change(204.0, 167.0).unwrap(),
            -0.181373,
            1e-6
        ));
        assert_eq!(relative_change(0.0, 3.0), None);
        assert_eq!(
            rolling_mean(&[1.0, 2.0, 3.0, 4.0, 5.0], 2),
            vec![1.0, 1.5, 2.5, 3.5, 4.5]
        );
        assert_eq!(rolling_mean(&[2.0, 4.0], 100), vec![2.0, 3.0]);
    }

    #[test]
    fn mode_prefers_earliest_on_ties() {
        assert_eq!(mode(&[7, 3, 3, 7, 1]), Some((7, 2)));
        assert_eq!(mode(&[1, 2, 2]), Some((2, 2)));
        assert_eq!(mode::<u8>(&[]), None);
    }

    #[test]
    fn population_and_rolling_mean_std() {
        // 1..5: mean 3, Σ(x − 3)² = 10, population variance 2.
        assert!(close(
            population_std(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap(),
            2f64.sqrt(),
            1e-12
        ));
        assert_eq!(population_std(&[]), None);
        assert_eq!(population_std(&[4.0]), Some(0.0));
        // Full 2-windows of 1..5: 1.5, 2.5, 3.5, 4.5 (mean 3, the start's lone 1 left out);
        // deviations ±0.5, ±1.5: variance (0.25 + 2.25) · 2 / 4 = 1.25.
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert!(close(
            rolling_mean_std(&v, 2).unwrap(),
            1.25f64.sqrt(),
            1e-12
        ));
        // Window 1 is the per-tick population std; one full window has std 0.
        assert!(close(rolling_mean_std(&v, 1).unwrap(), 2f64.sqrt(), 1e-12));
        assert_eq!(rolling_mean_std(&v, 5), Some(0.0));
        assert_eq!(rolling_mean_std(&v, 6), None);
        assert_eq!(rolling_mean_std(&v, 0), None);
        // 3-windows of 0, 3, 0, 3, 0, 3: means 1, 2, 1, 2: std 0.5.
        let alt = [0.0, 3.0, 0.0, 3.0, 0.0, 3.0];
        assert!(close(rolling_mean_std(&alt, 3).unwrap(), 0.5, 1e-12));
    }

    #[test]
    fn wilcoxon_exact_known_values() {
        // n = 8, all positive and distinct: W+ = 36 is the maximum, P(W+ ≥ 36) = 1/256.
        let w = wilcoxon_signed_rank(&[0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]).unwrap();
        assert_eq!((w.n, w.w_plus, w.method), (8, 36.0, WilcoxonMethod::Exact));
        assert_eq!(w.p_two_sided, 2.0 / 256.0);
        // n = 5 all positive: 2/32.
        let w = wilcoxon_signed_rank(&[3.0, 1.0, 4.0, 1.5, 9.0]).unwrap();
        assert_eq!((w.n, w.w_plus), (5, 15.0));
        assert_eq!(w.p_two_sided, 0.0625);
        // 1, −2, 3, 4: W+ = 1 + 3 + 4 = 8. Of the 16 sign patterns, W+ ≥ 8 for the 3 whose
        // negative ranks sum to ≤ 2 ({}, {1}, {2}); W+ ≤ 8 for 14. p = 2 · 3/16 = 0.375.
        let w = wilcoxon_signed_rank(&[1.0, -2.0, 3.0, 4.0]).unwrap();
        assert_eq!((w.n, w.w_plus, w.method), (4, 8.0, WilcoxonMethod::Exact));
        assert_eq!(w.p_two_sided, 0.375);
        // Zeros are dropped: the same test with two zeros added.
        let z = wilcoxon_signed_rank(&[0.0, 1.0, -2.0, 0.0, 3.0, 4.0]).unwrap();
        assert_eq!(z, w);
        // 1, 2, −3: W+ = 3, the centre of the null distribution (counts 1, 1, 1, 2, 1, 1, 1 over
        // W+ = 0..6): p = 2 · min(P(W+ ≤ 3), P(W+ ≥ 3)) = 2 · 5/8, capped at 1.
        assert_eq!(
            wilcoxon_signed_rank(&[1.0, 2.0, -3.0]).unwrap().p_two_sided,
            1.0
        );
        // One difference: p = 2 · ½ = 1.
        assert_eq!(wilcoxon_signed_rank(&[5.0]).unwrap().p_two_sided, 1.0);
        assert_eq!(wilcoxon_signed_rank(&[]), None);
        assert_eq!(wilcoxon_signed_rank(&[0.0, 0.0]), None);
        assert_eq!(wilcoxon_signed_rank(&[1.0, f64::NAN]), None);
    }

    #[test]
    fn wilcoxon_null_distribution_counts() {
        // n = 4: subset sums of {1, 2, 3, 4}.
        assert_eq!(signed_rank_counts(4), vec![1, 1, 1, 2, 2, 2, 2, 2, 1, 1, 1]);
        // n = 50: 2⁵⁰ subsets in all, symmetric.
        let c = signed_rank_counts(50);
        assert_eq!(c.iter().sum::<u64>(), 1u64 << 50);
        assert!(c.iter().eq(c.iter().rev()));
    }

    #[test]
    fn wilcoxon_normal_with_ties_by_hand() {
        // −1, 2, 2, 3, 3, 3: ranks 1; 2.5, 2.5; 5, 5, 5. W+ = 2.5·2 + 5·3 = 20.
        // E = 6·7/4 = 10.5; Var = 6·7·13/24 − ((2³−2) + (3³−3))/48 = 22.75 − 0.625 = 22.125;
        // z = (20 − 10.5 − 0.5)/√22.125 = 1.913378, p = 2(1 − Φ(z)) = 0.0556996 (erfc to
        // 30 digits).
        let w = wilcoxon_signed_rank(&[-1.0, 2.0, 2.0, 3.0, 3.0, 3.0]).unwrap();
        assert_eq!((w.n, w.w_plus, w.method), (6, 20.0, WilcoxonMethod::Normal));
        assert!(
            close(w.p_two_sided, 0.0556996259666, 1e-10),
            "{}",
            w.p_two_sided
        );
        // n > 50 without ties also goes normal: 1..=60 all positive, W+ = 1830, E = 915,
        // Var = 60·61·121/24 = 18452.5, z = 914.5/135.84 = 6.73: p ≈ 1.7e-11.
        let big: Vec<f64> = (1..=60).map(f64::from).collect();
        let w = wilcoxon_signed_rank(&big).unwrap();
        assert_eq!(
            (w.n, w.w_plus, w.method),
            (60, 1830.0, WilcoxonMethod::Normal)
        );
        let z = 914.5 / 18452.5f64.sqrt();
        assert!(close(
            w.p_two_sided,
            statrs::function::erf::erfc(z / 2f64.sqrt()),
            1e-20
        ));
        // At the mean with ties: the continuity correction is floored, p = 1.
        let w = wilcoxon_signed_rank(&[1.0, -1.0]).unwrap();
        assert_eq!(
            (w.w_plus, w.method, w.p_two_sided),
            (1.5, WilcoxonMethod::Normal, 1.0)
        );
    }

    #[test]
    fn wilcoxon_symmetric_and_bounded() {
        let cases: [&[f64]; 5] = [
            &[1.0, -2.0, 3.0, 4.0],
            &[0.3, -0.1, 0.7, 0.2, -0.9, 1.4, 0.0, 2.2],
            &[-1.0, 2.0, 2.0, 3.0, 3.0, 3.0],
            &[5.0],
            &[1.0, 2.0, -3.0],
        ];
        for d in cases {
            let w = wilcoxon_signed_rank(d).unwrap();
            let neg: Vec<f64> = d.iter().map(|x| -x).collect();
            let v = wilcoxon_signed_rank(&neg).unwrap();
            assert_eq!(w.p_two_sided, v.p_two_sided, "{d:?}");
            assert_eq!(w.w_plus + v.w_plus, (w.n * (w.n + 1)) as f64 / 2.0);
            assert!(w.p_two_sided > 0.0 && w.p_two_sided <= 1.0);
        }
    }

    #[test]
    fn holm_textbook_example() {
        // Sorted 0.005, 0.01, 0.03, 0.04 × 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 → monotone 0.06.
        let adj = holm(&[Some(0.01), Some(0.04), Some(0.03), Some(0.005)]);
        let want = [0.03, 0.06, 0.06, 0.02];
        for (a, w) in adj.iter().zip(want) {
            assert!(close(a.unwrap(), w, 1e-15), "{adj:?}");
        }
        // None entries stay None and do not count in m.
        let adj = holm(&[None, Some(0.01), Some(0.04), None, Some(0.03), Some(0.005)]);
        assert_eq!((adj[0], adj[3]), (None, None));
        assert!(close(adj[2].unwrap(), 0.06, 1e-15));
        assert!(close(adj[5].unwrap(), 0.02, 1e-15));
        // A single p is unchanged; capped at 1; empty stays empty.
        assert_eq!(holm(&[Some(0.2)]), vec![Some(0.2)]);
        assert_eq!(holm(&[Some(0.6), Some(0.7)]), vec![Some(1.0), Some(1.0)]);
        assert!(holm(&[]).is_empty());
        assert_eq!(holm(&[None]), vec![None]);
    }

    #[test]
    fn holm_is_monotone_and_not_below_raw() {
        let raw = [0.2, 0.001, 0.04, 0.04, 0.5, 0.013, 0.9, 0.0101];
        let adj: Vec<f64> = holm(&raw.map(Some))
            .into_iter()
            .map(Option::unwrap)
            .collect();
        let mut order: Vec<usize> = (0..raw.len()).collect();
        order.sort_by(|a, b| raw[*a].total_cmp(&raw[*b]));
        for w in order.windows(2) {
            assert!(adj[w[0]] <= adj[w[1]], "{adj:?}");
        }
        for (a, r) in adj.iter().zip(raw) {
            assert!(*a >= r && *a <= 1.0);
        }
        // Tied raw p-values get the same adjusted value.
        assert_eq!(adj[2], adj[3]);
    }

    #[test]
    fn chi_density_integrates_to_one() {
        for df in [1.0, 2.0, 3.0, 7.0, 49.0, 1000.0, 100_000.0] {
            let total = integrate_over_chi(df, 1.0, |_| 1.0);
            assert!(close(total, 1.0, 1e-10), "df {df}: {total}");
            // E[S²] = 1.
            let second = integrate_over_chi(df, 1.0, |s| s * s);
            assert!(close(second, 1.0, 1e-10), "df {df}: {second}");
        }
    }

    #[test]
    fn power_matches_references() {
        // R: power.t.test(n = 10, delta = 1, type = "one.sample") = 0.8030962 (upper tail only);
        // with the far tail (6.479e-7) 0.80309686 (30-digit quadrature).
        let p = power_paired_t(1.0, 10, 0.05).unwrap();
        assert!(close(p, 0.8031, 1e-4));
        assert!(close(p, 0.803096857, 1e-8), "{p}");
        // Further 30-digit references (mpmath, both tails).
        assert!(close(
            power_paired_t(1.5, 4, 0.05).unwrap(),
            0.532792607,
            1e-8
        ));
        assert!(close(
            power_paired_t(0.5, 20, 0.01).unwrap(),
            0.297346078,
            1e-8
        ));
        // No effect: power = α. The sign of the effect does not matter.
        for n in [2, 3, 6, 30, 500] {
            let p = power_paired_t(0.0, n, 0.05).unwrap();
            assert!(close(p, 0.05, 1e-9), "n {n}: {p}");
        }
        assert_eq!(power_paired_t(-0.7, 9, 0.05), power_paired_t(0.7, 9, 0.05));
        assert!(power_paired_t(1.0, 1, 0.05).is_none());
        assert!(power_paired_t(1.0, 5, 0.0).is_none());
        assert!(power_paired_t(f64::NAN, 5, 0.05).is_none());
    }

    #[test]
    fn power_matches_monte_carlo() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20240611);
        let trials = 100_000;
        for (n, effect, alpha) in [(10usize, 1.0, 0.05), (4, 1.5, 0.05), (3, 0.8, 0.2)] {
            let c = t_critical(alpha, (n - 1) as f64);
            let mut d = vec![0.0; n];
            let mut rejected = 0usize;
            for _ in 0..trials {
                for x in d.iter_mut() {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    *x = effect + z;
                }
                let t = mean(&d).unwrap() / (sample_std(&d).unwrap() / (n as f64).sqrt());
                rejected += usize::from(t.abs() > c);
            }
            let simulated = rejected as f64 / trials as f64;
            let p = power_paired_t(effect, n, alpha).unwrap();
            // 4.5 binomial standard errors (about 0.006 at p = 0.8).
            let tol = 4.5 * (p * (1.0 - p) / trials as f64).sqrt();
            assert!(
                close(simulated, p, tol),
                "n {n}: simulated {simulated}, computed {p}, tolerance {tol}"
            );
        }
    }

    #[test]
    fn mde_between_approximations() {
        let (n, alpha, power, sd) = (8usize, 0.05, 0.8, 2.5);
        let mde = paired_mde(sd, n, alpha, power).unwrap();
        let normal = statrs::distribution::Normal::new(0.0, 1.0).unwrap();
        let z = normal.inverse_cdf(1.0 - alpha / 2.0) + normal.inverse_cdf(power);
        let t = StudentsT::new(0.0, 1.0, (n - 1) as f64).unwrap();
        let tt = t.inverse_cdf(1.0 - alpha / 2.0) + t.inverse_cdf(power);
        let root_n = (n as f64).sqrt();
        assert!(mde > z * sd / root_n, "{mde}");
        assert!(mde < tt * sd / root_n + 0.01 * sd, "{mde}");
        // 30-digit reference (mpmath root of the two-tailed power): 1.15603468 · sd.
        assert!(close(mde / sd, 1.15603468, 1e-7), "{}", mde / sd);
        // It solves the power equation and scales with sd.
        assert!(close(
            power_paired_t(mde / sd, n, alpha).unwrap(),
            power,
            1e-9
        ));
        assert!(close(
            paired_mde(1.0, n, alpha, power).unwrap() * sd,
            mde,
            1e-9
        ));
        // n = 2 needs a large effect (c = 12.71) but still converges.
        let m2 = paired_mde(1.0, 2, 0.05, 0.8).unwrap();
        assert!(
            close(power_paired_t(m2, 2, 0.05).unwrap(), 0.8, 1e-7),
            "{m2}"
        );
        assert_eq!(paired_mde(1.0, 1, alpha, power), None);
        assert_eq!(paired_mde(0.0, n, alpha, power), None);
        assert_eq!(paired_mde(f64::INFINITY, n, alpha, power), None);
        assert_eq!(paired_mde(1.0, n, alpha, 0.04), None);
        assert_eq!(paired_mde(1.0, n, alpha, 1.0), None);
    }

    #[test]
    fn sign_flip_exact_hand_cases() {
        // n = 8, all positive: only the observed signs and their mirror image reach |Σ| = 36.
        let s = sign_flip_test(&[0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]).unwrap();
        assert_eq!(
            (s.n, s.method, s.assignments),
            (8, SignFlipMethod::Exact, 256)
        );
        assert_eq!(s.p_two_sided, 2.0 / 256.0);
        assert_eq!(s.min_p, 2.0 / 256.0);
        assert!(close(s.mean_difference, 2.25, 1e-12));
        // 1, −2, 3, 4: Σ = 6 = 10 − 2·(sum of the negated values). |Σ| ≥ 6 when the negated
        // set sums to ≤ 2 ({}, {1}, {2}) or ≥ 8 ({1,3,4}, {2,3,4}, {1,2,3,4}): 6 of 16.
        let s = sign_flip_test(&[1.0, -2.0, 3.0, 4.0]).unwrap();
        assert_eq!(s.p_two_sided, 6.0 / 16.0);
        // Ties in |Σ| count as extreme: 1, 1 has Σ = 2; ±2 reached by 2 of 4 assignments.
        assert_eq!(sign_flip_test(&[1.0, 1.0]).unwrap().p_two_sided, 0.5);
        // Zero differences: flipping them changes nothing. 0, 0, 5: every assignment has |Σ| = 5.
        assert_eq!(sign_flip_test(&[0.0, 0.0, 5.0]).unwrap().p_two_sided, 1.0);
        // 3 non-zero of 5: p ≥ 2/2³ (the zeros only duplicate assignments).
        let s = sign_flip_test(&[0.0, 2.0, 3.0, 0.0, 4.0]).unwrap();
        assert_eq!(s.p_two_sided, 0.25);
        assert_eq!(s.min_p, 2.0 / 32.0);
        assert_eq!(sign_flip_test(&[0.0, 0.0]).unwrap().p_two_sided, 1.0);
        assert_eq!(sign_flip_test(&[7.0]).unwrap().p_two_sided, 1.0);
        // Non-integer sums: 0.1 + 0.2 and 0.3 are the same |Σ| up to rounding.
        // 0.1, 0.2, −0.3: Σ = 0, every assignment is at least as extreme.
        assert_eq!(sign_flip_test(&[0.1, 0.2, -0.3]).unwrap().p_two_sided, 1.0);
        // 0.1, 0.2, 0.3: Σ = 0.6 for +++ and −−−; +−+... only those two: 2/8.
        assert_eq!(sign_flip_test(&[0.1, 0.2, 0.3]).unwrap().p_two_sided, 0.25);
        assert_eq!(sign_flip_test(&[]), None);
        assert_eq!(sign_flip_test(&[1.0, f64::NAN]), None);
        // Symmetric in the sign of the differences.
        let d = [3.0, -1.0, 4.0, 1.0, -5.0, 9.0, 2.0, 6.0, -5.0, 3.0];
        let neg: Vec<f64> = d.iter().map(|x| -x).collect();
        assert_eq!(
            sign_flip_test(&d).unwrap().p_two_sided,
            sign_flip_test(&neg).unwrap().p_two_sided
        );
    }

    #[test]
    fn sign_flip_smallest_p_and_holm() {
        // The design fact behind the report's statement: with 8 pairs and 11 comparisons no
        // exact test passes Holm at 0.05 (11 · 2/256 = 0.086), with 6 it can (0.047).
        assert_eq!(sign_flip_min_p(8), 2.0 / 256.0);
        assert!(11.0 * sign_flip_min_p(8) > 0.05);
        assert!(6.0 * sign_flip_min_p(8) < 0.05);
        assert_eq!(sign_flip_min_p(1), 1.0);
        assert_eq!(sign_flip_min_p(0), 1.0);
        assert_eq!(sign_flip_min_p(21), 1.0 / 100_001.0);
    }

    /// The exact p by brute force over every sign vector (any n), for the Monte Carlo check.
    fn brute_sign_flip(d: &[f64]) -> f64 {
        let n = d.len();
        let obs: f64 = d.iter().sum::<f64>().abs();
        let count = (0..1u64 << n)
            .filter(|mask| {
                let s: f64 = d
                    .iter()
                    .enumerate()
                    .map(|(i, x)| if mask >> i & 1 == 1 { -x } else { *x })
                    .sum();
                s.abs() >= obs - 1e-9
            })
            .count();
        count as f64 / (1u64 << n) as f64
    }

    #[test]
    fn sign_flip_exact_matches_brute_force_and_monte_carlo_beyond() {
        let d = [
            2.0, -1.0, 3.0, 1.0, -4.0, 2.0, 5.0, 1.0, -1.0, 3.0, 2.0, 0.0,
        ];
        assert_eq!(sign_flip_test(&d).unwrap().p_two_sided, brute_sign_flip(&d));
        // 22 pairs: Monte Carlo, within 4.5 binomial standard errors of the exact value.
        let d: Vec<f64> = (0..22)
            .map(|i| ((i * 7) % 11) as f64 - 6.0 + 0.25 * i as f64)
            .collect();
        let exact = brute_sign_flip(&d);
        let s = sign_flip_test(&d).unwrap();
        assert_eq!(
            (s.method, s.assignments),
            (SignFlipMethod::MonteCarlo, SIGN_FLIP_DRAWS)
        );
        let se = (exact * (1.0 - exact) / SIGN_FLIP_DRAWS as f64).sqrt();
        // By meet-in-the-middle over the two halves: 226 700 of the 2²² assignments.
        assert!(close(exact, 0.054049491882, 1e-9), "{exact}");
        assert!(
            close(s.p_two_sided, exact, 4.5 * se + 1e-5),
            "{} {exact}",
            s.p_two_sided
        );
        // Seeded: the same p every time. 25 all-positive: none of the draws is as extreme.
        assert_eq!(sign_flip_test(&d), Some(s));
        let all: Vec<f64> = (1..=25).map(f64::from).collect();
        assert_eq!(
            sign_flip_test(&all).unwrap().p_two_sided,
            1.0 / (SIGN_FLIP_DRAWS as f64 + 1.0)
        );
    }

    #[test]
    fn correlation_and_variance_removed() {
        let a = [1.0, 2.0, 3.0, 4.0];
        assert!(close(
            correlation(&a, &[2.0, 4.0, 6.0, 8.0]).unwrap(),
            1.0,
            1e-12
        ));
        assert!(close(
            correlation(&a, &[4.0, 3.0, 2.0, 1.0]).unwrap(),
            -1.0,
            1e-12
        ));
        // 1, 2, 3, 4 against 1, 3, 2, 4: deviations −1.5, −0.5, 0.5, 1.5 and −1.5, 0.5, −0.5,
        // 1.5: Σ dx·dy = 2.25 − 0.25 − 0.25 + 2.25 = 4, Σdx² = Σdy² = 5: r = 0.8.
        assert!(close(
            correlation(&a, &[1.0, 3.0, 2.0, 4.0]).unwrap(),
            0.8,
            1e-12
        ));
        assert_eq!(correlation(&a, &[1.0, 1.0, 1.0, 1.0]), None);
        assert_eq!(correlation(&[1.0], &[2.0]), None);
        assert_eq!(
            correlation(&[1.0, 2.0], &[5.0, 3.0]),
            None,
            "two pairs: always ±1"
        );
        // Equal variances: the variance removed is r. Var(a) = Var(b) = 5/3, Var(b − a) =
        // Var(0, 1, −1, 0) = 2/3: 1 − (2/3)/(10/3) = 0.8.
        assert!(close(
            variance_removed(&a, &[1.0, 3.0, 2.0, 4.0]).unwrap(),
            0.8,
            1e-12
        ));
        // A constant shift removes all of it; anti-correlation adds variance.
        assert!(close(
            variance_removed(&a, &[11.0, 12.0, 13.0, 14.0]).unwrap(),
            1.0,
            1e-12
        ));
        assert!(close(
            variance_removed(&a, &[4.0, 3.0, 2.0, 1.0]).unwrap(),
            -1.0,
            1e-12
        ));
        assert_eq!(variance_removed(&[1.0, 1.0], &[2.0, 2.0]), None);
    }

    #[test]
    fn relative_change_has_the_sign_of_the_difference() {
        // A negative baseline (a reward of −0.3755 against −0.3848 is worse, a fall).
        assert!(close(
            relative_change(-0.3755, -0.3848).unwrap(),
            -0.0093 / 0.3755,
            1e-12
        ));
        assert!(relative_change(-2.0, -1.0).unwrap() > 0.0);
        assert!(relative_change(2.0, 1.0).unwrap() < 0.0);
    }

    #[test]
    fn fieller_interval_by_hand() {
        // a = 10, 12, 14, 16; b = 8, 9, 12, 11: ā = 13, b̄ = 10; s_aa = 20/3, s_bb = 10/3,
        // s_ab = 4; over n = 4: v11 = 5/3, v22 = 5/6, v12 = 1. t = t(0.975, 3) = 3.1824463;
        // (169 − 5/3 t²) ρ² − 2 (130 − t²) ρ + (100 − 5/6 t²) ≤ 0 has the roots
        // ρ = 0.6499312, 0.9260876: the change lies in [−35.01 %, −7.39 %] (estimate −23.1 %).
        let a = [10.0, 12.0, 14.0, 16.0];
        let b = [8.0, 9.0, 12.0, 11.0];
        let i = fieller_change(&a, &b, 0.05).unwrap();
        assert!(close(i.lo, -0.350068849, 1e-6), "{i:?}");
        assert!(close(i.hi, -0.073912365, 1e-6), "{i:?}");
        // It excludes 0 as the paired t-test's interval of the difference, −3 ± 2.25, does.
        let t = paired_t_test(&a, &b).unwrap();
        assert!(t.p < 0.05);
        // A negative baseline: the same ratio, the change of the other sign (b̄ − ā = +3).
        let (na, nb): (Vec<f64>, Vec<f64>) = (
            a.iter().map(|x| -x).collect(),
            b.iter().map(|x| -x).collect(),
        );
        let j = fieller_change(&na, &nb, 0.05).unwrap();
        assert!(
            close(j.lo, 0.073912365, 1e-6) && close(j.hi, 0.350068849, 1e-6),
            "{j:?}"
        );
        // No spread: the interval is the point estimate.
        let k = fieller_change(&[10.0, 10.0], &[5.0, 5.0], 0.05).unwrap();
        assert!(
            close(k.lo, -0.5, 1e-12) && close(k.hi, -0.5, 1e-12),
            "{k:?}"
        );
        // A baseline mean indistinguishable from 0: unbounded, None.
        assert_eq!(
            fieller_change(&[-1.0, 2.0, -1.5, 1.0], &[1.0, 2.0, 3.0, 4.0], 0.05),
            None
        );
        assert_eq!(fieller_change(&[1.0], &[2.0], 0.05), None);
        assert_eq!(fieller_change(&[1.0, -1.0], &[2.0, 3.0], 0.05), None);
    }

    #[test]
    fn bootstrap_interval_of_the_change() {
        // Every pair changes by −50 %: so does every resample.
        let a = [10.0, 20.0, 30.0, 40.0];
        let half: Vec<f64> = a.iter().map(|x| x / 2.0).collect();
        let i = bootstrap_change(&a, &half, 0.05, 1000, 1).unwrap();
        assert!(
            close(i.lo, -0.5, 1e-12) && close(i.hi, -0.5, 1e-12),
            "{i:?}"
        );
        assert_eq!((i.resamples, i.undefined, i.seed), (1000, 0, 1));
        // Two pairs with changes −50 % and +100 % of equal baselines: a resample's change is
        // one of −50 %, +25 %, +100 % with probabilities ¼, ½, ¼; the 2.5 % and 97.5 %
        // quantiles are the extremes.
        let j = bootstrap_change(&[10.0, 10.0], &[5.0, 20.0], 0.05, 4000, 7).unwrap();
        assert!(close(j.lo, -0.5, 1e-12) && close(j.hi, 1.0, 1e-12), "{j:?}");
        // Seeded: the same interval again; within the range of the per-pair changes.
        let (x, y) = ([349.0, 300.0, 420.0, 316.0], [281.0, 310.0, 350.0, 240.0]);
        let k = bootstrap_change(&x, &y, 0.05, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED).unwrap();
        assert_eq!(
            bootstrap_change(&x, &y, 0.05, BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED),
            Some(k.clone())
        );
        assert!(k.lo < k.hi && k.lo >= -0.25 && k.hi <= 0.04, "{k:?}");
        // Resamples with a zero baseline mean are left out and counted.
        let z = bootstrap_change(&[0.0, 0.0, 1.0], &[1.0, 2.0, 3.0], 0.05, 1000, 3).unwrap();
        assert!(z.undefined > 0 && z.undefined < 1000, "{z:?}");
        assert_eq!(
            bootstrap_change(&[0.0, 0.0], &[1.0, 2.0], 0.05, 100, 3),
            None
        );
        assert_eq!(bootstrap_change(&[1.0], &[2.0], 0.05, 100, 3), None);
        assert_eq!(quantile_sorted(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.25), 2.0);
        assert_eq!(quantile_sorted(&[1.0, 2.0], 0.5), 1.5);
    }
}
