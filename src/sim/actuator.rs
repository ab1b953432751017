//! Drones that are not perfect: what happens between the controller's commanded lift
//! deviation `U` and the force the plant receives.
//!
//! Per drone `j`, at sample `k` (all stages off by default; with every stage off the
//! simulator does not build an actuator at all and a run is bit-identical to one without):
//!
//! ```text
//! delay       u_d[k] = U[k - d]            (d samples of computation delay; U[k] = 0 for k < 0)
//! estimation  c[k]   = u_d[k] + b + s n_k  (the lift the drone delivers when it believes it
//!                                           delivers u_d: additive bias b in N, white noise of
//!                                           standard deviation s in N, n_k ~ N(0, 1) per sample)
//! dynamics    f'     = clamp((c[k] - f) / tau, -r, r)  inside the hold [t_k, t_k + Ts]
//!             (tau = 0: f = c at once, or a ramp of slope +-r to c when the rate is limited)
//! ```
//!
//! The bias is **additive, in newtons, per drone** (`b > 0`: the drone lifts more than it
//! was told). The lift starts at hover (`f(0) = 0`) and is continuous across holds. Inside
//! a hold the force is the exact solution of the dynamics, a function of the time `s`
//! since the hold's start made of at most two pieces per drone ([`InputProfile`]):
//!
//! ```text
//! |c - f0| <= r tau:  f(s) = c - (c - f0) e^{-s/tau}
//! |c - f0| >  r tau:  f(s) = f0 + sgn r s                      for s < t1 = (|c - f0| - r tau) / r
//!                     f(s) = c - sgn r tau e^{-(s - t1)/tau}   after (value and slope continuous)
//! ```
//!
//! Plants take such a profile through [`Plant::advance_profile`](super::Plant): the linear
//! plant exactly, by the augmented exponential of [`AugmentedHold`] (the lag as extra
//! states, the ramp as a first-order hold, split at the kinks `t1`), the multibody plant by
//! integrating with the force evaluated at every stage time, piece by piece.
//!
//! Random stream (see [`crate::random`]): the estimation noise of drone `j` (numbered
//! `1..n`) is the stream `actuator-noise-<j>` at `(seed, sample)`; sample `k` of a run uses
//! its `k`-th normal, whether or not `s > 0`.

use crate::random::Stream;
use crate::Real;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Longest computation delay, samples.
pub const MAX_DELAY: usize = 100;

/// Largest lift time constant, s.
pub const MAX_TAU: Real = 100.0;

/// The imperfections of one drone's lift (every field at its default: a perfect drone).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneActuator {
    /// Lift time constant `tau`, s (0: no lag).
    pub tau: Real,
    /// Lift rate limit `r`, N/s (`inf`: none; in JSON, which has no infinity, the string
    /// `"inf"`).
    #[serde(with = "rate_limit_serde")]
    pub rate_limit: Real,
    /// Additive lift bias `b`, N.
    pub bias: Real,
    /// Standard deviation `s` of the white lift noise, N (per sample, held over the hold).
    pub noise_sd: Real,
    /// Computation delay `d`, samples.
    pub delay: usize,
}

impl Default for DroneActuator {
    fn default() -> Self {
        DroneActuator {
            tau: 0.0,
            rate_limit: Real::INFINITY,
            bias: 0.0,
            noise_sd: 0.0,
            delay: 0,
        }
    }
}

impl DroneActuator {
    /// Whether this drone's lift is exactly the command (every stage off).
    pub fn is_ideal(&self) -> bool {
        *self == DroneActuator::default()
    }

    /// Whether the lift varies inside a hold (a lag or a rate limit).
    pub fn has_dynamics(&self) -> bool {
        self.tau > 0.0 || self.rate_limit.is_finite()
    }

    /// Checks the ranges: `0 <= tau <= MAX_TAU`, `r > 0` (or `inf`), `b` finite,
    /// `0 <= s` finite, `d <= MAX_DELAY`; the error names the field, the value and the range.
    pub fn validate(&self) -> Result<(), ActuatorError> {
        let bad = |field, value: Real, allowed| {
            Err(ActuatorError {
                field,
                value: value.to_string(),
                allowed,
            })
        };
        if !(self.tau.is_finite() && (0.0..=MAX_TAU).contains(&self.tau)) {
            return bad("tau", self.tau, "a time constant in s, 0 (no lag) to 100");
        }
        if !(self.rate_limit > 0.0) {
            return bad(
                "rate_limit",
                self.rate_limit,
                "a rate in N/s, > 0 (inf: no limit)",
            );
        }
        if !self.bias.is_finite() {
            return bad("bias", self.bias, "finite, in N (additive)");
        }
        if !(self.noise_sd.is_finite() && self.noise_sd >= 0.0) {
            return bad("noise_sd", self.noise_sd, "finite and >= 0, in N");
        }
        if self.delay > MAX_DELAY {
            return bad(
                "delay",
                self.delay as Real,
                "a whole number of samples, 0 to 100",
            );
        }
        Ok(())
    }
}

/// The rate limit as a number, or `"inf"` where a format (JSON) has no infinity.
mod rate_limit_serde {
    use crate::Real;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &Real, s: S) -> Result<S::Ok, S::Error> {
        if v.is_infinite() && *v > 0.0 && s.is_human_readable() {
            s.serialize_str("inf")
        } else {
            s.serialize_f64(*v)
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged, expecting = "a rate in N/s, or \"inf\"")]
    enum NumberOrInf {
        Number(Real),
        Text(String),
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Real, D::Error> {
        match NumberOrInf::deserialize(d)? {
            NumberOrInf::Number(v) => Ok(v),
            NumberOrInf::Text(t) if t == "inf" => Ok(Real::INFINITY),
            NumberOrInf::Text(t) => Err(serde::de::Error::custom(format!(
                "rate limit {t:?}: a rate in N/s, or \"inf\""
            ))),
        }
    }
}

/// An actuator field out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}` = {value}: must be {allowed}")]
pub struct ActuatorError {
    /// Field (`tau`, `rate_limit`, `bias`, `noise_sd`, `delay`).
    pub field: &'static str,
    /// Value given.
    pub value: String,
    /// What is allowed.
    pub allowed: &'static str,
}

/// One smooth piece of a drone's force inside a hold:
/// `f(s) = p + q (s - start) + w e^{-lambda (s - start)}`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Piece {
    /// Time since the hold's start at which the piece begins, s.
    pub start: Real,
    /// Constant part, N.
    pub p: Real,
    /// Slope, N/s.
    pub q: Real,
    /// Amplitude of the decaying exponential, N.
    pub w: Real,
}

impl Piece {
    /// The piece at `s` (time since the hold's start) with decay rate `lambda`.
    pub fn at(&self, s: Real, lambda: Real) -> Real {
        let sigma = s - self.start;
        let e = if self.w != 0.0 {
            self.w * (-lambda * sigma).exp()
        } else {
            0.0
        };
        self.p + self.q * sigma + e
    }
}

/// The inputs over one hold as functions of the time `s` since its start: per input, a
/// first piece until its kink and a second after it (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct InputProfile {
    ts: Real,
    rate: Vec<Real>,
    kink: Vec<Real>,
    first: Vec<Piece>,
    second: Vec<Piece>,
    sorted: Vec<Real>,
    n_sorted: usize,
}

impl InputProfile {
    /// A profile of `m` inputs over holds of `ts`, with decay rates `1/tau` (0 for none).
    pub fn new(ts: Real, rates: &[Real]) -> Self {
        let m = rates.len();
        InputProfile {
            ts,
            rate: rates.to_vec(),
            kink: vec![Real::INFINITY; m],
            first: vec![Piece::default(); m],
            second: vec![Piece::default(); m],
            sorted: vec![0.0; m],
            n_sorted: 0,
        }
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.rate.len()
    }

    /// Length of the hold, s.
    pub fn ts(&self) -> Real {
        self.ts
    }

    /// Decay rate `1/tau` of input `j` (0 without a lag).
    pub fn rate(&self, j: usize) -> Real {
        self.rate[j]
    }

    /// Sets input `j` to `first` until `kink` and `second` after it (`kink >= Ts`: no kink).
    pub fn set(&mut self, j: usize, first: Piece, kink: Real, second: Piece) {
        self.first[j] = first;
        self.kink[j] = kink;
        self.second[j] = second;
    }

    /// Orders the kinks inside the hold (call after the last [`InputProfile::set`]); kinks
    /// within `1e-9 Ts` of the hold's ends or of an earlier kink are merged into it, so no
    /// piece between kinks is shorter than that.
    pub fn seal(&mut self) {
        let tiny = 1e-9 * self.ts;
        self.n_sorted = 0;
        for &k in &self.kink {
            if k > tiny && k < self.ts - tiny {
                self.sorted[self.n_sorted] = k;
                self.n_sorted += 1;
            }
        }
        let sorted = &mut self.sorted[..self.n_sorted];
        sorted.sort_unstable_by(Real::total_cmp);
        let mut kept = 0;
        for i in 0..self.n_sorted {
            if kept == 0 || self.sorted[i] - self.sorted[kept - 1] > tiny {
                self.sorted[kept] = self.sorted[i];
                kept += 1;
            }
        }
        self.n_sorted = kept;
    }

    /// The kinks strictly inside the hold, in time order: the force is smooth between them.
    pub fn kinks(&self) -> &[Real] {
        &self.sorted[..self.n_sorted]
    }

    /// The piece of input `j` in force at `s` (the second from its kink on).
    pub fn piece(&self, j: usize, s: Real) -> Piece {
        if s >= self.kink[j] {
            self.second[j]
        } else {
            self.first[j]
        }
    }

    /// Input `j` at `s`.
    pub fn value(&self, j: usize, s: Real) -> Real {
        self.piece(j, s).at(s, self.rate[j])
    }

    /// Every input at `s`, into `u`.
    pub fn at(&self, s: Real, u: &mut [Real]) {
        for (j, uj) in u.iter_mut().enumerate() {
            *uj = self.value(j, s);
        }
    }

    /// The inputs if they are constant over the whole hold.
    pub fn constant(&self, u: &mut [Real]) -> bool {
        for j in 0..self.rate.len() {
            let f = self.first[j];
            if self.kink[j] < self.ts || f.q != 0.0 || f.w != 0.0 {
                return false;
            }
            u[j] = f.p;
        }
        true
    }
}

/// The pieces of one drone's force over a hold of `ts` from `f0` toward `c` with time
/// constant `tau` and rate limit `r` (module documentation): `(first, kink, second)`.
pub fn lift_pieces(f0: Real, c: Real, tau: Real, r: Real, ts: Real) -> (Piece, Real, Piece) {
    let e0 = c - f0;
    let sgn = if e0 >= 0.0 { 1.0 } else { -1.0 };
    let constant = |start, p| Piece {
        start,
        p,
        q: 0.0,
        w: 0.0,
    };
    let ramp = Piece {
        start: 0.0,
        p: f0,
        q: sgn * r,
        w: 0.0,
    };
    let none = Real::INFINITY;
    // A ramp shorter than this is none (a step of at most r * 1e-9 Ts), a kink this close
    // to the end of the hold is after it: no integrator step is ever that short.
    let tiny = 1e-9 * ts;
    if tau > 0.0 {
        if r.is_finite() && e0.abs() > r * (tau + tiny) {
            let t1 = (e0.abs() - r * tau) / r;
            let decay = Piece {
                start: t1,
                p: c,
                q: 0.0,
                w: -sgn * r * tau,
            };
            if t1 >= ts - tiny {
                (ramp, none, decay)
            } else {
                (ramp, t1, decay)
            }
        } else {
            let decay = Piece {
                start: 0.0,
                p: c,
                q: 0.0,
                w: -e0,
            };
            (decay, none, decay)
        }
    } else if r.is_finite() && e0.abs() > r * tiny {
        let t1 = e0.abs() / r;
        (
            ramp,
            if t1 >= ts - tiny { none } else { t1 },
            constant(t1, c),
        )
    } else {
        (constant(0.0, c), none, constant(0.0, c))
    }
}

/// The actuators of all drones over a run: delay lines, noise streams, lift states, and the
/// profile of the current hold. Allocated once; a hold allocates nothing.
#[derive(Debug, Clone)]
pub struct Actuator {
    drones: Vec<DroneActuator>,
    seed: u64,
    sample: u64,
    streams: Vec<Stream>,
    names: Vec<String>,
    /// Delay lines: drone `j`'s last `d_j` commands, `MAX_DELAY` slots each.
    line: Vec<Real>,
    lift: Vec<Real>,
    target: Vec<Real>,
    k: usize,
    profile: InputProfile,
    dynamic: bool,
}

impl Actuator {
    /// The actuators of `drones` (one per input) over holds of `ts`, their noise drawn from
    /// the streams `actuator-noise-<j>` at `(seed, sample)`.
    pub fn new(
        drones: &[DroneActuator],
        ts: Real,
        seed: u64,
        sample: u64,
    ) -> Result<Self, (usize, ActuatorError)> {
        for (j, d) in drones.iter().enumerate() {
            d.validate().map_err(|e| (j, e))?;
        }
        let m = drones.len();
        let names: Vec<String> = (1..=m).map(|j| format!("actuator-noise-{j}")).collect();
        let rates: Vec<Real> = drones
            .iter()
            .map(|d| if d.tau > 0.0 { 1.0 / d.tau } else { 0.0 })
            .collect();
        Ok(Actuator {
            drones: drones.to_vec(),
            seed,
            sample,
            streams: names.iter().map(|n| Stream::new(seed, sample, n)).collect(),
            names,
            line: vec![0.0; m * MAX_DELAY.max(1)],
            lift: vec![0.0; m],
            target: vec![0.0; m],
            k: 0,
            profile: InputProfile::new(ts, &rates),
            dynamic: drones.iter().any(DroneActuator::has_dynamics),
        })
    }

    /// Whether any drone's lift varies inside a hold (the plant then needs profiles).
    pub fn has_dynamics(&self) -> bool {
        self.dynamic
    }

    /// Decay rates `1/tau` per drone (0 without a lag), for [`Plant::prepare_profiles`](super::Plant::prepare_profiles).
    pub fn rates(&self) -> Vec<Real> {
        (0..self.drones.len())
            .map(|j| self.profile.rate(j))
            .collect()
    }

    /// Number of drones.
    pub fn n_inputs(&self) -> usize {
        self.drones.len()
    }

    /// Back to the start of a run: hover lift, empty delay lines, streams rewound.
    pub fn reset(&mut self) {
        self.line.fill(0.0);
        self.lift.fill(0.0);
        self.target.fill(0.0);
        self.k = 0;
        for (s, n) in self.streams.iter_mut().zip(&self.names) {
            *s = Stream::new(self.seed, self.sample, n);
        }
    }

    /// Takes the command `u` of the current sample and builds the hold's profile; returns
    /// the lift target `c` of every drone (after delay, bias and noise).
    pub fn command(&mut self, u: &[Real]) -> &InputProfile {
        let ts = self.profile.ts();
        for (j, d) in self.drones.iter().enumerate() {
            let delayed = if d.delay == 0 {
                u[j]
            } else {
                let slot = j * MAX_DELAY + self.k % d.delay;
                let old = self.line[slot];
                self.line[slot] = u[j];
                old
            };
            let n = self.streams[j].normal();
            let c = delayed + d.bias + d.noise_sd * n;
            self.target[j] = c;
            let (first, kink, second) = lift_pieces(self.lift[j], c, d.tau, d.rate_limit, ts);
            self.profile.set(j, first, kink, second);
        }
        self.profile.seal();
        self.k += 1;
        &self.profile
    }

    /// The profile of the current hold.
    pub fn profile(&self) -> &InputProfile {
        &self.profile
    }

    /// The lift targets `c` of the current hold (after delay, bias and noise), N.
    pub fn targets(&self) -> &[Real] {
        &self.target
    }

    /// The lift deviations now (at the start of the current hold before
    /// [`Actuator::end_hold`], at its end after), N.
    pub fn lift(&self) -> &[Real] {
        &self.lift
    }

    /// Moves the lift state to the end of the hold.
    pub fn end_hold(&mut self) {
        let ts = self.profile.ts();
        for j in 0..self.lift.len() {
            self.lift[j] = self.profile.value(j, ts);
        }
    }
}

/// `exp(M h)` for any `h`, in buffers allocated once: scaling and squaring of the Taylor
/// series (terms until they fall below `1e-18` of the sum, at most 30, on `M h / 2^s` with
/// `|M h / 2^s| <= 1/4`).
#[derive(Debug, Clone)]
pub struct Expm {
    m: DMatrix<Real>,
    a: DMatrix<Real>,
    term: DMatrix<Real>,
    tmp: DMatrix<Real>,
    /// The last result.
    pub result: DMatrix<Real>,
}

impl Expm {
    /// The workspace for `exp(m h)`.
    pub fn new(m: DMatrix<Real>) -> Self {
        let n = m.nrows();
        let z = || DMatrix::zeros(n, n);
        Expm {
            m,
            a: z(),
            term: z(),
            tmp: z(),
            result: z(),
        }
    }

    /// Computes `exp(M h)` into [`Expm::result`].
    pub fn compute(&mut self, h: Real) {
        let n = self.m.nrows();
        let norm = self
            .m
            .row_iter()
            .map(|r| r.iter().map(|v| v.abs()).sum::<Real>())
            .fold(0.0, Real::max)
            * h.abs();
        let mut s = 0u32;
        while norm / (2.0f64).powi(s as i32) > 0.25 && s < 60 {
            s += 1;
        }
        let scale = h / (2.0f64).powi(s as i32);
        self.a.copy_from(&self.m);
        self.a *= scale;
        self.result.fill_with_identity();
        self.term.fill_with_identity();
        for k in 1..=30 {
            mul_into(&mut self.tmp, &self.term, &self.a, 1.0 / k as Real);
            std::mem::swap(&mut self.term, &mut self.tmp);
            self.result += &self.term;
            if self.term.amax() <= 1e-18 * self.result.amax() {
                break;
            }
        }
        for _ in 0..s {
            mul_into(&mut self.tmp, &self.result, &self.result, 1.0);
            std::mem::swap(&mut self.result, &mut self.tmp);
        }
        debug_assert_eq!(self.result.nrows(), n);
    }
}

/// `out = alpha a b` for square matrices by plain loops (nalgebra's `gemm` on dynamic
/// sizes packs its operands in buffers it allocates on every call).
fn mul_into(out: &mut DMatrix<Real>, a: &DMatrix<Real>, b: &DMatrix<Real>, alpha: Real) {
    let n = a.nrows();
    out.fill(0.0);
    for j in 0..n {
        for k in 0..n {
            let bkj = alpha * b[(k, j)];
            if bkj != 0.0 {
                for i in 0..n {
                    out[(i, j)] += a[(i, k)] * bkj;
                }
            }
        }
    }
}

/// The exact hold of a linear plant `x' = A x + B f(s)` whose inputs are [`InputProfile`]s:
/// the augmented state `z = [x; v; r; e]` with
///
/// ```text
/// x' = A x + B (v + e),   v' = r,   r' = 0,   e' = -diag(lambda) e
/// ```
///
/// carries every piece `p + q s + w e^{-lambda s}` exactly (`v = p + q s`, `r = q`,
/// `e = w e^{-lambda s}`), so `z(s0 + h) = exp(M h) z(s0)`. A sub-step without a kink uses
/// `exp(M dt)` computed once; a sub-step split at kinks uses [`Expm`] on each part, and the
/// pieces are re-read at every split (the force is continuous there, its formula changes).
#[derive(Debug, Clone)]
pub struct AugmentedHold {
    n: usize,
    m: usize,
    dt: Real,
    substeps: usize,
    step: DMatrix<Real>,
    expm: Expm,
    z: Vec<Real>,
}

impl AugmentedHold {
    /// The hold of `(a, b)` in `substeps` sub-steps of `dt` for inputs with decay `rates`.
    pub fn new(
        a: &DMatrix<Real>,
        b: &DMatrix<Real>,
        rates: &[Real],
        dt: Real,
        substeps: usize,
    ) -> Self {
        let (n, m) = (a.nrows(), b.ncols());
        let big = n + 3 * m;
        let mut aug = DMatrix::zeros(big, big);
        aug.view_mut((0, 0), (n, n)).copy_from(a);
        aug.view_mut((0, n), (n, m)).copy_from(b);
        aug.view_mut((0, n + 2 * m), (n, m)).copy_from(b);
        for j in 0..m {
            aug[(n + j, n + m + j)] = 1.0;
            aug[(n + 2 * m + j, n + 2 * m + j)] = -rates[j];
        }
        let step = (&aug * dt).exp();
        AugmentedHold {
            n,
            m,
            dt,
            substeps,
            step,
            expm: Expm::new(aug),
            z: vec![0.0; big],
        }
    }

    /// Loads `z` at `s` with the pieces in force on the part that ends at `to`.
    fn load(&mut self, x: &[Real], input: &InputProfile, s: Real, to: Real) {
        let (n, m) = (self.n, self.m);
        self.z[..n].copy_from_slice(x);
        for j in 0..m {
            let piece = input.piece(j, 0.5 * (s + to));
            let sigma = s - piece.start;
            self.z[n + j] = piece.p + piece.q * sigma;
            self.z[n + m + j] = piece.q;
            self.z[n + 2 * m + j] = if piece.w != 0.0 {
                piece.w * (-input.rate(j) * sigma).exp()
            } else {
                0.0
            };
        }
    }

    fn apply(e: &DMatrix<Real>, z: &[Real], x: &mut [Real]) {
        for (i, xi) in x.iter_mut().enumerate() {
            *xi = (0..z.len()).map(|j| e[(i, j)] * z[j]).sum();
        }
    }

    /// Advances `x` over the hold, observing at the end of every sub-step.
    pub fn advance(
        &mut self,
        x: &mut [Real],
        input: &InputProfile,
        observe: &mut dyn FnMut(Real, &[Real]),
    ) {
        let kinks = input.kinks();
        let mut next = 0;
        for i in 1..=self.substeps {
            let (start, end) = ((i - 1) as Real * self.dt, i as Real * self.dt);
            let mut from = start;
            while next < kinks.len() && kinks[next] <= from {
                next += 1;
            }
            if next < kinks.len() && kinks[next] < end {
                while from < end {
                    let to = if next < kinks.len() && kinks[next] < end {
                        kinks[next]
                    } else {
                        end
                    };
                    self.load(x, input, from, to);
                    self.expm.compute(to - from);
                    Self::apply(&self.expm.result, &self.z, x);
                    from = to;
                    if to < end {
                        next += 1;
                    }
                }
            } else {
                self.load(x, input, start, end);
                Self::apply(&self.step, &self.z, x);
            }
            observe(end, x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taylor_exponential_matches_nalgebra() {
        let m = DMatrix::from_fn(7, 7, |i, j| ((i * 7 + j) as Real * 0.37).sin() * 3.0);
        let mut e = Expm::new(m.clone());
        for h in [1e-4, 0.013, 0.2, 1.7] {
            e.compute(h);
            let reference = (&m * h).exp();
            let err = (&e.result - &reference).amax() / reference.amax();
            assert!(err < 1e-12, "h = {h}: relative error {err}");
        }
    }

    #[test]
    fn pieces_are_continuous_and_follow_the_dynamics() {
        // Rate-limited lag: ramp, then the exponential, value and slope continuous at t1.
        let (tau, r, f0, c) = (0.05, 20.0, 1.0, 9.0);
        let (first, t1, second) = lift_pieces(f0, c, tau, r, 1.0);
        assert!((t1 - (8.0 - 1.0) / 20.0).abs() < 1e-15);
        assert!((first.at(t1, 20.0) - second.at(t1, 20.0)).abs() < 1e-12);
        let slope = |p: Piece, s: Real| (p.at(s + 1e-7, 20.0) - p.at(s - 1e-7, 20.0)) / 2e-7;
        assert!((slope(first, t1) - r).abs() < 1e-5);
        assert!((slope(second, t1) - r).abs() < 1e-5);
        // After t1 the piece solves f' = (c - f) / tau.
        for s in [0.36, 0.4, 0.5] {
            let f = second.at(s, 1.0 / tau);
            let d = (second.at(s + 1e-7, 1.0 / tau) - second.at(s - 1e-7, 1.0 / tau)) / 2e-7;
            assert!((d - (c - f) / tau).abs() < 1e-5, "s = {s}");
        }
        // Small steps are pure lags; no rate limit, no lag: a step.
        let (p, kink, _) = lift_pieces(0.0, 0.5, 0.05, 20.0, 0.2);
        assert!(kink.is_infinite() && p.w == -0.5 && p.p == 0.5);
        let (p, kink, _) = lift_pieces(3.0, -2.0, 0.0, Real::INFINITY, 0.2);
        assert!(
            kink.is_infinite()
                && p == Piece {
                    start: 0.0,
                    p: -2.0,
                    q: 0.0,
                    w: 0.0
                }
        );
        // Pure rate limit: a ramp of slope -r to c.
        let (p, kink, q) = lift_pieces(3.0, -2.0, 0.0, 100.0, 0.2);
        assert!((kink - 0.05).abs() < 1e-15 && p.q == -100.0 && q.p == -2.0);
    }

    #[test]
    fn bad_fields_name_themselves() {
        let bad = |d: DroneActuator| d.validate().unwrap_err().field;
        let base = DroneActuator::default();
        assert!(base.validate().is_ok() && base.is_ideal() && !base.has_dynamics());
        assert_eq!(bad(DroneActuator { tau: -0.1, ..base }), "tau");
        assert_eq!(
            bad(DroneActuator {
                tau: Real::NAN,
                ..base
            }),
            "tau"
        );
        assert_eq!(
            bad(DroneActuator {
                rate_limit: 0.0,
                ..base
            }),
            "rate_limit"
        );
        assert_eq!(
            bad(DroneActuator {
                bias: Real::INFINITY,
                ..base
            }),
            "bias"
        );
        assert_eq!(
            bad(DroneActuator {
                noise_sd: -1.0,
                ..base
            }),
            "noise_sd"
        );
        assert_eq!(bad(DroneActuator { delay: 101, ..base }), "delay");
    }

    #[test]
    fn an_unlimited_rate_survives_json() {
        let d = DroneActuator {
            tau: 0.05,
            ..DroneActuator::default()
        };
        let json = serde_json::to_string(&d).unwrap();
        assert!(json.contains("\"rate_limit\":\"inf\""), "{json}");
        assert_eq!(serde_json::from_str::<DroneActuator>(&json).unwrap(), d);
        let limited = DroneActuator {
            rate_limit: 400.0,
            ..d
        };
        let json = serde_json::to_string(&limited).unwrap();
        assert_eq!(
            serde_json::from_str::<DroneActuator>(&json).unwrap(),
            limited
        );
    }

    #[test]
    fn delay_line_shifts_by_its_length() {
        let d = DroneActuator {
            delay: 3,
            ..DroneActuator::default()
        };
        let mut a = Actuator::new(&[d], 0.2, 1, 0).unwrap();
        let mut seen = vec![];
        for k in 0..8 {
            a.command(&[k as Real + 1.0]);
            seen.push(a.targets()[0]);
        }
        assert_eq!(seen, [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        a.reset();
        a.command(&[7.0]);
        assert_eq!(a.targets()[0], 0.0);
    }
}
