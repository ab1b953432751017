//! The wind a run flies in: a steady wind, Dryden turbulence and discrete gusts, summed,
//! uniform over the team (the bodies are a few metres apart; the turbulence scales are
//! metres to hundreds of metres), a deterministic function of time once seeded:
//!
//! ```text
//! w(t) = (w_x, w_z) + (u(t), w(t)) + sum_g gust_g(t)
//! ```
//!
//! The longitudinal turbulence `u` blows along `x`, the vertical `w` along `z`. The turbulence
//! is sampled exactly on a grid of step `dt` ([`super::dryden`]) and read between grid points
//! by the Catmull-Rom cubic (continuous with a continuous first derivative, so the adaptive
//! integrator sees a smooth forcing); the grid is streamed through a ring buffer of
//! [`WINDOW`] points, so memory does not grow with the run. Reading far behind the stream's
//! front (never the case for a plant or an observer, which move forward) restarts the stream
//! from its seed: the field is the same function of time whatever order it is read in.

use super::dryden::{Dryden, DrydenGenerator};
use super::gust::Gust;
use super::AirError;
use crate::random::Stream;
use crate::Real;

/// Grid points kept behind the front of the turbulence stream.
pub const WINDOW: usize = 4096;

/// Stream name of the turbulence (`Stream::new(seed, sample, TURBULENCE_STREAM)`).
pub const TURBULENCE_STREAM: &str = "air.turbulence";

/// What a wind field is made of (validated by [`WindField::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct WindSpec {
    /// Steady wind `(w_x, w_z)`, m/s.
    pub steady: [Real; 2],
    /// Turbulence, if any.
    pub turbulence: Option<Dryden>,
    /// Grid step of the turbulence, s.
    pub dt: Real,
    /// Discrete gusts.
    pub gusts: Vec<Gust>,
    /// Seed of the random stream.
    pub seed: u64,
    /// Sample index of the random stream (a campaign's sample; 0 for a single run).
    pub sample: u64,
}

/// Streamed turbulence samples.
#[derive(Debug, Clone)]
struct Turbulence {
    model: Dryden,
    dt: Real,
    seed: u64,
    sample: u64,
    gen: DrydenGenerator,
    /// Ring buffer of `(u, w)`; grid index `front - 1` is the newest.
    ring: Vec<[Real; 2]>,
    front: usize,
}

impl Turbulence {
    fn new(model: Dryden, dt: Real, seed: u64, sample: u64) -> Result<Self, AirError> {
        let gen = DrydenGenerator::new(&model, dt, Stream::new(seed, sample, TURBULENCE_STREAM))?;
        Ok(Turbulence {
            model,
            dt,
            seed,
            sample,
            gen,
            ring: vec![[0.0; 2]; WINDOW],
            front: 0,
        })
    }

    fn restart(&mut self) {
        let stream = Stream::new(self.seed, self.sample, TURBULENCE_STREAM);
        // The model was validated when first built.
        if let Ok(gen) = DrydenGenerator::new(&self.model, self.dt, stream) {
            self.gen = gen;
        }
        self.front = 0;
    }

    /// Grid sample `i` (generated up to it if needed).
    fn grid(&mut self, i: usize) -> [Real; 2] {
        if i + WINDOW < self.front {
            self.restart();
        }
        while self.front <= i {
            let s = self.gen.next_sample();
            self.ring[self.front % WINDOW] = s;
            self.front += 1;
        }
        self.ring[i % WINDOW]
    }

    fn at(&mut self, t: Real) -> [Real; 2] {
        let x = (t.max(0.0)) / self.dt;
        let i = x.floor() as usize;
        let s = x - i as Real;
        let p1 = self.grid(i);
        let p0 = if i == 0 { p1 } else { self.grid(i - 1) };
        let p2 = self.grid(i + 1);
        let p3 = self.grid(i + 2);
        let mut out = [0.0; 2];
        for c in 0..2 {
            // Catmull-Rom on the uniform grid.
            let (a, b, cc, d) = (p0[c], p1[c], p2[c], p3[c]);
            out[c] = b + 0.5
                * s
                * (cc - a + s * (2.0 * a - 5.0 * b + 4.0 * cc - d + s * (3.0 * (b - cc) + d - a)));
        }
        out
    }
}

/// The wind as a function of time (see the module documentation).
#[derive(Debug, Clone)]
pub struct WindField {
    steady: [Real; 2],
    turbulence: Option<Turbulence>,
    gusts: Vec<Gust>,
}

impl WindField {
    /// Builds the field: the steady wind finite, the turbulence valid with a finite grid
    /// step `dt > 0`, every gust valid.
    pub fn new(spec: &WindSpec) -> Result<Self, AirError> {
        for (key, v) in [("wind_x", spec.steady[0]), ("wind_z", spec.steady[1])] {
            if !v.is_finite() {
                return Err(AirError::Value {
                    key,
                    value: v,
                    allowed: "finite",
                });
            }
        }
        for g in &spec.gusts {
            g.validate()?;
        }
        let turbulence = match &spec.turbulence {
            Some(d) => {
                if !(spec.dt.is_finite() && spec.dt > 0.0) {
                    return Err(AirError::Value {
                        key: "dt",
                        value: spec.dt,
                        allowed: "finite and > 0",
                    });
                }
                Some(Turbulence::new(*d, spec.dt, spec.seed, spec.sample)?)
            }
            None => None,
        };
        Ok(WindField {
            steady: spec.steady,
            turbulence,
            gusts: spec.gusts.clone(),
        })
    }

    /// Still air.
    pub fn calm() -> Self {
        WindField {
            steady: [0.0; 2],
            turbulence: None,
            gusts: vec![],
        }
    }

    /// The wind `(w_x, w_z)` at time `t`, m/s (no allocation).
    pub fn at(&mut self, t: Real) -> [Real; 2] {
        let mut w = self.steady;
        if let Some(tb) = &mut self.turbulence {
            let d = tb.at(t);
            w[0] += d[0];
            w[1] += d[1];
        }
        for g in &self.gusts {
            let v = g.velocity(t);
            w[0] += v[0];
            w[1] += v[1];
        }
        w
    }

    /// The turbulence grid's step `dt`, s, when the field has turbulence: between the knots
    /// `i dt` the field is one cubic of `t` (smooth), at a knot its second derivative jumps,
    /// so an integrator should end its steps there.
    pub fn knot_step(&self) -> Option<Real> {
        self.turbulence.as_ref().map(|tb| tb.dt)
    }

    /// The turbulence alone at `t` (zero without turbulence), m/s.
    pub fn turbulence_at(&mut self, t: Real) -> [Real; 2] {
        self.turbulence.as_mut().map_or([0.0; 2], |tb| tb.at(t))
    }
}

/// Writes `[u, w(t)]` into `ext` (`u.len() + 2` long): the input vector of a model with
/// drag ([`crate::model::Multibody::with_drag`]).
///
/// # Panics
/// If `ext` is not `u.len() + 2` long (a programming error).
pub fn with_wind(field: &mut WindField, t: Real, u: &[Real], ext: &mut [Real]) {
    let m = u.len();
    ext[..m].copy_from_slice(u);
    let w = field.at(t);
    ext[m..m + 2].copy_from_slice(&w);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::air::Intensity;

    fn spec() -> WindSpec {
        WindSpec {
            steady: [3.0, 0.0],
            turbulence: Some(Dryden::low_altitude(Intensity::Light.w20(), 3.0, 3.0)),
            dt: 0.01,
            gusts: vec![],
            seed: 5,
            sample: 2,
        }
    }

    #[test]
    fn the_field_is_a_function_of_time_whatever_the_order() {
        let mut a = WindField::new(&spec()).unwrap();
        let mut b = WindField::new(&spec()).unwrap();
        let times: Vec<Real> = (0..2000).map(|k| k as Real * 0.037).collect();
        let forward: Vec<_> = times.iter().map(|&t| a.at(t)).collect();
        // Backwards, far behind the front (restarts), then forwards again.
        for (k, &t) in times.iter().enumerate().rev() {
            assert_eq!(b.at(t), forward[k]);
        }
        // On the grid, the interpolant is the sample.
        let mut g = WindField::new(&spec()).unwrap();
        let mut gen = DrydenGenerator::new(
            spec().turbulence.as_ref().unwrap(),
            0.01,
            Stream::new(5, 2, TURBULENCE_STREAM),
        )
        .unwrap();
        for k in 0..300 {
            let s = gen.next_sample();
            let w = g.turbulence_at(k as Real * 0.01);
            assert!((w[0] - s[0]).abs() < 1e-12 && (w[1] - s[1]).abs() < 1e-12);
        }
        let mut other = WindField::new(&WindSpec {
            sample: 3,
            ..spec()
        })
        .unwrap();
        assert_ne!(other.at(1.0), forward[27]);
    }
}
