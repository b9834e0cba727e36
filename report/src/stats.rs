//! Statistics over seeds: mean with a 95 % confidence interval (Student's t), paired and Welch
//! t-tests, relative change, rolling mean. (The optimum segment is `arena_records::optimum_segment`.)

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
}
