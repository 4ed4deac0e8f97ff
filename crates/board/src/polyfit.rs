//! Least-squares polynomial fits for calibration curves, numerically sane: the abscissa is
//! scaled into [-1, 1] before the Vandermonde matrix is built, and the system is solved by
//! Householder QR (no normal equations).

use serde::{Deserialize, Serialize};

/// `y ≈ sum_i coeffs[i] * (x / x_scale)^i`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Polynomial {
    /// Divisor applied to `x` before the powers (the largest |x| of the fit data).
    pub x_scale: f64,
    /// Coefficients, constant term first.
    pub coeffs: Vec<f64>,
}

impl Polynomial {
    /// Evaluate at `x` (Horner).
    pub fn eval(&self, x: f64) -> f64 {
        let t = x / self.x_scale;
        self.coeffs.iter().rev().fold(0.0, |acc, c| acc * t + c)
    }

    /// Degree (number of coefficients - 1).
    pub fn degree(&self) -> usize {
        self.coeffs.len().saturating_sub(1)
    }

    /// Slope `dy/dx` at `x`.
    pub fn derivative(&self, x: f64) -> f64 {
        let t = x / self.x_scale;
        let mut d = 0.0;
        for (i, c) in self.coeffs.iter().enumerate().skip(1).rev() {
            d = d * t + i as f64 * c;
        }
        d / self.x_scale
    }
}

/// Why a least-squares fit could not be made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FitError {
    /// `xs` and `ys` differ in length.
    #[error("{xs} x values but {ys} y values")]
    LengthMismatch {
        /// Number of x values.
        xs: usize,
        /// Number of y values.
        ys: usize,
    },
    /// A value is NaN or infinite.
    #[error("fit data holds a value that is not a finite number")]
    NotFinite,
    /// Not more distinct x values than the degree.
    #[error("a degree-{degree} fit needs at least {needed} distinct x values, got {got}")]
    TooFewDistinct {
        /// The degree asked for.
        degree: usize,
        /// Distinct x values needed.
        needed: usize,
        /// Distinct x values given.
        got: usize,
    },
    /// The least-squares system is singular.
    #[error("the fit is singular (degenerate x values)")]
    Singular,
}

/// Fit a polynomial of `degree` to the points by least squares. Needs more distinct `x`
/// values than `degree` and finite numbers; says why otherwise.
pub fn fit_polynomial(xs: &[f64], ys: &[f64], degree: usize) -> Result<Polynomial, FitError> {
    if xs.len() != ys.len() {
        return Err(FitError::LengthMismatch { xs: xs.len(), ys: ys.len() });
    }
    if xs.iter().chain(ys).any(|v| !v.is_finite()) {
        return Err(FitError::NotFinite);
    }
    let mut distinct: Vec<f64> = xs.to_vec();
    distinct.sort_by(|a, b| a.total_cmp(b));
    distinct.dedup();
    if distinct.len() <= degree {
        return Err(FitError::TooFewDistinct { degree, needed: degree + 1, got: distinct.len() });
    }
    let x_scale = xs.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let x_scale = if x_scale > 0.0 { x_scale } else { 1.0 };
    let (m, n) = (xs.len(), degree + 1);
    // Column-major Vandermonde A (m x n) and right-hand side b.
    let mut a = vec![0.0; m * n];
    for (r, &x) in xs.iter().enumerate() {
        let t = x / x_scale;
        let mut p = 1.0;
        for c in 0..n {
            a[c * m + r] = p;
            p *= t;
        }
    }
    let mut b = ys.to_vec();
    // Householder QR, applying each reflection to b as we go.
    for k in 0..n {
        let norm = (k..m).map(|r| a[k * m + r].powi(2)).sum::<f64>().sqrt();
        if norm == 0.0 {
            return Err(FitError::Singular);
        }
        let alpha = if a[k * m + k] > 0.0 { -norm } else { norm };
        let mut v: Vec<f64> = (k..m).map(|r| a[k * m + r]).collect();
        v[0] -= alpha;
        let vnorm2: f64 = v.iter().map(|x| x * x).sum();
        if vnorm2 == 0.0 {
            continue;
        }
        for c in k..n {
            let dot: f64 = (k..m).map(|r| v[r - k] * a[c * m + r]).sum();
            let f = 2.0 * dot / vnorm2;
            for r in k..m {
                a[c * m + r] -= f * v[r - k];
            }
        }
        let dot: f64 = (k..m).map(|r| v[r - k] * b[r]).sum();
        let f = 2.0 * dot / vnorm2;
        for r in k..m {
            b[r] -= f * v[r - k];
        }
    }
    // Back substitution R c = Q^T b.
    let mut coeffs = vec![0.0; n];
    for k in (0..n).rev() {
        let rkk = a[k * m + k];
        if rkk.abs() < 1e-12 * a[0].abs().max(1.0) {
            return Err(FitError::Singular);
        }
        let s: f64 = (k + 1..n).map(|c| a[c * m + k] * coeffs[c]).sum();
        coeffs[k] = (b[k] - s) / rkk;
    }
    Ok(Polynomial { x_scale, coeffs })
}

/// Root-mean-square residual of `p` on the points.
pub fn rmse(p: &Polynomial, xs: &[f64], ys: &[f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    (xs.iter().zip(ys).map(|(x, y)| (p.eval(*x) - y).powi(2)).sum::<f64>() / xs.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_exact_polynomials() {
        let xs: Vec<f64> = (0..20).map(|i| i as f64 * 3000.0).collect();
        let ys: Vec<f64> = xs.iter().map(|x| 2.0 + 0.01 * x - 1e-8 * x * x).collect();
        let p = fit_polynomial(&xs, &ys, 2).unwrap();
        for (x, y) in xs.iter().zip(&ys) {
            assert!((p.eval(*x) - y).abs() < 1e-8, "{x}");
        }
        assert!((p.derivative(1000.0) - (0.01 - 2e-5)).abs() < 1e-10);
        assert!(rmse(&p, &xs, &ys) < 1e-8);
        let lin = fit_polynomial(&[0.0, 1.0, 2.0], &[1.0, 3.0, 5.0], 1).unwrap();
        assert!((lin.eval(10.0) - 21.0).abs() < 1e-12);
    }

    #[test]
    fn least_squares_line_by_hand() {
        // Points (0,0), (1,1), (2,1): slope 0.5, intercept 1/6.
        let p = fit_polynomial(&[0.0, 1.0, 2.0], &[0.0, 1.0, 1.0], 1).unwrap();
        assert!((p.eval(0.0) - 1.0 / 6.0).abs() < 1e-12);
        assert!((p.derivative(0.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn refuses_underdetermined() {
        assert!(fit_polynomial(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0], 1).is_err());
        assert_eq!(fit_polynomial(&[1.0, 2.0], &[1.0], 1), Err(FitError::LengthMismatch { xs: 2, ys: 1 }));
        assert!(fit_polynomial(&[1.0, f64::NAN], &[1.0, 2.0], 0).is_err());
    }
}
