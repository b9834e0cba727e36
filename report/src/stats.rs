//! Statistics over seeds: mean with a 95 % confidence interval (Student's t), paired and Welch
//! t-tests, the Wilcoxon signed-rank test, Holm–Bonferroni adjustment, the power and minimum
//! detectable effect of the paired t-test, relative change, rolling mean and its spread. (The
//! optimum segment is `arena_records::optimum_segment`.)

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

/// Relative change of `new` against `base`, (new − base) / base; `None` when base is 0.
pub fn relative_change(base: f64, new: f64) -> Option<f64> {
    (base != 0.0).then(|| (new - base) / base)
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
}
