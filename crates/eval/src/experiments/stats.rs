//! Descriptive statistics and the two significance tests of the accuracy experiment.
//!
//! The paper reports that the calibrated and uncalibrated error distributions do not differ
//! significantly (P = 0.304) without naming its test, so both the usual candidates are here:
//! the Mann–Whitney U test (rank-based; normal approximation with the tie correction and the
//! continuity correction, two-sided, as SciPy's `mannwhitneyu(method="asymptotic")`) and
//! Welch's t-test (unequal variances; Welch–Satterthwaite degrees of freedom; two-sided P from
//! Student's t distribution). The distributions come from `statrs`. Quantiles interpolate
//! linearly between order statistics (NumPy's default).

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Arithmetic mean (`NaN` for an empty slice).
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample variance with `n - 1` in the denominator (`NaN` for fewer than 2 values).
pub fn variance(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return f64::NAN;
    }
    let m = mean(xs);
    xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64
}

/// Sample standard deviation (`n - 1`; `NaN` for fewer than 2 values).
pub fn sd(xs: &[f64]) -> f64 {
    variance(xs).sqrt()
}

fn sorted(xs: &[f64]) -> Vec<f64> {
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    s
}

/// Quantile `q` in `[0, 1]` of already sorted values, linear interpolation between order
/// statistics (NumPy's default method). `NaN` for an empty slice.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Quantile `q` in `[0, 1]` (see [`quantile_sorted`]).
pub fn quantile(xs: &[f64], q: f64) -> f64 {
    quantile_sorted(&sorted(xs), q)
}

/// Median (the 0.5 quantile).
pub fn median(xs: &[f64]) -> f64 {
    quantile(xs, 0.5)
}

/// The numbers a box plot and a table need.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Count.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Sample standard deviation.
    pub sd: f64,
    /// Smallest value.
    pub min: f64,
    /// First quartile.
    pub q1: f64,
    /// Third quartile.
    pub q3: f64,
    /// Largest value.
    pub max: f64,
}

impl Summary {
    /// Summarise `xs`.
    pub fn of(xs: &[f64]) -> Summary {
        let s = sorted(xs);
        Summary {
            n: s.len(),
            mean: mean(&s),
            median: quantile_sorted(&s, 0.5),
            sd: sd(&s),
            min: s.first().copied().unwrap_or(f64::NAN),
            q1: quantile_sorted(&s, 0.25),
            q3: quantile_sorted(&s, 0.75),
            max: s.last().copied().unwrap_or(f64::NAN),
        }
    }
}

/// Result of a two-sample test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestResult {
    /// The statistic (U of the first sample, or Welch's t).
    pub statistic: f64,
    /// Degrees of freedom (Welch) or the z score (Mann–Whitney).
    pub df_or_z: f64,
    /// Two-sided P-value.
    pub p_value: f64,
}

/// Mann–Whitney U test of `x` against `y`, two-sided, normal approximation with the tie
/// correction and the continuity correction. The statistic is `U` of `x` (SciPy's
/// convention); `df_or_z` holds the corrected z score. `NaN`s when a sample is empty.
pub fn mann_whitney_u(x: &[f64], y: &[f64]) -> TestResult {
    let (n1, n2) = (x.len(), y.len());
    if n1 == 0 || n2 == 0 {
        return TestResult { statistic: f64::NAN, df_or_z: f64::NAN, p_value: f64::NAN };
    }
    let mut all: Vec<(f64, bool)> = x.iter().map(|&v| (v, true)).chain(y.iter().map(|&v| (v, false))).collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = all.len();
    let mut rank_sum_x = 0.0;
    let mut tie_term = 0.0;
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && all[j].0 == all[i].0 {
            j += 1;
        }
        // Values i..j share the average of ranks i+1..=j.
        let avg_rank = (i + 1 + j) as f64 / 2.0;
        let t = (j - i) as f64;
        tie_term += t * t * t - t;
        rank_sum_x += avg_rank * all[i..j].iter().filter(|e| e.1).count() as f64;
        i = j;
    }
    let (n1f, n2f, nf) = (n1 as f64, n2 as f64, n as f64);
    let u1 = rank_sum_x - n1f * (n1f + 1.0) / 2.0;
    let mu = n1f * n2f / 2.0;
    let var = n1f * n2f / 12.0 * ((nf + 1.0) - tie_term / (nf * (nf - 1.0)));
    let u = u1.max(n1f * n2f - u1);
    if var <= 0.0 {
        return TestResult { statistic: u1, df_or_z: 0.0, p_value: 1.0 };
    }
    let z = (u - mu - 0.5) / var.sqrt();
    // Two-sided normal tail: 2 (1 - Phi(z)) = erfc(z / sqrt 2).
    let p = statrs::function::erf::erfc(z / std::f64::consts::SQRT_2).min(1.0);
    TestResult { statistic: u1, df_or_z: z, p_value: p }
}

/// Welch's unequal-variance t-test of `x` against `y`, two-sided. `df_or_z` holds the
/// Welch–Satterthwaite degrees of freedom. `NaN`s when a sample has fewer than 2 values;
/// `P = 1` when both samples have zero variance and equal means.
pub fn welch_t(x: &[f64], y: &[f64]) -> TestResult {
    if x.len() < 2 || y.len() < 2 {
        return TestResult { statistic: f64::NAN, df_or_z: f64::NAN, p_value: f64::NAN };
    }
    let (n1, n2) = (x.len() as f64, y.len() as f64);
    let (a, b) = (variance(x) / n1, variance(y) / n2);
    let diff = mean(x) - mean(y);
    let se2 = a + b;
    if se2 == 0.0 {
        let p = if diff == 0.0 { 1.0 } else { 0.0 };
        return TestResult {
            statistic: if diff == 0.0 { 0.0 } else { diff.signum() * f64::INFINITY },
            df_or_z: f64::NAN,
            p_value: p,
        };
    }
    let t = diff / se2.sqrt();
    let df = se2 * se2 / (a * a / (n1 - 1.0) + b * b / (n2 - 1.0));
    TestResult { statistic: t, df_or_z: df, p_value: student_t_two_sided_p(t, df) }
}

/// Two-sided P-value of Student's t distribution with `df` degrees of freedom:
/// `P(|T| >= |t|)`. `NaN` for a `NaN` t or a `df` that is not positive.
pub fn student_t_two_sided_p(t: f64, df: f64) -> f64 {
    if !t.is_finite() {
        return if t.is_nan() { f64::NAN } else { 0.0 };
    }
    match StudentsT::new(0.0, 1.0, df) {
        Ok(dist) => (2.0 * dist.sf(t.abs())).min(1.0),
        Err(_) => f64::NAN,
    }
}

/// The regularized incomplete beta function `I_x(a, b)` for `a, b > 0`, `x` in `[0, 1]`
/// (`NaN` outside), from `statrs`.
pub fn regularized_incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    statrs::function::beta::checked_beta_reg(a, b, x).unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300) || (a - b).abs() < 1e-14
    }

    #[test]
    fn descriptive_by_hand() {
        let xs = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(mean(&xs), 2.5);
        assert_eq!(median(&xs), 2.5);
        assert!((variance(&xs) - 5.0 / 3.0).abs() < 1e-15);
        assert_eq!(quantile(&xs, 0.25), 1.75);
        assert_eq!(quantile(&xs, 1.0), 4.0);
        let s = Summary::of(&xs);
        assert_eq!((s.min, s.q1, s.q3, s.max, s.n), (1.0, 1.75, 3.25, 4.0, 4));
        assert!(mean(&[]).is_nan() && sd(&[1.0]).is_nan() && median(&[]).is_nan());
    }

    #[test]
    fn incomplete_beta_by_hand() {
        // I_0.4(2, 3) = P(Binomial(4, 0.4) >= 2) = 1 - 0.6^4 - 4 * 0.4 * 0.6^3 = 0.5248.
        assert!((regularized_incomplete_beta(2.0, 3.0, 0.4) - 0.5248).abs() < 1e-14);
        // I_x(1, 1) = x.
        assert!((regularized_incomplete_beta(1.0, 1.0, 0.3) - 0.3).abs() < 1e-15);
        // I_x(1/2, 1/2) = 2/pi asin(sqrt x).
        let want = 2.0 / std::f64::consts::PI * 0.3f64.sqrt().asin();
        assert!((regularized_incomplete_beta(0.5, 0.5, 0.3) - want).abs() < 1e-13);
        assert!(regularized_incomplete_beta(-1.0, 1.0, 0.5).is_nan());
        // t with 1 degree of freedom is Cauchy: P(|T| >= 1) = 0.5.
        assert!((student_t_two_sided_p(1.0, 1.0) - 0.5).abs() < 1e-14);
    }

    /// SciPy's values for the same samples (fixture made by `stats_reference.py`).
    #[test]
    fn tests_match_scipy() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/stats/stats_reference.json");
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let arr =
            |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
        let num = |v: &serde_json::Value| v.as_f64().unwrap();
        for (name, case) in v["pairs"].as_object().unwrap() {
            let (x, y) = (arr(&case["x"]), arr(&case["y"]));
            let mw = mann_whitney_u(&x, &y);
            assert!(close(mw.statistic, num(&case["mann_whitney_u"]), 1e-12), "{name} U {}", mw.statistic);
            assert!(close(mw.p_value, num(&case["mann_whitney_p"]), 1e-9), "{name} MW p {}", mw.p_value);
            let wt = welch_t(&x, &y);
            assert!(close(wt.statistic, num(&case["welch_t"]), 1e-10), "{name} t {}", wt.statistic);
            if wt.df_or_z.is_finite() {
                assert!(close(wt.df_or_z, num(&case["welch_df"]), 1e-10), "{name} df {}", wt.df_or_z);
            }
            assert!(close(wt.p_value, num(&case["welch_p"]), 1e-9), "{name} Welch p {}", wt.p_value);
            assert!(close(mean(&x), num(&case["x_mean"]), 1e-12));
            assert!(close(median(&x), num(&case["x_median"]), 1e-12));
            assert!(close(sd(&x), num(&case["x_sd"]), 1e-10));
            for (q, key) in [(0.1, "x_q10"), (0.25, "x_q25"), (0.75, "x_q75")] {
                assert!(close(quantile(&x, q), num(&case[key]), 1e-12), "{name} {key}");
            }
        }
        for case in v["betainc"].as_array().unwrap() {
            let got = regularized_incomplete_beta(num(&case["a"]), num(&case["b"]), num(&case["x"]));
            assert!(close(got, num(&case["value"]), 1e-10), "{case}: {got}");
        }
    }
}
