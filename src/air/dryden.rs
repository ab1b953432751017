//! Dryden continuous turbulence, low-altitude model of MIL-HDBK-1797 (the same spectra as
//! MIL-F-8785C), longitudinal `u` and vertical `w` components in the XZ plane.
//!
//! One-sided power spectral densities over the temporal frequency `omega` (rad/s), with the
//! convection speed `V` (m/s) turning the spatial frequency into a temporal one, each
//! integrating to its variance over `[0, inf)`:
//!
//! ```text
//! Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
//! Phi_w(omega) = sigma_w^2 (L_w / (pi V)) (1 + 3 (L_w omega / V)^2) / (1 + (L_w omega / V)^2)^2
//! ```
//!
//! Forming filters driven by unit white noise `xi` (`E[xi(t) xi(s)] = delta(t - s)`), with
//! `a_u = L_u / V`, `a_w = L_w / V`:
//!
//! ```text
//! H_u(s) = sigma_u sqrt(2 a_u) / (1 + a_u s)
//! H_w(s) = sigma_w sqrt(a_w) (1 + sqrt(3) a_w s) / (1 + a_w s)^2
//! ```
//!
//! Low-altitude scales and intensities (h the altitude in feet, clamped to 10..1000 ft;
//! MIL-HDBK-1797 writes the vertical spectrum with `2 L_w = h`, which is this one with
//! `L_w = h`):
//!
//! ```text
//! L_w = h,  L_u = h / (0.177 + 0.000823 h)^1.2,
//! sigma_w = 0.1 W_20,  sigma_u = sigma_w / (0.177 + 0.000823 h)^0.4
//! ```
//!
//! with `W_20` the wind speed at 20 ft: light 15 kt, moderate 30 kt, severe 45 kt.
//!
//! **Exact discretization.** Each filter is an LTI system `x' = A x + B xi`, `y = C x`. On a
//! grid of step `dt` the samples obey `x_{k+1} = Phi x_k + e_k` with `Phi = exp(A dt)` and
//! `e_k ~ N(0, Q_d)`, `Q_d = int_0^dt exp(A s) B B' exp(A' s) ds`, both from one matrix
//! exponential (Van Loan 1978): `exp([[-A, B B'], [0, A']] dt) = [[., F12], [0, F22]]`,
//! `Phi = F22'`, `Q_d = Phi F12`. The start is drawn from the stationary covariance `P`
//! (`A P + P A' + B B' = 0`), so the record is stationary from its first sample and its
//! samples are exactly those of the continuous process on the grid (no discretization
//! error, only the aliasing of any sampled record).

use super::AirError;
use crate::random::Stream;
use crate::Real;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// One knot, m/s.
pub const KNOT: Real = 1852.0 / 3600.0;
/// One foot, m.
pub const FOOT: Real = 0.3048;
/// Altitudes of the low-altitude model, ft (an altitude below is taken as 10 ft).
pub const LOW_ALTITUDE_FT: (Real, Real) = (10.0, 1000.0);

/// Turbulence intensity by the wind speed at 20 ft (MIL-F-8785C / MIL-HDBK-1797).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Intensity {
    /// `W_20` = 15 kt.
    Light,
    /// `W_20` = 30 kt.
    Moderate,
    /// `W_20` = 45 kt.
    Severe,
}

impl Intensity {
    /// The wind speed at 20 ft, m/s.
    pub fn w20(self) -> Real {
        KNOT * match self {
            Intensity::Light => 15.0,
            Intensity::Moderate => 30.0,
            Intensity::Severe => 45.0,
        }
    }
}

/// Intensities, scales and convection speed of the Dryden model (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Dryden {
    /// Standard deviation of the longitudinal component, m/s.
    pub sigma_u: Real,
    /// Standard deviation of the vertical component, m/s.
    pub sigma_w: Real,
    /// Longitudinal scale `L_u`, m.
    pub length_u: Real,
    /// Vertical scale `L_w`, m.
    pub length_w: Real,
    /// Convection speed `V`, m/s.
    pub speed: Real,
}

/// The low-altitude scales `(L_u, L_w)`, m, at `altitude` m (clamped to 10..1000 ft).
pub fn low_altitude_scales(altitude: Real) -> (Real, Real) {
    let h = (altitude / FOOT).clamp(LOW_ALTITUDE_FT.0, LOW_ALTITUDE_FT.1);
    let f = 0.177 + 0.000823 * h;
    (h / f.powf(1.2) * FOOT, h * FOOT)
}

/// The low-altitude intensities `(sigma_u, sigma_w)`, m/s, for the wind speed `w20` at 20 ft
/// (m/s) at `altitude` m (clamped to 10..1000 ft).
pub fn low_altitude_sigmas(w20: Real, altitude: Real) -> (Real, Real) {
    let h = (altitude / FOOT).clamp(LOW_ALTITUDE_FT.0, LOW_ALTITUDE_FT.1);
    let sigma_w = 0.1 * w20;
    (sigma_w / (0.177 + 0.000823 * h).powf(0.4), sigma_w)
}

impl Dryden {
    /// The low-altitude model for the wind speed `w20` at 20 ft (m/s), at `altitude` (m),
    /// convected at `speed` (m/s).
    pub fn low_altitude(w20: Real, altitude: Real, speed: Real) -> Self {
        let (sigma_u, sigma_w) = low_altitude_sigmas(w20, altitude);
        let (length_u, length_w) = low_altitude_scales(altitude);
        Dryden {
            sigma_u,
            sigma_w,
            length_u,
            length_w,
            speed,
        }
    }

    /// Checks every field: intensities finite and `>= 0`, scales and speed finite and `> 0`.
    pub fn validate(&self) -> Result<(), AirError> {
        let check = |key: &'static str, v: Real, positive: bool| {
            let ok = v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
            if ok {
                Ok(())
            } else {
                Err(AirError::Value {
                    key,
                    value: v,
                    allowed: if positive {
                        "finite and > 0"
                    } else {
                        "finite and >= 0"
                    },
                })
            }
        };
        check("sigma_u", self.sigma_u, false)?;
        check("sigma_w", self.sigma_w, false)?;
        check("length_u", self.length_u, true)?;
        check("length_w", self.length_w, true)?;
        check("speed", self.speed, true)
    }

    /// One-sided PSD of `u` at `omega` rad/s, (m/s)^2 / (rad/s).
    pub fn psd_u(&self, omega: Real) -> Real {
        let a = self.length_u / self.speed;
        self.sigma_u.powi(2) * 2.0 * a / PI / (1.0 + (a * omega).powi(2))
    }

    /// One-sided PSD of `w` at `omega` rad/s, (m/s)^2 / (rad/s).
    pub fn psd_w(&self, omega: Real) -> Real {
        let a = self.length_w / self.speed;
        let x2 = (a * omega).powi(2);
        self.sigma_w.powi(2) * a / PI * (1.0 + 3.0 * x2) / (1.0 + x2).powi(2)
    }

    /// The forming filter of `u`.
    pub fn filter_u(&self) -> Filter {
        let a = self.length_u / self.speed;
        Filter {
            a: DMatrix::from_element(1, 1, -1.0 / a),
            b: DMatrix::from_element(1, 1, self.sigma_u * (2.0 * a).sqrt() / a),
            c: DMatrix::from_element(1, 1, 1.0),
        }
    }

    /// The forming filter of `w` (controllable canonical form).
    pub fn filter_w(&self) -> Filter {
        let a = self.length_w / self.speed;
        let k = self.sigma_w * a.sqrt();
        Filter {
            a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0 / (a * a), -2.0 / a]),
            b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
            c: DMatrix::from_row_slice(1, 2, &[k / (a * a), k * 3f64.sqrt() / a]),
        }
    }
}

/// A forming filter `x' = A x + B xi`, `y = C x`, driven by unit white noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Filter {
    /// `n x n`.
    pub a: DMatrix<Real>,
    /// `n x 1`.
    pub b: DMatrix<Real>,
    /// `1 x n`.
    pub c: DMatrix<Real>,
}

impl Filter {
    /// Stationary covariance `P`: `A P + P A' + B B' = 0` (Kronecker form, `A` stable).
    pub fn stationary_covariance(&self) -> Result<DMatrix<Real>, AirError> {
        let n = self.a.nrows();
        let eye = DMatrix::<Real>::identity(n, n);
        let k = eye.kronecker(&self.a) + self.a.kronecker(&eye);
        let q = &self.b * self.b.transpose();
        let rhs = -DMatrix::from_column_slice(n * n, 1, q.as_slice());
        let p = k
            .lu()
            .solve(&rhs)
            .ok_or(AirError::Numerics("Lyapunov equation"))?;
        let p = DMatrix::from_column_slice(n, n, p.as_slice());
        Ok((&p + p.transpose()) * 0.5)
    }

    /// Output variance `C P C'`.
    pub fn variance(&self) -> Result<Real, AirError> {
        let p = self.stationary_covariance()?;
        Ok((&self.c * p * self.c.transpose())[(0, 0)])
    }

    /// The exact discretization at step `dt` (Van Loan): `(Phi, Q_d)`.
    pub fn discretize(&self, dt: Real) -> Result<(DMatrix<Real>, DMatrix<Real>), AirError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(AirError::Value {
                key: "dt",
                value: dt,
                allowed: "finite and > 0",
            });
        }
        let n = self.a.nrows();
        let mut m = DMatrix::zeros(2 * n, 2 * n);
        m.view_mut((0, 0), (n, n)).copy_from(&(-&self.a * dt));
        m.view_mut((0, n), (n, n))
            .copy_from(&(&self.b * self.b.transpose() * dt));
        m.view_mut((n, n), (n, n))
            .copy_from(&(self.a.transpose() * dt));
        let e = m.exp();
        let phi = e.view((n, n), (n, n)).transpose();
        let qd = &phi * e.view((0, n), (n, n));
        let qd = (&qd + qd.transpose()) * 0.5;
        if phi.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
            return Err(AirError::Numerics("discretization"));
        }
        Ok((phi, qd))
    }
}

/// Lower Cholesky factor of a covariance, column-major, tolerating a semidefinite one (a
/// zero pivot gives a zero column).
fn cholesky(p: &DMatrix<Real>) -> Vec<Real> {
    let n = p.nrows();
    let mut l: Vec<Real> = vec![0.0; n * n];
    for j in 0..n {
        let mut d = p[(j, j)];
        for k in 0..j {
            d -= l[k * n + j].powi(2);
        }
        let d = if d > 1e-300 { d.sqrt() } else { 0.0 };
        l[j * n + j] = d;
        for i in j + 1..n {
            let mut s = p[(i, j)];
            for k in 0..j {
                s -= l[k * n + i] * l[k * n + j];
            }
            l[j * n + i] = if d > 0.0 { s / d } else { 0.0 };
        }
    }
    l
}

/// One discretized filter: `x_{k+1} = Phi x_k + L_q n_k`, `y_k = C x_k` (no allocation per
/// step).
#[derive(Debug, Clone)]
struct Discrete {
    n: usize,
    phi: Vec<Real>,
    lq: Vec<Real>,
    c: Vec<Real>,
    x: Vec<Real>,
    scratch: Vec<Real>,
    noise: Vec<Real>,
}

impl Discrete {
    fn new(f: &Filter, dt: Real, stream: &mut Stream) -> Result<Self, AirError> {
        let n = f.a.nrows();
        let (phi, qd) = f.discretize(dt)?;
        let p = f.stationary_covariance()?;
        let lp = cholesky(&p);
        let mut d = Discrete {
            n,
            phi: phi.as_slice().to_vec(),
            lq: cholesky(&qd),
            c: f.c.as_slice().to_vec(),
            x: vec![0.0; n],
            scratch: vec![0.0; n],
            noise: vec![0.0; n],
        };
        // Stationary start: x_0 = L_P n.
        for v in d.noise.iter_mut() {
            *v = stream.normal();
        }
        for i in 0..n {
            d.x[i] = (0..n).map(|k| lp[k * n + i] * d.noise[k]).sum();
        }
        Ok(d)
    }

    fn output(&self) -> Real {
        (0..self.n).map(|i| self.c[i] * self.x[i]).sum()
    }

    fn advance(&mut self, stream: &mut Stream) {
        let n = self.n;
        for v in self.noise.iter_mut() {
            *v = stream.normal();
        }
        for i in 0..n {
            let mut s = 0.0;
            for k in 0..n {
                s += self.phi[k * n + i] * self.x[k] + self.lq[k * n + i] * self.noise[k];
            }
            self.scratch[i] = s;
        }
        self.x.copy_from_slice(&self.scratch);
    }
}

/// Samples `(u, w)` of the Dryden process on a grid of step `dt`, exactly (see the module
/// documentation), from one random stream.
#[derive(Debug, Clone)]
pub struct DrydenGenerator {
    u: Discrete,
    w: Discrete,
    stream: Stream,
}

impl DrydenGenerator {
    /// The generator of `model` at step `dt`, drawing from `stream` (the start first, then
    /// two normals per component and step).
    pub fn new(model: &Dryden, dt: Real, mut stream: Stream) -> Result<Self, AirError> {
        model.validate()?;
        let u = Discrete::new(&model.filter_u(), dt, &mut stream)?;
        let w = Discrete::new(&model.filter_w(), dt, &mut stream)?;
        Ok(DrydenGenerator { u, w, stream })
    }

    /// The current sample `(u, w)`, m/s, then one step forward.
    pub fn next_sample(&mut self) -> [Real; 2] {
        let out = [self.u.output(), self.w.output()];
        self.u.advance(&mut self.stream);
        self.w.advance(&mut self.stream);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_have_the_stated_variance_and_spectrum() {
        let d = Dryden::low_altitude(Intensity::Moderate.w20(), 3.0, 2.0);
        assert!((d.filter_u().variance().unwrap() - d.sigma_u.powi(2)).abs() < 1e-12);
        assert!((d.filter_w().variance().unwrap() - d.sigma_w.powi(2)).abs() < 1e-12);
        // |H(j omega)|^2 / pi is the one-sided PSD.
        for omega in [0.0, 0.3, 1.0, 3.0, 10.0] {
            for (f, psd) in [
                (d.filter_u(), d.psd_u(omega)),
                (d.filter_w(), d.psd_w(omega)),
            ] {
                let n = f.a.nrows();
                // H = C (j omega I - A)^-1 B, in real arithmetic on the 2n system.
                let mut m = DMatrix::zeros(2 * n, 2 * n);
                m.view_mut((0, 0), (n, n)).copy_from(&(-&f.a));
                m.view_mut((n, n), (n, n)).copy_from(&(-&f.a));
                m.view_mut((0, n), (n, n))
                    .copy_from(&(-DMatrix::identity(n, n) * omega));
                m.view_mut((n, 0), (n, n))
                    .copy_from(&(DMatrix::identity(n, n) * omega));
                let mut rhs = DMatrix::zeros(2 * n, 1);
                rhs.view_mut((0, 0), (n, 1)).copy_from(&f.b);
                let x = m.lu().solve(&rhs).unwrap();
                let re = (&f.c * x.view((0, 0), (n, 1)))[(0, 0)];
                let im = (&f.c * x.view((n, 0), (n, 1)))[(0, 0)];
                let h2 = re * re + im * im;
                assert!((h2 / PI - psd).abs() < 1e-12 * psd.max(1e-12), "{omega}");
            }
        }
    }

    #[test]
    fn van_loan_matches_the_first_order_closed_form() {
        // u: Phi = exp(-dt/a), Q_d = sigma^2 (1 - exp(-2 dt/a)).
        let d = Dryden {
            sigma_u: 1.7,
            sigma_w: 1.0,
            length_u: 30.0,
            length_w: 2.0,
            speed: 3.0,
        };
        let dt = 0.05;
        let (phi, qd) = d.filter_u().discretize(dt).unwrap();
        let a = 10.0;
        assert!((phi[(0, 0)] - (-dt / a).exp()).abs() < 1e-15);
        let want = 1.7f64.powi(2) * (1.0 - (-2.0 * dt / a).exp());
        assert!((qd[(0, 0)] - want).abs() < 1e-12 * want);
        // Stationarity of the discrete recursion: P = Phi P Phi' + Q_d.
        let f = d.filter_w();
        let (phi, qd) = f.discretize(dt).unwrap();
        let p = f.stationary_covariance().unwrap();
        let r = &phi * &p * phi.transpose() + qd - &p;
        assert!(r.amax() < 1e-12 * p.amax(), "{r}");
    }

    #[test]
    fn low_altitude_figures() {
        // At 10 ft: f = 0.185 23, L_u = 10 / f^1.2 ft = 75.7 ft, sigma_u / sigma_w = 1.963.
        let (lu, lw) = low_altitude_scales(10.0 * FOOT);
        assert!((lu / FOOT - 10.0 / 0.18523f64.powf(1.2)).abs() < 1e-9);
        assert!((lw / FOOT - 10.0).abs() < 1e-12);
        let (su, sw) = low_altitude_sigmas(Intensity::Moderate.w20(), 1.0);
        assert!((sw - 0.1 * 30.0 * KNOT).abs() < 1e-12);
        assert!((su / sw - 1.0 / 0.18523f64.powf(0.4)).abs() < 1e-9);
    }
}
