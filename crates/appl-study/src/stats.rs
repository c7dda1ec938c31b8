//! Welch's unequal-variance t-test, with the Student-t distribution from `statrs`.
//!
//!   t = (x̄ − ȳ) / √(s²ₓ/n + s²ᵧ/m),   ν = (s²ₓ/n + s²ᵧ/m)² / ((s²ₓ/n)²/(n−1) + (s²ᵧ/m)²/(m−1))
//!   p = 2 · P(T_ν > |t|)

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// The outcome of one test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Welch {
    pub mean_a: f64,
    pub mean_b: f64,
    pub t: f64,
    /// Welch–Satterthwaite degrees of freedom (∞ when both samples are constant).
    pub df: f64,
    /// Two-sided p-value.
    pub p: f64,
}

/// Why a test cannot be made.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StatsError {
    /// Each sample needs at least two values.
    TooFew {
        a: usize,
        b: usize,
    },
    NonFinite,
}

impl std::fmt::Display for StatsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StatsError::TooFew { a, b } => write!(f, "a t-test needs two or more values per sample (got {a} and {b})"),
            StatsError::NonFinite => write!(f, "a sample holds a non-finite value"),
        }
    }
}

impl std::error::Error for StatsError {}

fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    (m, x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0))
}

/// Welch's two-sided t-test of mean(a) = mean(b).
///
/// Two constant samples have no variance to test against: equal means give p = 1, different
/// means p = 0 (the difference is certain), both with t = ±∞ or 0 and df = ∞.
pub fn welch(a: &[f64], b: &[f64]) -> Result<Welch, StatsError> {
    if a.len() < 2 || b.len() < 2 {
        return Err(StatsError::TooFew { a: a.len(), b: b.len() });
    }
    if a.iter().chain(b).any(|v| !v.is_finite()) {
        return Err(StatsError::NonFinite);
    }
    let ((ma, va), (mb, vb)) = (mean_var(a), mean_var(b));
    let (sa, sb) = (va / a.len() as f64, vb / b.len() as f64);
    let se2 = sa + sb;
    if se2 == 0.0 {
        let (t, p) = if ma == mb { (0.0, 1.0) } else { ((ma - mb).signum() * f64::INFINITY, 0.0) };
        return Ok(Welch { mean_a: ma, mean_b: mb, t, df: f64::INFINITY, p });
    }
    let t = (ma - mb) / se2.sqrt();
    let df = se2 * se2 / (sa * sa / (a.len() as f64 - 1.0) + sb * sb / (b.len() as f64 - 1.0));
    let dist = StudentsT::new(0.0, 1.0, df).expect("df > 0");
    let p = (2.0 * (1.0 - dist.cdf(t.abs()))).clamp(0.0, 1.0);
    Ok(Welch { mean_a: ma, mean_b: mb, t, df, p })
}

/// How method A compares with baseline B on one world, at significance level `alpha`, for a
/// quantity where lower is better (traversal time).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Better,
    Worse,
    NoDifference,
}

pub fn verdict(w: &Welch, alpha: f64) -> Verdict {
    if w.p >= alpha {
        Verdict::NoDifference
    } else if w.mean_a < w.mean_b {
        Verdict::Better
    } else {
        Verdict::Worse
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples a and b, then scipy's t, df and p.
    type Case<'a> = (&'a [f64], &'a [f64], f64, f64, f64);

    /// Reference values from scipy.stats.ttest_ind(a, b, equal_var=False), scipy 1.17.1.
    #[test]
    fn welch_matches_scipy() {
        let cases: [Case; 3] = [
            (
                &[27.1, 30.2, 25.4, 26.8, 29.9, 31.5, 24.7, 28.3],
                &[22.0, 23.5, 21.1, 24.8, 20.9, 22.7, 23.3, 21.8, 25.0, 22.2],
                5.460469130859116,
                10.758330273159736,
                0.0002138470223737066,
            ),
            (
                &[100.0, 100.0, 31.2, 28.4, 100.0, 29.9],
                &[18.2, 19.0, 17.5, 100.0, 18.8, 19.9],
                1.5759481710557985,
                9.793211365574132,
                0.1467586201370802,
            ),
            (
                &[10.0, 10.1, 9.9],
                &[10.05, 9.95, 10.0, 10.02],
                -0.08137884587709988,
                2.5354373190450272,
                0.9411262064345851,
            ),
        ];
        for (a, b, t, df, p) in cases {
            let w = welch(a, b).unwrap();
            assert!((w.t - t).abs() < 1e-9, "t {} vs {t}", w.t);
            assert!((w.df - df).abs() < 1e-9, "df {} vs {df}", w.df);
            assert!((w.p - p).abs() < 1e-9 * p.max(1e-3), "p {} vs {p}", w.p);
        }
    }

    #[test]
    fn degenerate_samples_are_handled_not_divided_by_zero() {
        let w = welch(&[100.0; 5], &[100.0; 5]).unwrap();
        assert_eq!((w.t, w.p), (0.0, 1.0));
        let w = welch(&[20.0; 5], &[100.0; 5]).unwrap();
        assert_eq!(w.p, 0.0);
        assert_eq!(verdict(&w, 0.05), Verdict::Better);
        assert_eq!(welch(&[1.0], &[1.0, 2.0]), Err(StatsError::TooFew { a: 1, b: 2 }));
        assert_eq!(welch(&[1.0, f64::NAN], &[1.0, 2.0]), Err(StatsError::NonFinite));
    }
}
