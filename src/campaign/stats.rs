//! Statistics of a campaign: binomial and paired-binomial intervals, quantiles, rank
//! correlation, paired differences of continuous metrics.
//!
//! * Wilson score interval of a proportion `p = k / n` at `z = 1.959964` (95 %):
//!   `(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)`.
//! * Paired difference of two proportions measured on the same samples (Newcombe 1998,
//!   "Improved confidence intervals for the difference between binomial proportions based on
//!   paired data", method 10): with `a` both fail, `b` only the first, `c` only the second,
//!   `d` neither, `theta = (b - c) / n`, the Wilson limits `l_i, u_i` of each proportion and
//!   the phi coefficient `phi = (ad - bc) / sqrt((a+b)(c+d)(a+c)(b+d))` (0 when a margin is
//!   empty), `L = theta - sqrt((p1-l1)^2 - 2 phi (p1-l1)(u2-p2) + (u2-p2)^2)`,
//!   `U = theta + sqrt((u1-p1)^2 - 2 phi (u1-p1)(p2-l2) + (p2-l2)^2)`.
//! * Paired difference of a continuous metric: the mean of the per-sample differences with a
//!   normal (CLT) interval `mean -+ z s / sqrt n`, and the share of samples where the first
//!   is strictly smaller, with its Wilson interval.
//! * Quantiles: linear interpolation between order statistics (Hyndman and Fan type 7, as
//!   numpy's default). Spearman: Pearson's correlation of mid-ranks (ties averaged).
//! * Logistic fit of a 0/1 outcome on one parameter, standardized (`z = (x - mean) / s`,
//!   `s` the sample standard deviation): `P(y = 1) = 1 / (1 + exp(-(a + b z)))` by maximum
//!   likelihood, Newton's method from `(0, 0)` (at most [`LOGISTIC_ITERATIONS`] steps,
//!   stopped when a step is below 1e-10); `b` is the change of the log-odds per standard
//!   deviation, with its Wald interval `b -+ z sqrt((H^-1)_bb)`, `H` the information matrix
//!   at the optimum. No fit (`None`) when the outcome or the parameter is constant, or the
//!   outcome is separated by the parameter (the optimum is at infinity: `|b| > 30` or no
//!   convergence).

use crate::Real;
use serde::Serialize;

/// `z` of a two-sided 95 % interval, `Phi^-1(0.975)`.
pub const Z95: Real = 1.959_963_984_540_054;

/// A point estimate with its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    /// The estimate.
    pub estimate: Real,
    /// Lower limit.
    pub low: Real,
    /// Upper limit.
    pub high: Real,
}

/// Wilson score interval of `k` successes in `n` trials (`n = 0`: the whole `[0, 1]`).
pub fn wilson(k: u64, n: u64, z: Real) -> Interval {
    if n == 0 {
        return Interval {
            estimate: Real::NAN,
            low: 0.0,
            high: 1.0,
        };
    }
    let (k, n) = (k as Real, n as Real);
    let p = k / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    Interval {
        estimate: p,
        low: (centre - half).max(0.0),
        high: (centre + half).min(1.0),
    }
}

/// Counts of a paired binary outcome over the same samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Paired {
    /// Both fail.
    pub both: u64,
    /// Only the first fails.
    pub first_only: u64,
    /// Only the second fails.
    pub second_only: u64,
    /// Neither fails.
    pub neither: u64,
}

impl Paired {
    /// Number of samples.
    pub fn n(&self) -> u64 {
        self.both + self.first_only + self.second_only + self.neither
    }
}

/// Newcombe's method 10 interval of `p1 - p2` from paired counts (module documentation).
pub fn newcombe_paired(c: Paired, z: Real) -> Interval {
    let n = c.n();
    if n == 0 {
        return Interval {
            estimate: Real::NAN,
            low: -1.0,
            high: 1.0,
        };
    }
    let (a, b, cc, d) = (
        c.both as Real,
        c.first_only as Real,
        c.second_only as Real,
        c.neither as Real,
    );
    let nf = n as Real;
    let w1 = wilson(c.both + c.first_only, n, z);
    let w2 = wilson(c.both + c.second_only, n, z);
    let (p1, p2) = (w1.estimate, w2.estimate);
    let denom = (a + b) * (cc + d) * (a + cc) * (b + d);
    let phi = if denom > 0.0 {
        (a * d - b * cc) / denom.sqrt()
    } else {
        0.0
    };
    let theta = (b - cc) / nf;
    let (dl1, du2) = (p1 - w1.low, w2.high - p2);
    let (du1, dl2) = (w1.high - p1, p2 - w2.low);
    let delta = (dl1 * dl1 - 2.0 * phi * dl1 * du2 + du2 * du2)
        .max(0.0)
        .sqrt();
    let eps = (du1 * du1 - 2.0 * phi * du1 * dl2 + dl2 * dl2)
        .max(0.0)
        .sqrt();
    Interval {
        estimate: theta,
        low: (theta - delta).max(-1.0),
        high: (theta + eps).min(1.0),
    }
}

/// Type-7 quantile of sorted finite values (`NaN` if empty).
pub fn quantile(sorted: &[Real], q: Real) -> Real {
    match sorted.len() {
        0 => Real::NAN,
        1 => sorted[0],
        n => {
            let h = (n - 1) as Real * q.clamp(0.0, 1.0);
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (h - lo as Real) * (sorted[hi] - sorted[lo])
        }
    }
}

/// Mid-ranks (1-based, ties averaged) of `v`.
pub fn ranks(v: &[Real]) -> Vec<Real> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let mid = (i + j) as Real / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = mid;
        }
        i = j + 1;
    }
    r
}

/// Pearson correlation (`NaN` when either side is constant).
pub fn pearson(x: &[Real], y: &[Real]) -> Real {
    let n = x.len().min(y.len()) as Real;
    if n < 2.0 {
        return Real::NAN;
    }
    let (mx, my) = (x.iter().sum::<Real>() / n, y.iter().sum::<Real>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        Real::NAN
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

/// Spearman rank correlation.
pub fn spearman(x: &[Real], y: &[Real]) -> Real {
    pearson(&ranks(x), &ranks(y))
}

/// A paired comparison of a continuous metric (`first - second`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PairedDifference {
    /// Samples with both values.
    pub n: u64,
    /// Mean of `first - second` with its normal 95 % interval.
    pub mean: Interval,
    /// Share of samples with `first < second` (strictly), with its Wilson interval.
    pub first_smaller: Interval,
}

/// The paired difference of `first` and `second` (same samples, same order; pairs with a
/// missing side are left out).
pub fn paired_difference(first: &[Option<Real>], second: &[Option<Real>]) -> PairedDifference {
    let d: Vec<(Real, Real)> = first
        .iter()
        .zip(second)
        .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
        .collect();
    let n = d.len() as u64;
    let nf = d.len() as Real;
    let diffs: Vec<Real> = d.iter().map(|(a, b)| a - b).collect();
    let mean = diffs.iter().sum::<Real>() / nf;
    let var = if d.len() > 1 {
        diffs.iter().map(|x| (x - mean) * (x - mean)).sum::<Real>() / (nf - 1.0)
    } else {
        Real::NAN
    };
    let half = Z95 * (var / nf).sqrt();
    let smaller = d.iter().filter(|(a, b)| a < b).count() as u64;
    PairedDifference {
        n,
        mean: Interval {
            estimate: mean,
            low: mean - half,
            high: mean + half,
        },
        first_smaller: wilson(smaller, n, Z95),
    }
}

/// Newton steps a logistic fit may take.
pub const LOGISTIC_ITERATIONS: usize = 100;

/// A univariate logistic fit (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Logistic {
    /// `a`: the log-odds at the parameter's mean.
    pub intercept: Real,
    /// `b`: the log-odds per standard deviation of the parameter, with its Wald 95 % interval.
    pub slope: Interval,
    /// Newton steps taken.
    pub iterations: usize,
}

/// Fits `P(y) = 1 / (1 + exp(-(a + b z)))`, `z` the standardized `x` (see the module
/// documentation); `None` when there is no finite fit.
pub fn logistic_fit(x: &[Real], y: &[bool]) -> Option<Logistic> {
    let n = x.len().min(y.len());
    if n < 3 || x[..n].iter().any(|v| !v.is_finite()) {
        return None;
    }
    let ones = y[..n].iter().filter(|&&b| b).count();
    if ones == 0 || ones == n {
        return None;
    }
    let nf = n as Real;
    let mean = x[..n].iter().sum::<Real>() / nf;
    let sd = (x[..n].iter().map(|v| (v - mean) * (v - mean)).sum::<Real>() / (nf - 1.0)).sqrt();
    if sd.is_nan() || sd <= 0.0 {
        return None;
    }
    let z = |v: Real| (v - mean) / sd;
    let (x, y) = (&x[..n], &y[..n]);
    let (mut a, mut b) = (0.0, 0.0);
    for it in 1..=LOGISTIC_ITERATIONS {
        let (mut g0, mut g1, mut h00, mut h01, mut h11) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (&xi, &yi) in x.iter().zip(y) {
            let zi = z(xi);
            let p = 1.0 / (1.0 + (-(a + b * zi)).exp());
            let r = Real::from(u8::from(yi)) - p;
            let w = p * (1.0 - p);
            g0 += r;
            g1 += r * zi;
            h00 += w;
            h01 += w * zi;
            h11 += w * zi * zi;
        }
        let det = h00 * h11 - h01 * h01;
        if !det.is_finite() || det <= 0.0 {
            return None;
        }
        let (da, db) = ((h11 * g0 - h01 * g1) / det, (h00 * g1 - h01 * g0) / det);
        a += da;
        b += db;
        if b.is_nan() || b.abs() > 30.0 {
            return None;
        }
        if da.abs().max(db.abs()) < 1e-10 {
            // The information at the optimum (the step was negligible).
            let (mut h00, mut h01, mut h11) = (0.0, 0.0, 0.0);
            for &xi in x {
                let zi = z(xi);
                let p = 1.0 / (1.0 + (-(a + b * zi)).exp());
                let w = p * (1.0 - p);
                h00 += w;
                h01 += w * zi;
                h11 += w * zi * zi;
            }
            let se = (h00 / (h00 * h11 - h01 * h01)).sqrt();
            return Some(Logistic {
                intercept: a,
                slope: Interval {
                    estimate: b,
                    low: b - Z95 * se,
                    high: b + Z95 * se,
                },
                iterations: it,
            });
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_newcombes_published_intervals() {
        // Newcombe (1998), "Two-sided confidence intervals for the single proportion",
        // Table I, method 3 (score): 81/263, 15/148, 0/20, 1/29.
        for (k, n, lo, hi) in [
            (81, 263, 0.2553, 0.3662),
            (15, 148, 0.0624, 0.1605),
            (0, 20, 0.0, 0.1611),
            (1, 29, 0.0061, 0.1718),
        ] {
            let w = wilson(k, n, Z95);
            assert!(
                (w.low - lo).abs() < 5e-5 && (w.high - hi).abs() < 5e-5,
                "{k}/{n}: {w:?}"
            );
        }
    }

    #[test]
    fn newcombe_paired_interval_holds_the_difference_and_narrows_with_correlation() {
        // a = 1, b = 1, c = 7, d = 12: theta = -6/21, an interval below 0 around it.
        let c = Paired {
            both: 1,
            first_only: 1,
            second_only: 7,
            neither: 12,
        };
        let i = newcombe_paired(c, Z95);
        assert!((i.estimate + 6.0 / 21.0).abs() < 1e-12);
        assert!(i.low < i.estimate && i.estimate < i.high);
        // Identical outcomes: the difference is 0 and the interval holds it, narrower than
        // for independent samples with the same margins.
        let same = newcombe_paired(
            Paired {
                both: 30,
                first_only: 0,
                second_only: 0,
                neither: 70,
            },
            Z95,
        );
        let indep = newcombe_paired(
            Paired {
                both: 9,
                first_only: 21,
                second_only: 21,
                neither: 49,
            },
            Z95,
        );
        assert_eq!(same.estimate, 0.0);
        assert!(same.low < 0.0 && same.high > 0.0);
        assert!(same.high - same.low < indep.high - indep.low);
        // A clear difference is significant.
        let clear = newcombe_paired(
            Paired {
                both: 5,
                first_only: 60,
                second_only: 2,
                neither: 33,
            },
            Z95,
        );
        assert!(clear.low > 0.0, "{clear:?}");
    }

    #[test]
    fn quantiles_ranks_and_spearman() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.25), 2.0);
        assert_eq!(quantile(&v, 0.1), 1.4);
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), [3.5, 1.0, 3.5, 2.0]);
        let x: Vec<Real> = (0..20).map(|i| i as Real).collect();
        let y: Vec<Real> = x.iter().map(|v| v * v * v).collect();
        assert!((spearman(&x, &y) - 1.0).abs() < 1e-12);
        let yr: Vec<Real> = y.iter().map(|v| -v).collect();
        assert!((spearman(&x, &yr) + 1.0).abs() < 1e-12);
        assert!(spearman(&x, &[1.0; 20]).is_nan());
        let d = paired_difference(
            &[Some(1.0), Some(2.0), None],
            &[Some(2.0), Some(2.5), Some(0.0)],
        );
        assert_eq!(d.n, 2);
        assert_eq!(d.mean.estimate, -0.75);
        assert_eq!(d.first_smaller.estimate, 1.0);
    }

    #[test]
    fn logistic_fit_recovers_known_coefficients_and_solves_the_score_equations() {
        // x uniform on [0, 10]; y drawn from a = -0.5, b = 1.2 per standard deviation.
        let mut st = crate::random::Stream::new(3, 0, "test-logistic");
        let n = 4000;
        let x: Vec<Real> = (0..n).map(|_| 10.0 * st.uniform()).collect();
        let mean = x.iter().sum::<Real>() / n as Real;
        let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<Real>() / (n as Real - 1.0)).sqrt();
        let y: Vec<bool> = x
            .iter()
            .map(|v| {
                let p = 1.0 / (1.0 + (-(-0.5 + 1.2 * (v - mean) / sd)).exp());
                st.uniform() < p
            })
            .collect();
        let f = logistic_fit(&x, &y).unwrap();
        let se = (f.slope.high - f.slope.low) / (2.0 * Z95);
        // Within 3 standard errors (99.7 %, seeded) of the truth.
        assert!((f.slope.estimate - 1.2).abs() < 3.0 * se, "{f:?}");
        assert!((f.intercept + 0.5).abs() < 0.2, "{f:?}");
        assert!(se > 0.01 && se < 0.2, "{se}");
        // The maximum-likelihood score equations hold at the fit.
        let (mut g0, mut g1) = (0.0, 0.0);
        for (v, &yi) in x.iter().zip(&y) {
            let zi = (v - mean) / sd;
            let p = 1.0 / (1.0 + (-(f.intercept + f.slope.estimate * zi)).exp());
            g0 += Real::from(u8::from(yi)) - p;
            g1 += (Real::from(u8::from(yi)) - p) * zi;
        }
        assert!(g0.abs() < 1e-6 && g1.abs() < 1e-6, "{g0} {g1}");
        // No fit: a constant outcome, a constant parameter, a separated outcome.
        assert!(logistic_fit(&x, &vec![true; n]).is_none());
        assert!(logistic_fit(&vec![1.0; n], &y).is_none());
        let sep: Vec<bool> = x.iter().map(|v| *v > 5.0).collect();
        assert!(logistic_fit(&x, &sep).is_none());
    }
}
