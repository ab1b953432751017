//! Uncertain parameters: a number of a scenario file replaced by a distribution.
//!
//! Any key of the allow-list [`UNCERTAIN_KEYS`] may be an inline table instead of a number:
//!
//! ```toml
//! [params]
//! m_ball = { dist = "normal", mean = 0.1, sd = 0.01 }
//! m_beam = { dist = "truncated-normal", mean = 4.0, sd = 0.2, low = 3.6, high = 4.4 }
//! cable = { dist = "uniform", low = 0.9, high = 1.1 }
//! damping = { dist = "log-uniform", low = 0.25, high = 1.0 }
//! m_drones = [10.0, { dist = "uniform", low = 9.0, high = 11.0 }]
//! [initial]
//! x = { dist = "uniform", low = -0.1, high = 0.1 }
//! ```
//!
//! | `dist` | fields | density on its support | nominal (what the controllers see) |
//! |---|---|---|---|
//! | `normal` | `mean`, `sd >= 0` | `phi((v - mean) / sd) / sd` | `mean` |
//! | `truncated-normal` | `mean`, `sd >= 0`, `low < high`, `low <= mean <= high` | the normal's, renormalized on `[low, high]` | `mean` (the location, not the truncated mean; equal for a symmetric interval) |
//! | `uniform` | `low < high` | `1 / (high - low)` | midpoint `(low + high) / 2` |
//! | `log-uniform` | `0 < low < high` | `1 / (v ln(high / low))` | geometric mean `sqrt(low high)` |
//!
//! `sd = 0` is allowed and collapses the draw to `mean` exactly (a campaign of such
//! distributions repeats the deterministic run bit for bit); `low = high` is refused.
//!
//! The controllers are designed on the scenario with every distribution replaced by its
//! nominal; that scenario is also what `colift simulate` runs. Sample `i` of a campaign
//! seeded `s` draws its plant from one stream, [`Stream::new`]`(s, i, "params")` (stream name
//! [`PARAMS_STREAM`]), the parameters in the order the file gives them. Normals are
//! Box-Muller values of the stream; a truncated normal is drawn by inversion,
//! `v = mean + sd Phi^-1(Phi(a) + u (Phi(b) - Phi(a)))` with `a, b` the standardized bounds
//! (mirrored into the left half so the tail probabilities keep their digits; `Phi` from
//! `erfc`, `Phi^-1` by Acklam's rational approximation polished by Halley steps, at most
//! [`HALLEY_STEPS`]); a log-uniform is `low (high / low)^u`.
//!
//! Besides `[params]` and `[initial]`, the numeric keys of `[air]` and `[drag]`
//! ([`super::AIR_KEYS`], [`super::DRAG_KEYS`]: `air.wind_x`, `air.turbulence.sigma_u`,
//! `air.gusts[0].amplitude`, `drag.beam.cd`, ..), of `[actuator]` ([`super::ACTUATOR_KEYS`],
//! each for every drone, `actuator.tau`, or one, `actuator.tau[1]`) and the measurement
//! noise `measurement.sigma.<state>` may be drawn:
//!
//! ```toml
//! [air]
//! wind_x = { dist = "normal", mean = 3.0, sd = 1.0 }
//! [air.turbulence]
//! sigma_u = { dist = "uniform", low = 0.5, high = 1.5 }
//! sigma_w = 0.5
//! [actuator]
//! tau = { dist = "uniform", low = 0.03, high = 0.07 }
//! [measurement]
//! sigma = { x = { dist = "log-uniform", low = 0.001, high = 0.01 } }
//! ```
//!
//! A drawn value outside what its key allows (a negative `tau`) refuses that sample
//! (its rows say `draw refused` and why); the nominal must be allowed.
//!
//! To let a new section's key be uncertain, add one line to [`UNCERTAIN_KEYS`]: its dotted
//! key pattern and the function that writes the drawn value into a [`Scenario`].

use super::Scenario;
use crate::model::StateLayout;
use crate::random::Stream;
use crate::Real;
use serde::{Deserialize, Serialize};

/// Name of the stream a sample draws its parameters from.
pub const PARAMS_STREAM: &str = "params";

/// Most Halley steps that polish the inverse normal CDF (two reach round-off).
pub const HALLEY_STEPS: usize = 3;

/// Smallest probability a truncated normal's interval must hold under the untruncated
/// normal (below, the inversion loses its digits).
pub const MIN_TRUNCATED_MASS: Real = 1e-12;

/// A distribution of one uncertain parameter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "kebab-case")]
pub enum Distribution {
    /// Normal with mean and standard deviation.
    Normal {
        /// Mean.
        mean: Real,
        /// Standard deviation (0: always the mean).
        sd: Real,
    },
    /// Normal restricted to `[low, high]`.
    TruncatedNormal {
        /// Location (the untruncated mean).
        mean: Real,
        /// Scale (the untruncated standard deviation).
        sd: Real,
        /// Lower end.
        low: Real,
        /// Upper end.
        high: Real,
    },
    /// Uniform on `[low, high]`.
    Uniform {
        /// Lower end.
        low: Real,
        /// Upper end.
        high: Real,
    },
    /// `ln v` uniform on `[ln low, ln high]`.
    LogUniform {
        /// Lower end (> 0).
        low: Real,
        /// Upper end.
        high: Real,
    },
}

/// The `dist` names, as written in files.
pub const DIST_NAMES: [&str; 4] = ["normal", "truncated-normal", "uniform", "log-uniform"];

/// Standard normal CDF, `Phi(z) = erfc(-z / sqrt 2) / 2`.
pub fn normal_cdf(z: Real) -> Real {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// Standard normal quantile `Phi^-1(p)` for `0 < p < 1` (Acklam's approximation, then Halley
/// steps on `Phi(z) - p`); `-inf` / `+inf` at 0 / 1.
pub fn normal_quantile(p: Real) -> Real {
    if p <= 0.0 {
        return Real::NEG_INFINITY;
    }
    if p >= 1.0 {
        return Real::INFINITY;
    }
    const A: [Real; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [Real; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [Real; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [Real; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: Real| {
        let t = (-2.0 * q.ln()).sqrt();
        (((((C[0] * t + C[1]) * t + C[2]) * t + C[3]) * t + C[4]) * t + C[5])
            / ((((D[0] * t + D[1]) * t + D[2]) * t + D[3]) * t + 1.0)
    };
    let mut z = if p < 0.02425 {
        tail(p)
    } else if p > 1.0 - 0.02425 {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    };
    for _ in 0..HALLEY_STEPS {
        // e = Phi(z) - p; in the upper half as (1 - p) - Q(z), Q(z) = erfc(z / sqrt 2) / 2,
        // so the upper tail keeps its digits.
        let e = if p > 0.5 {
            (1.0 - p) - 0.5 * libm::erfc(z / std::f64::consts::SQRT_2)
        } else {
            normal_cdf(z) - p
        };
        let u = e * (2.0 * std::f64::consts::PI).sqrt() * (0.5 * z * z).exp();
        let dz = u / (1.0 + 0.5 * z * u);
        z -= dz;
        if dz.abs() <= 1e-16 * z.abs().max(1e-300) {
            break;
        }
    }
    z
}

impl Distribution {
    /// The `dist` name.
    pub fn name(&self) -> &'static str {
        match self {
            Distribution::Normal { .. } => "normal",
            Distribution::TruncatedNormal { .. } => "truncated-normal",
            Distribution::Uniform { .. } => "uniform",
            Distribution::LogUniform { .. } => "log-uniform",
        }
    }

    /// The nominal value the controllers are designed on (see the module table).
    pub fn nominal(&self) -> Real {
        match *self {
            Distribution::Normal { mean, .. } | Distribution::TruncatedNormal { mean, .. } => mean,
            Distribution::Uniform { low, high } => 0.5 * (low + high),
            Distribution::LogUniform { low, high } => (low * high).sqrt(),
        }
    }

    /// Checks the parameters; the error names the field at fault and what is allowed.
    pub fn validate(&self) -> Result<(), DistError> {
        let bad = |field: &'static str, value: Real, allowed: String| {
            Err(DistError {
                field,
                value,
                allowed,
            })
        };
        let fields: Vec<(&'static str, Real)> = match *self {
            Distribution::Normal { mean, sd } => vec![("mean", mean), ("sd", sd)],
            Distribution::TruncatedNormal {
                mean,
                sd,
                low,
                high,
            } => vec![("mean", mean), ("sd", sd), ("low", low), ("high", high)],
            Distribution::Uniform { low, high } | Distribution::LogUniform { low, high } => {
                vec![("low", low), ("high", high)]
            }
        };
        for (field, v) in fields {
            if !v.is_finite() {
                return bad(field, v, "finite".into());
            }
        }
        match *self {
            Distribution::Normal { sd, .. } | Distribution::TruncatedNormal { sd, .. }
                if sd < 0.0 =>
            {
                return bad("sd", sd, ">= 0 (0 collapses the draw to `mean`)".into());
            }
            Distribution::TruncatedNormal { low, high, .. }
            | Distribution::Uniform { low, high }
            | Distribution::LogUniform { low, high }
                if low >= high =>
            {
                return bad("low", low, format!("below `high` = {high}"));
            }
            _ => {}
        }
        match *self {
            Distribution::LogUniform { low, .. } if low <= 0.0 => bad(
                "low",
                low,
                "> 0 (a log-uniform lives on positive numbers)".into(),
            ),
            Distribution::TruncatedNormal {
                mean,
                sd,
                low,
                high,
            } => {
                if !(low..=high).contains(&mean) {
                    return bad(
                        "mean",
                        mean,
                        format!("inside [low, high] = [{low}, {high}] (it is the nominal)"),
                    );
                }
                if sd > 0.0 && self.truncated_mass() < MIN_TRUNCATED_MASS {
                    return bad(
                        "sd",
                        sd,
                        format!("large enough that [low, high] holds at least {MIN_TRUNCATED_MASS:e} of the normal's probability"),
                    );
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// `Phi(b) - Phi(a)` of a truncated normal (1 for the others).
    fn truncated_mass(&self) -> Real {
        match *self {
            Distribution::TruncatedNormal {
                mean,
                sd,
                low,
                high,
            } => {
                let (a, b) = mirrored((low - mean) / sd, (high - mean) / sd);
                normal_cdf(b) - normal_cdf(a)
            }
            _ => 1.0,
        }
    }

    /// One draw from `stream` (valid parameters assumed: [`Distribution::validate`]).
    pub fn sample(&self, stream: &mut Stream) -> Real {
        match *self {
            Distribution::Normal { mean, sd } => {
                let z = stream.normal();
                if sd == 0.0 {
                    mean
                } else {
                    mean + sd * z
                }
            }
            Distribution::TruncatedNormal {
                mean,
                sd,
                low,
                high,
            } => {
                let u = stream.uniform();
                if sd == 0.0 {
                    return mean;
                }
                let (a0, b0) = ((low - mean) / sd, (high - mean) / sd);
                let flip = a0 > -b0;
                let (a, b) = mirrored(a0, b0);
                let (pa, pb) = (normal_cdf(a), normal_cdf(b));
                let z = normal_quantile(pa + u * (pb - pa)).clamp(a, b);
                let z = if flip { -z } else { z };
                (mean + sd * z).clamp(low, high)
            }
            Distribution::Uniform { low, high } => {
                let u = stream.uniform();
                (low + u * (high - low)).clamp(low, high)
            }
            Distribution::LogUniform { low, high } => {
                let u = stream.uniform();
                (low * (high / low).powf(u)).clamp(low, high)
            }
        }
    }

    /// The CDF `P(V <= v)`.
    pub fn cdf(&self, v: Real) -> Real {
        match *self {
            Distribution::Normal { mean, sd } => {
                if sd == 0.0 {
                    Real::from(u8::from(v >= mean))
                } else {
                    normal_cdf((v - mean) / sd)
                }
            }
            Distribution::TruncatedNormal {
                mean,
                sd,
                low,
                high,
            } => {
                if sd == 0.0 {
                    return Real::from(u8::from(v >= mean));
                }
                let v = v.clamp(low, high);
                let (a, b, x) = ((low - mean) / sd, (high - mean) / sd, (v - mean) / sd);
                if a > -b {
                    // Mirrored: P(V <= v) = P(-Z >= -x) on [-b, -a].
                    let (pa, pb) = (normal_cdf(-b), normal_cdf(-a));
                    (pb - normal_cdf(-x)) / (pb - pa)
                } else {
                    let (pa, pb) = (normal_cdf(a), normal_cdf(b));
                    (normal_cdf(x) - pa) / (pb - pa)
                }
            }
            Distribution::Uniform { low, high } => ((v - low) / (high - low)).clamp(0.0, 1.0),
            Distribution::LogUniform { low, high } => {
                if v <= low {
                    0.0
                } else {
                    ((v / low).ln() / (high / low).ln()).clamp(0.0, 1.0)
                }
            }
        }
    }
}

/// The standardized interval `[a, b]`, mirrored to `[-b, -a]` when it lies more to the
/// right of 0 than to the left (its CDF values are then tail probabilities, full precision).
fn mirrored(a: Real, b: Real) -> (Real, Real) {
    if a > -b {
        (-b, -a)
    } else {
        (a, b)
    }
}

/// A bad distribution parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}` = {value}: must be {allowed}")]
pub struct DistError {
    /// The field (`sd`, `low`, ..).
    pub field: &'static str,
    /// Its value.
    pub value: Real,
    /// What is allowed.
    pub allowed: String,
}

/// Which element of a key pattern a parameter addresses.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub enum Slot {
    /// The key itself (`params.m_ball`).
    Whole,
    /// An array element (`params.m_drones[1]`).
    Index(usize),
    /// A named entry (`initial.z1`).
    Name(String),
}

/// An allowed uncertain key: its pattern (`params.m_ball`; `params.m_drones[]` for any
/// element, `air.gusts[].t` for a field of any element; `initial.*` for any name) and how a drawn value enters a scenario (an error
/// text when the slot does not exist).
pub struct UncertainKey {
    /// Dotted key pattern.
    pub pattern: &'static str,
    /// Writes `value` into the scenario.
    pub apply: fn(&mut Scenario, &Slot, Real) -> Result<(), String>,
}

fn state(sc: &mut Scenario, slot: &Slot, v: Real, initial: bool) -> Result<(), String> {
    let layout: StateLayout = sc.layout();
    let Slot::Name(name) = slot else {
        return Err("a state name".into());
    };
    let i = layout
        .state_names()
        .iter()
        .position(|n| n == name)
        .ok_or_else(|| format!("a state name: {}", layout.state_names().join(", ")))?;
    if initial {
        sc.x0[i] = v;
    }
    Ok(())
}

/// The keys that may hold a distribution, one entry per key pattern.
pub const UNCERTAIN_KEYS: &[UncertainKey] = &[
    UncertainKey {
        pattern: "params.m_ball",
        apply: |s, _, v| Ok(s.params.m_ball = v),
    },
    UncertainKey {
        pattern: "params.m_beam",
        apply: |s, _, v| Ok(s.params.m_beam = v),
    },
    UncertainKey {
        pattern: "params.cable",
        apply: |s, _, v| Ok(s.params.cable = v),
    },
    UncertainKey {
        pattern: "params.damping",
        apply: |s, _, v| Ok(s.params.damping = v),
    },
    UncertainKey {
        pattern: "params.gravity",
        apply: |s, _, v| Ok(s.params.gravity = v),
    },
    UncertainKey {
        pattern: "params.m_drones[]",
        apply: drone_mass,
    },
    UncertainKey {
        pattern: "initial.*",
        apply: |s, slot, v| state(s, slot, v, true),
    },
    // [air] (AIR_KEYS): the steady wind, the density, the turbulence's numbers, the gusts.
    UncertainKey {
        pattern: "air.rho",
        apply: |s, _, v| {
            air(s)?.rho = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.wind_x",
        apply: |s, _, v| {
            air(s)?.wind_x = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.wind_z",
        apply: |s, _, v| {
            air(s)?.wind_z = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.turbulence.w20",
        apply: |s, _, v| Ok(turbulence(s)?.w20 = Some(v)),
    },
    UncertainKey {
        pattern: "air.turbulence.sigma_u",
        apply: |s, _, v| {
            turbulence(s)?.sigma_u = Some(v);
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.turbulence.sigma_w",
        apply: |s, _, v| {
            turbulence(s)?.sigma_w = Some(v);
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.turbulence.length_u",
        apply: |s, _, v| {
            turbulence(s)?.length_u = Some(v);
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.turbulence.length_w",
        apply: |s, _, v| {
            turbulence(s)?.length_w = Some(v);
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.turbulence.altitude",
        apply: |s, _, v| {
            turbulence(s)?.altitude = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.turbulence.speed",
        apply: |s, _, v| {
            turbulence(s)?.speed = Some(v);
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.turbulence.dt",
        apply: |s, _, v| {
            turbulence(s)?.dt = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.gusts[].t",
        apply: |s, slot, v| {
            gust(s, slot)?.t = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.gusts[].duration",
        apply: |s, slot, v| {
            gust(s, slot)?.duration = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.gusts[].amplitude",
        apply: |s, slot, v| {
            gust(s, slot)?.amplitude = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.gusts[].direction",
        apply: |s, slot, v| {
            gust(s, slot)?.direction = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "air.gusts[].hold",
        apply: |s, slot, v| {
            gust(s, slot)?.hold = Some(v);
            Ok(())
        },
    },
    // [drag] (DRAG_KEYS).
    UncertainKey {
        pattern: "drag.drones.cd",
        apply: |s, _, v| {
            drag(s)?.drones.cd = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "drag.drones.area",
        apply: |s, _, v| {
            drag(s)?.drones.area = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "drag.beam.cd",
        apply: |s, _, v| {
            drag(s)?.beam.cd = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "drag.beam.area",
        apply: |s, _, v| {
            drag(s)?.beam.area = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "drag.ball.cd",
        apply: |s, _, v| {
            drag(s)?.ball.cd = v;
            Ok(())
        },
    },
    UncertainKey {
        pattern: "drag.ball.area",
        apply: |s, _, v| {
            drag(s)?.ball.area = v;
            Ok(())
        },
    },
    // [actuator] (ACTUATOR_KEYS): one number for every drone, or a list's element.
    UncertainKey {
        pattern: "actuator.tau",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.tau = v),
    },
    UncertainKey {
        pattern: "actuator.tau[]",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.tau = v),
    },
    UncertainKey {
        pattern: "actuator.rate_limit",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.rate_limit = v),
    },
    UncertainKey {
        pattern: "actuator.rate_limit[]",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.rate_limit = v),
    },
    UncertainKey {
        pattern: "actuator.bias",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.bias = v),
    },
    UncertainKey {
        pattern: "actuator.bias[]",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.bias = v),
    },
    UncertainKey {
        pattern: "actuator.noise_sd",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.noise_sd = v),
    },
    UncertainKey {
        pattern: "actuator.noise_sd[]",
        apply: |s, slot, v| actuator(s, slot, v, |d, v| d.noise_sd = v),
    },
    // [measurement] (MEASUREMENT_KEY_PREFIX): the noise sigma of a state, by name.
    UncertainKey {
        pattern: "measurement.sigma.*",
        apply: measurement_sigma,
    },
    // [position_loop] (POSITION_LOOP_KEYS): one number for every drone, or a list's element.
    UncertainKey {
        pattern: "position_loop.stiffness",
        apply: |s, slot, v| position_loop(s, slot, v, |l| &mut l.stiffness),
    },
    UncertainKey {
        pattern: "position_loop.stiffness[]",
        apply: |s, slot, v| position_loop(s, slot, v, |l| &mut l.stiffness),
    },
    UncertainKey {
        pattern: "position_loop.damping",
        apply: |s, slot, v| position_loop(s, slot, v, |l| &mut l.damping),
    },
    UncertainKey {
        pattern: "position_loop.damping[]",
        apply: |s, slot, v| position_loop(s, slot, v, |l| &mut l.damping),
    },
];

/// Writes a drawn position-loop value into every drone (`position_loop.stiffness`) or one
/// (`position_loop.stiffness[1]`) of the `[position_loop]` section.
fn position_loop(
    sc: &mut Scenario,
    slot: &Slot,
    v: Real,
    field: fn(&mut super::PositionLoopSpec) -> &mut super::PerDrone,
) -> Result<(), String> {
    let n = sc.layout().n_drones;
    let spec = sc
        .position_loop
        .as_mut()
        .ok_or_else(|| "a [position_loop] section in the scenario".to_string())?;
    let value = field(spec);
    match slot {
        Slot::Whole => {
            *value = super::PerDrone::All(v);
            Ok(())
        }
        Slot::Index(j) if *j < n => {
            let mut each = match value {
                super::PerDrone::All(x) => vec![*x; n],
                super::PerDrone::Each(l) => l.clone(),
            };
            if each.len() != n {
                return Err(format!("a list of {n} values, one per drone"));
            }
            each[*j] = v;
            *value = super::PerDrone::Each(each);
            Ok(())
        }
        _ => Err(format!("a drone index below {n}")),
    }
}

/// The `[air]` section a drawn value goes into.
fn air(sc: &mut Scenario) -> Result<&mut super::AirSpec, String> {
    sc.air
        .as_mut()
        .ok_or_else(|| "an [air] section in the scenario".into())
}

/// The `[air.turbulence]` table a drawn value goes into.
fn turbulence(sc: &mut Scenario) -> Result<&mut super::TurbulenceSpec, String> {
    air(sc)?
        .turbulence
        .as_mut()
        .ok_or_else(|| "an [air.turbulence] table in the scenario".into())
}

/// The gust of `slot` a drawn value goes into.
fn gust<'s>(sc: &'s mut Scenario, slot: &Slot) -> Result<&'s mut crate::air::Gust, String> {
    let gusts = &mut air(sc)?.gusts;
    let n = gusts.len();
    match slot {
        Slot::Index(i) if *i < n => Ok(&mut gusts[*i]),
        _ => Err(format!("a gust index below {n}")),
    }
}

/// The `[drag]` section a drawn value goes into.
fn drag(sc: &mut Scenario) -> Result<&mut super::DragSpec, String> {
    sc.drag
        .as_mut()
        .ok_or_else(|| "a [drag] section in the scenario".into())
}

/// Writes a drawn actuator value: into every drone (`actuator.tau`) or one
/// (`actuator.tau[1]`); perfect drones (no actuator) start from the default actuator.
fn actuator(
    sc: &mut Scenario,
    slot: &Slot,
    v: Real,
    set: fn(&mut crate::sim::DroneActuator, Real),
) -> Result<(), String> {
    let n = sc.layout().n_drones;
    if sc.actuator.is_empty() {
        sc.actuator = vec![crate::sim::DroneActuator::default(); n];
    }
    match slot {
        Slot::Whole => {
            sc.actuator.iter_mut().for_each(|d| set(d, v));
            Ok(())
        }
        Slot::Index(j) if *j < n => {
            set(&mut sc.actuator[*j], v);
            Ok(())
        }
        _ => Err(format!("a drone index below {n}")),
    }
}

/// Writes a drawn measurement noise sigma of the state named by `slot` (no noise: the
/// others 0).
fn measurement_sigma(sc: &mut Scenario, slot: &Slot, v: Real) -> Result<(), String> {
    let layout = sc.layout();
    let names = layout.state_names();
    let i = match slot {
        Slot::Name(name) => names.iter().position(|n| n == name),
        _ => None,
    }
    .ok_or_else(|| format!("a state name: {}", names.join(", ")))?;
    if sc.measurement.is_empty() {
        sc.measurement = vec![0.0; layout.n_states()];
    }
    sc.measurement[i] = v;
    Ok(())
}

fn drone_mass(sc: &mut Scenario, slot: &Slot, v: Real) -> Result<(), String> {
    let n = sc.params.m_drones.len();
    match slot {
        Slot::Index(i) if *i < n => Ok(sc.params.m_drones[*i] = v),
        _ => Err(format!("an index below {n}")),
    }
}

/// Matches a dotted key (`params.m_drones[1]`) against the allow-list.
pub fn find_key(key: &str) -> Option<(&'static UncertainKey, Slot)> {
    UNCERTAIN_KEYS.iter().find_map(|k| {
        if let Some((prefix, suffix)) = k.pattern.split_once("[]") {
            let (index, rest) = key
                .strip_prefix(prefix)?
                .strip_prefix('[')?
                .split_once(']')?;
            (rest == suffix && index.bytes().all(|b| b.is_ascii_digit()))
                .then(|| index.parse().ok())
                .flatten()
                .map(|i| (k, Slot::Index(i)))
        } else if let Some(prefix) = k.pattern.strip_suffix('*') {
            let name = key.strip_prefix(prefix)?;
            (!name.is_empty() && !name.contains(['.', '[']))
                .then(|| (k, Slot::Name(name.to_string())))
        } else {
            (key == k.pattern).then_some((k, Slot::Whole))
        }
    })
}

/// The allowed patterns, for messages.
pub fn allowed_keys() -> String {
    UNCERTAIN_KEYS
        .iter()
        .map(|k| format!("`{}`", k.pattern))
        .collect::<Vec<_>>()
        .join(", ")
}

/// One uncertain parameter of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Uncertain {
    /// Dotted key (`params.m_drones[1]`): the column name in campaign tables.
    pub key: String,
    /// Its distribution.
    pub dist: Distribution,
    /// Which element of the pattern.
    #[serde(skip)]
    pub slot: Slot,
    /// Index into [`UNCERTAIN_KEYS`].
    #[serde(skip)]
    pub entry: usize,
}

/// The uncertain parameters of a scenario, in file order.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Uncertainty {
    /// The parameters.
    pub params: Vec<Uncertain>,
}

impl Uncertainty {
    /// Whether nothing is uncertain.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// The draws of campaign sample `sample` (seed `seed`), one per parameter in order,
    /// from the stream [`PARAMS_STREAM`].
    pub fn draw(&self, seed: u64, sample: u64) -> Vec<Real> {
        let mut stream = Stream::new(seed, sample, PARAMS_STREAM);
        self.params
            .iter()
            .map(|p| p.dist.sample(&mut stream))
            .collect()
    }

    /// Writes `values` (one per parameter) into `scenario`.
    pub fn apply(&self, scenario: &mut Scenario, values: &[Real]) -> Result<(), String> {
        for (p, &v) in self.params.iter().zip(values) {
            (UNCERTAIN_KEYS[p.entry].apply)(scenario, &p.slot, v)
                .map_err(|allowed| format!("`{}`: {allowed}", p.key))?;
        }
        Ok(())
    }

    /// Uncertain parameters from `(key, distribution)` pairs (keys of [`UNCERTAIN_KEYS`]);
    /// the error names the key and what is wrong.
    pub fn from_keys(pairs: &[(&str, Distribution)]) -> Result<Self, String> {
        let mut params = vec![];
        for &(key, dist) in pairs {
            let (entry, slot) = find_key(key).ok_or_else(|| {
                format!(
                    "`{key}`: not an uncertain parameter; allowed: {}",
                    allowed_keys()
                )
            })?;
            dist.validate().map_err(|e| format!("`{key}`: {e}"))?;
            let entry = UNCERTAIN_KEYS
                .iter()
                .position(|k| std::ptr::eq(k, entry))
                .expect("the entry is in the table");
            params.push(Uncertain {
                key: key.into(),
                dist,
                slot,
                entry,
            });
        }
        Ok(Uncertainty { params })
    }

    /// The nominal values (what the controllers are designed on).
    pub fn nominal(&self) -> Vec<Real> {
        self.params.iter().map(|p| p.dist.nominal()).collect()
    }
}

/// A distribution error at a byte offset of the file text.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    /// Byte offset.
    pub offset: usize,
    /// Dotted key path.
    pub key: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// Finds every distribution in scenario text, checks it, and returns the text with each
/// replaced by its nominal value (padded with spaces to the same length, newlines kept, so
/// every later error keeps its line and column) and the uncertain parameters in file order.
pub fn nominal_text(text: &str) -> Result<(String, Uncertainty), Located> {
    let Ok(doc) = toml_edit::Document::parse(text.to_string()) else {
        // The scenario parser reports the syntax error.
        return Ok((text.to_string(), Uncertainty::default()));
    };
    let mut found = vec![];
    for (k, item) in doc.iter() {
        walk(item, k.to_string(), &mut found)?;
    }
    found.sort_by_key(|f: &(usize, usize, Uncertain)| f.0);
    let mut out = text.as_bytes().to_vec();
    let mut params = vec![];
    for (start, end, u) in found {
        let number = format!("{:?}", u.dist.nominal());
        let span = &mut out[start..end];
        if number.len() > span.len() {
            return Err(Located {
                offset: start,
                key: u.key,
                message: "the nominal value does not fit in place; write the distribution's fields with more room".into(),
            });
        }
        for (i, b) in span.iter_mut().enumerate() {
            if i < number.len() {
                *b = number.as_bytes()[i];
            } else if *b != b'\n' && *b != b'\r' {
                *b = b' ';
            }
        }
        params.push(u);
    }
    let text = String::from_utf8(out).expect("ASCII replaced ASCII-or-UTF-8 spans");
    Ok((text, Uncertainty { params }))
}

/// Collects the inline tables with a `dist` key under `item` (path `path`).
fn walk(
    item: &toml_edit::Item,
    path: String,
    found: &mut Vec<(usize, usize, Uncertain)>,
) -> Result<(), Located> {
    match item {
        toml_edit::Item::Value(v) => walk_value(v, path, found),
        toml_edit::Item::Table(t) => {
            if t.contains_key("dist") {
                let offset = t.span().map_or(0, |s| s.start);
                return Err(Located {
                    offset,
                    key: path.clone(),
                    message: format!("`{path}`: write a distribution as an inline table, `{path} = {{ dist = \"normal\", mean = .., sd = .. }}`"),
                });
            }
            for (k, v) in t.iter() {
                walk(v, format!("{path}.{k}"), found)?;
            }
            Ok(())
        }
        toml_edit::Item::ArrayOfTables(a) => {
            for (i, t) in a.iter().enumerate() {
                walk(
                    &toml_edit::Item::Table(t.clone()),
                    format!("{path}[{i}]"),
                    found,
                )?;
            }
            Ok(())
        }
        toml_edit::Item::None => Ok(()),
    }
}

fn walk_value(
    v: &toml_edit::Value,
    path: String,
    found: &mut Vec<(usize, usize, Uncertain)>,
) -> Result<(), Located> {
    match v {
        toml_edit::Value::InlineTable(t) if t.contains_key("dist") => {
            let span = v.span().unwrap_or(0..0);
            let u = distribution(t, &path, span.start)?;
            found.push((span.start, span.end, u));
            Ok(())
        }
        toml_edit::Value::InlineTable(t) => {
            for (k, v) in t.iter() {
                walk_value(v, format!("{path}.{k}"), found)?;
            }
            Ok(())
        }
        toml_edit::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                walk_value(v, format!("{path}[{i}]"), found)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// The distribution of one inline table at `path` (starting at byte `start`).
fn distribution(
    t: &toml_edit::InlineTable,
    path: &str,
    start: usize,
) -> Result<Uncertain, Located> {
    let at = |item: Option<&toml_edit::Value>, message: String| Located {
        offset: item.and_then(|v| v.span()).map_or(start, |s| s.start),
        key: path.to_string(),
        message: format!("`{path}`: {message}"),
    };
    let Some((entry, slot)) = find_key(path) else {
        return Err(at(
            None,
            format!(
                "a distribution on a key that is not an uncertain parameter; allowed: {}",
                allowed_keys()
            ),
        ));
    };
    let entry_index = UNCERTAIN_KEYS
        .iter()
        .position(|k| std::ptr::eq(k, entry))
        .expect("the entry is in the table");
    let dist_value = t.get("dist");
    let name = dist_value.and_then(|v| v.as_str()).unwrap_or("");
    let fields: &[&str] = match name {
        "normal" => &["mean", "sd"],
        "truncated-normal" => &["mean", "sd", "low", "high"],
        "uniform" | "log-uniform" => &["low", "high"],
        _ => {
            return Err(at(
                dist_value,
                format!(
                    "`dist` = {}: a distribution name: {}",
                    dist_value.map_or("?".into(), |v| v.to_string().trim().to_string()),
                    DIST_NAMES.map(|n| format!("\"{n}\"")).join(", ")
                ),
            ))
        }
    };
    for (k, v) in t.iter() {
        if k != "dist" && !fields.contains(&k) {
            return Err(at(
                Some(v),
                format!(
                    "unknown field `{k}` of a `{name}` distribution; it takes {}",
                    fields.join(", ")
                ),
            ));
        }
    }
    let mut values = [0.0; 4];
    for (i, f) in fields.iter().enumerate() {
        let v = t.get(f);
        values[i] = match v.and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as Real)))
        {
            Some(x) => x,
            None if v.is_none() => {
                return Err(at(
                    None,
                    format!("a `{name}` distribution needs {}", fields.join(", ")),
                ))
            }
            None => return Err(at(v, format!("`{f}`: a number"))),
        };
    }
    let dist = match name {
        "normal" => Distribution::Normal {
            mean: values[0],
            sd: values[1],
        },
        "truncated-normal" => Distribution::TruncatedNormal {
            mean: values[0],
            sd: values[1],
            low: values[2],
            high: values[3],
        },
        "uniform" => Distribution::Uniform {
            low: values[0],
            high: values[1],
        },
        _ => Distribution::LogUniform {
            low: values[0],
            high: values[1],
        },
    };
    dist.validate()
        .map_err(|e| at(t.get(e.field), format!("{name} distribution: {e}")))?;
    Ok(Uncertain {
        key: path.to_string(),
        dist,
        slot,
        entry: entry_index,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Kolmogorov-Smirnov statistic of `n` draws against the distribution's CDF.
    fn ks(dist: Distribution, n: usize, seed: u64) -> Real {
        let mut s = Stream::new(seed, 0, "ks-test");
        let mut v: Vec<Real> = (0..n).map(|_| dist.sample(&mut s)).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let nf = n as Real;
        v.iter()
            .enumerate()
            .map(|(i, &x)| {
                let f = dist.cdf(x);
                (f - i as Real / nf)
                    .abs()
                    .max(((i + 1) as Real / nf - f).abs())
            })
            .fold(0.0, Real::max)
    }

    #[test]
    fn every_distribution_passes_kolmogorov_smirnov_at_99_9_percent() {
        // Critical value of D_n at alpha = 0.001: 1.949 / sqrt(n) (asymptotic). Seeded: the
        // draws are fixed; a wrong sampler or CDF gives D of order 0.01-1 at n = 20,000.
        let n = 20_000;
        let critical = 1.949 / (n as Real).sqrt();
        let cases = [
            Distribution::Normal {
                mean: 0.1,
                sd: 0.01,
            },
            Distribution::TruncatedNormal {
                mean: 4.0,
                sd: 0.4,
                low: 3.6,
                high: 4.4,
            },
            // One-sided, each way (the mirrored branch and the direct one).
            Distribution::TruncatedNormal {
                mean: 3.0,
                sd: 0.5,
                low: 3.0,
                high: 9.0,
            },
            Distribution::TruncatedNormal {
                mean: -2.5,
                sd: 1.0,
                low: -9.0,
                high: -2.5,
            },
            Distribution::Uniform {
                low: 0.9,
                high: 1.1,
            },
            Distribution::LogUniform {
                low: 0.05,
                high: 5.0,
            },
        ];
        for (i, d) in cases.into_iter().enumerate() {
            d.validate().unwrap();
            let stat = ks(d, n, 20261213 + i as u64);
            assert!(stat < critical, "{d:?}: D = {stat} >= {critical}");
        }
        // The test can fail: a normal drawn with the wrong sd is caught.
        let wrong = Distribution::Normal {
            mean: 0.1,
            sd: 0.0105,
        };
        let mut s = Stream::new(1, 0, "ks-test");
        let mut v: Vec<Real> = (0..n).map(|_| wrong.sample(&mut s)).collect();
        v.sort_by(|a, b| a.total_cmp(b));
        let right = Distribution::Normal {
            mean: 0.1,
            sd: 0.01,
        };
        let d = v
            .iter()
            .enumerate()
            .map(|(i, &x)| (right.cdf(x) - (i as Real + 0.5) / n as Real).abs())
            .fold(0.0, Real::max);
        assert!(d > critical, "{d}");
    }

    #[test]
    fn the_normal_quantile_inverts_the_cdf_to_round_off() {
        for &z in &[-37.0, -8.0, -3.0, -1.0, -1e-3, 0.0, 0.5, 2.0, 5.0, 8.0] {
            let p = normal_cdf(z);
            let back = normal_quantile(p);
            // Above 0, p = Phi(z) near 1 keeps only eps of absolute precision: the best any
            // inverse can do is eps / phi(z).
            let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
            let tol = 1e-12 * z.abs().max(1.0)
                + if z > 0.0 {
                    2.0 * Real::EPSILON / pdf
                } else {
                    0.0
                };
            assert!((back - z).abs() <= tol, "{z}: {back}");
        }
        // Known values: Phi(1.959963984540054) = 0.975.
        assert!((normal_quantile(0.975) - 1.959963984540054).abs() < 1e-14);
        assert!((normal_cdf(1.0) - 0.841344746068543).abs() < 1e-14);
    }

    #[test]
    fn degenerate_draws_are_the_nominal_and_bad_parameters_name_their_field() {
        let mut s = Stream::new(3, 4, "params");
        let d = Distribution::Normal { mean: 0.1, sd: 0.0 };
        assert_eq!(d.sample(&mut s), 0.1);
        let t = Distribution::TruncatedNormal {
            mean: 4.0,
            sd: 0.0,
            low: 3.0,
            high: 5.0,
        };
        assert_eq!(t.sample(&mut s), 4.0);
        assert_eq!(
            Distribution::LogUniform {
                low: 1.0,
                high: 4.0
            }
            .nominal(),
            2.0
        );
        assert_eq!(
            Distribution::Uniform {
                low: 1.0,
                high: 4.0
            }
            .nominal(),
            2.5
        );
        let field = |d: Distribution| d.validate().unwrap_err().field;
        assert_eq!(
            field(Distribution::Normal {
                mean: 0.0,
                sd: -1.0
            }),
            "sd"
        );
        assert_eq!(
            field(Distribution::Uniform {
                low: 1.0,
                high: 1.0
            }),
            "low"
        );
        assert_eq!(
            field(Distribution::LogUniform {
                low: 0.0,
                high: 1.0
            }),
            "low"
        );
        assert_eq!(
            field(Distribution::LogUniform {
                low: 2.0,
                high: 1.0
            }),
            "low"
        );
        let t = Distribution::TruncatedNormal {
            mean: 6.0,
            sd: 1.0,
            low: 3.0,
            high: 5.0,
        };
        assert_eq!(field(t), "mean");
        let t = Distribution::TruncatedNormal {
            mean: 0.0,
            sd: 1e-3,
            low: 0.0,
            high: 1.0,
        };
        t.validate().unwrap();
        let t = Distribution::Normal {
            mean: Real::NAN,
            sd: 1.0,
        };
        assert_eq!(field(t), "mean");
    }

    #[test]
    fn every_numeric_key_of_air_drag_actuator_and_measurement_may_be_drawn() {
        use super::super::{ACTUATOR_KEYS, AIR_KEYS, DRAG_KEYS, MEASUREMENT_KEY_PREFIX};
        let mut keys: Vec<String> = AIR_KEYS
            .iter()
            .chain(DRAG_KEYS)
            .map(|k| k.replace("[]", "[0]"))
            .collect();
        for k in ACTUATOR_KEYS {
            keys.push(k.to_string());
            keys.push(format!("{k}[1]"));
        }
        keys.push(format!("{MEASUREMENT_KEY_PREFIX}.x"));
        keys.push(format!("{MEASUREMENT_KEY_PREFIX}.z2"));
        for k in &keys {
            assert!(find_key(k).is_some(), "{k} is not allowed");
        }
        // Not a parameter: a seed, a delay (whole samples), a gust field that does not exist.
        for k in [
            "air.seed",
            "actuator.delay",
            "air.gusts[0].speed",
            "air.gusts[x].t",
        ] {
            assert!(find_key(k).is_none(), "{k}");
        }
        // Each writes its value where the scenario keeps it.
        let text = "name = \"a\"\nduration = 2.0\nplant = \"exact\"\n[[runs]]\nlabel = \"l\"\ncontroller = { type = \"lqr\" }\n[air]\nwind_x = 1.0\n[air.turbulence]\nsigma_u = 1.0\nsigma_w = 0.5\n[[air.gusts]]\nt = 1.0\nduration = 1.0\namplitude = 2.0\n[drag]\nbeam = { cd = 1.0, area = 0.1 }\n";
        let mut sc = crate::scenario::parse("a.toml", text).unwrap();
        assert!(sc.actuator.is_empty() && sc.measurement.is_empty());
        let u = Uncertainty::from_keys(&[
            (
                "air.wind_x",
                Distribution::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
            ),
            (
                "air.turbulence.sigma_u",
                Distribution::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
            ),
            (
                "air.gusts[0].amplitude",
                Distribution::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
            ),
            (
                "drag.beam.cd",
                Distribution::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
            ),
            (
                "actuator.tau",
                Distribution::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
            ),
            (
                "actuator.bias[1]",
                Distribution::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
            ),
            (
                "measurement.sigma.z1",
                Distribution::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
            ),
        ])
        .unwrap();
        let v = [1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7];
        u.apply(&mut sc, &v).unwrap();
        let air = sc.air.as_ref().unwrap();
        assert_eq!(air.wind_x, 1.1);
        assert_eq!(air.turbulence.as_ref().unwrap().sigma_u, Some(1.2));
        assert_eq!(air.gusts[0].amplitude, 1.3);
        assert_eq!(sc.drag.unwrap().beam.cd, 1.4);
        assert_eq!((sc.actuator[0].tau, sc.actuator[1].tau), (1.5, 1.5));
        assert_eq!((sc.actuator[0].bias, sc.actuator[1].bias), (0.0, 1.6));
        let z1 = sc
            .layout()
            .state_names()
            .iter()
            .position(|n| n == "z1")
            .unwrap();
        assert_eq!(sc.measurement[z1], 1.7);
        assert_eq!(sc.measurement.iter().filter(|&&s| s != 0.0).count(), 1);
        sc.validate().unwrap();
        // A key whose section is absent, or an index past the list, is named.
        let mut bare = crate::scenario::builtin("fig5").unwrap();
        let e = u.apply(&mut bare, &v).unwrap_err();
        assert!(
            e.contains("`air.wind_x`") && e.contains("[air] section"),
            "{e}"
        );
        let g = Uncertainty::from_keys(&[(
            "air.gusts[3].t",
            Distribution::Uniform {
                low: 1.0,
                high: 2.0,
            },
        )])
        .unwrap();
        let e = g.apply(&mut sc, &[1.5]).unwrap_err();
        assert!(e.contains("below 1"), "{e}");
    }

    #[test]
    fn distributions_are_replaced_in_place_by_their_nominal() {
        let text = "name = \"a\"\n[params]\nm_ball = { dist = \"uniform\", low = 0.09, high = 0.11 }\nm_drones = [10.0, { dist = \"normal\", mean = 9.5, sd = 0.5 }]\n[initial]\nz1 = { dist = \"log-uniform\", low = 2.0, high = 8.0 }\n";
        let (out, u) = nominal_text(text).unwrap();
        assert_eq!(out.len(), text.len());
        assert_eq!(out.lines().count(), text.lines().count());
        let keys: Vec<_> = u.params.iter().map(|p| p.key.as_str()).collect();
        assert_eq!(keys, ["params.m_ball", "params.m_drones[1]", "initial.z1"]);
        let v: toml::Value = toml::from_str(&out).unwrap();
        assert_eq!(v["params"]["m_ball"].as_float(), Some(0.5 * (0.09 + 0.11)));
        assert_eq!(v["params"]["m_drones"][1].as_float(), Some(9.5));
        assert_eq!(v["initial"]["z1"].as_float(), Some(4.0));
        // Not a parameter, an unknown name, a bad field: located at the offending item.
        let e = nominal_text("duration = { dist = \"normal\", mean = 1, sd = 1 }").unwrap_err();
        assert_eq!((e.offset, e.key.as_str()), (11, "duration"));
        assert!(
            e.message.contains("not an uncertain parameter"),
            "{}",
            e.message
        );
        let e = nominal_text("[params]\ncable = { dist = \"gamma\", low = 1 }").unwrap_err();
        assert!(e.message.contains("\"truncated-normal\""), "{}", e.message);
        let text = "[params]\ncable = { dist = \"normal\", mean = 1, sd = -0.1 }";
        let e = nominal_text(text).unwrap_err();
        assert_eq!(&text[e.offset..e.offset + 4], "-0.1");
    }
}
