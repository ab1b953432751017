//! The `[air]` and `[drag]` sections of a scenario file: the wind the plant flies in and the
//! drag of its bodies (see [`crate::air`]).
//!
//! ```toml
//! [air]
//! rho = 1.225              # air density, kg/m^3 (default 1.225)
//! wind_x = 4.0             # steady wind toward drone 2, m/s (default 0)
//! wind_z = 0.0             # steady vertical wind, m/s (default 0)
//! seed = 7                 # seed of the random stream "air.turbulence" (default 0)
//!
//! [air.turbulence]         # Dryden, MIL-HDBK-1797 low altitude; one of:
//! intensity = "moderate"   #   light | moderate | severe (W20 = 15, 30, 45 kt)
//! # w20 = 10.0             #   the wind speed at 20 ft, m/s
//! # sigma_u = 1.0          #   or the intensities, m/s (then length_u, length_w optional)
//! # sigma_w = 0.5
//! altitude = 3.0           # m, for the scales and intensities (default 10 ft; clamped to 10..1000 ft)
//! # speed = 4.0            # convection speed, m/s (default max(|wind|, 1 m/s))
//! dt = 0.01                # grid step of the exact sampling, s (default 0.01)
//!
//! [[air.gusts]]            # 1-cosine gust (MIL-F-8785C)
//! t = 10.0                 # start, s
//! duration = 1.0           # rise time, s
//! amplitude = 3.0          # m/s
//! direction = 90.0         # degrees from +x toward +z (default 0)
//! # hold = 2.0             # then falls back after this long at the amplitude (default: stays)
//!
//! [drag]                   # per body: cd and area (m^2), default 0
//! drones = { cd = 1.0, area = 0.1 }
//! beam = { cd = 1.2, area = 0.1 }
//! ball = { cd = 0.47, area = 0.003 }
//! ```
//!
//! Air and drag act on the multibody plants (`paper-nonlinear`, `exact`) only; on the linear
//! plants a scenario with either is refused (the linear models have no air). The numeric
//! keys are listed in [`AIR_KEYS`] and [`DRAG_KEYS`] (a campaign may draw them).

use super::{PlantKind, Scenario, ScenarioError};
use crate::air::{
    self, convection_speed, dryden::low_altitude_scales, dryden::low_altitude_sigmas, dryden::FOOT,
    BodyDrag, Dryden, Gust, Intensity, TeamDrag, WindField, WindSpec,
};
use crate::model::Multibody;
use crate::sim::{MultibodyPlant, TensionWatch};
use crate::Real;
use serde::{Deserialize, Serialize};

/// The numeric keys of `[air]` (`gusts[]` stands for every gust's index). `rho`, `wind_x`,
/// `wind_z`, `turbulence.altitude`, `turbulence.dt` and every gust field are plain numbers;
/// the other turbulence keys are optional numbers.
pub const AIR_KEYS: &[&str] = &[
    "air.rho",
    "air.wind_x",
    "air.wind_z",
    "air.turbulence.w20",
    "air.turbulence.sigma_u",
    "air.turbulence.sigma_w",
    "air.turbulence.length_u",
    "air.turbulence.length_w",
    "air.turbulence.altitude",
    "air.turbulence.speed",
    "air.turbulence.dt",
    "air.gusts[].t",
    "air.gusts[].duration",
    "air.gusts[].amplitude",
    "air.gusts[].direction",
    "air.gusts[].hold",
];

/// The numeric keys of `[drag]` (plain numbers).
pub const DRAG_KEYS: &[&str] = &[
    "drag.drones.cd",
    "drag.drones.area",
    "drag.beam.cd",
    "drag.beam.area",
    "drag.ball.cd",
    "drag.ball.area",
];

/// Default grid step of the turbulence, s.
pub const TURBULENCE_DT: Real = 0.01;

fn default_rho() -> Real {
    air::RHO_SEA_LEVEL
}

fn default_altitude() -> Real {
    10.0 * FOOT
}

fn default_dt() -> Real {
    TURBULENCE_DT
}

/// The `[air]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AirSpec {
    /// Air density, kg/m^3.
    #[serde(default = "default_rho")]
    pub rho: Real,
    /// Steady wind along `+x`, m/s.
    #[serde(default)]
    pub wind_x: Real,
    /// Steady wind along `+z`, m/s.
    #[serde(default)]
    pub wind_z: Real,
    /// Seed of the turbulence stream.
    #[serde(default)]
    pub seed: u64,
    /// Sample index of the turbulence stream (a campaign's sample; 0 in a file).
    #[serde(skip)]
    pub sample: u64,
    /// Dryden turbulence.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turbulence: Option<TurbulenceSpec>,
    /// Discrete gusts.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gusts: Vec<Gust>,
}

/// The `[air.turbulence]` table: an intensity, a wind speed at 20 ft, or the sigmas.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurbulenceSpec {
    /// `light`, `moderate` or `severe`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intensity: Option<Intensity>,
    /// Wind speed at 20 ft, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w20: Option<Real>,
    /// Longitudinal intensity, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_u: Option<Real>,
    /// Vertical intensity, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_w: Option<Real>,
    /// Longitudinal scale, m (default: from the altitude).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_u: Option<Real>,
    /// Vertical scale, m (default: from the altitude).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_w: Option<Real>,
    /// Altitude of the low-altitude model, m.
    #[serde(default = "default_altitude")]
    pub altitude: Real,
    /// Convection speed, m/s (default: the steady wind speed, at least 1 m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<Real>,
    /// Grid step of the exact sampling, s.
    #[serde(default = "default_dt")]
    pub dt: Real,
}

/// The `[drag]` section: drag coefficient and area per body (the drones share one).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DragSpec {
    /// Each drone.
    #[serde(default)]
    pub drones: BodyDrag,
    /// The beam (its area spread along its length).
    #[serde(default)]
    pub beam: BodyDrag,
    /// The ball.
    #[serde(default)]
    pub ball: BodyDrag,
}

fn invalid(key: String, value: impl ToString, allowed: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        key,
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

fn finite(key: &str, v: Real, lo: Real, allowed: &str) -> Result<(), ScenarioError> {
    if v.is_finite() && v >= lo {
        Ok(())
    } else {
        Err(invalid(key.into(), v, allowed))
    }
}

impl TurbulenceSpec {
    /// The Dryden model this table describes, with the convection speed for the steady
    /// wind `steady`; errors keyed `air.turbulence.<field>`.
    pub fn model(&self, steady: [Real; 2]) -> Result<Dryden, ScenarioError> {
        let key = |k: &str| format!("air.turbulence.{k}");
        let positive = |k: &str, v: Real| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(key(k), v, "finite and > 0"))
            }
        };
        positive("altitude", self.altitude)?;
        positive("dt", self.dt)?;
        if self.dt > 1.0 {
            return Err(invalid(
                key("dt"),
                self.dt,
                "at most 1 s (the grid must resolve the turbulence; 0.01 s by default)",
            ));
        }
        let speed = match self.speed {
            Some(v) => {
                positive("speed", v)?;
                v
            }
            None => convection_speed(steady),
        };
        let sigmas = [("sigma_u", self.sigma_u), ("sigma_w", self.sigma_w)];
        let (sigma_u, sigma_w) = match (self.intensity, self.w20, self.sigma_u, self.sigma_w) {
            (Some(i), None, None, None) => low_altitude_sigmas(i.w20(), self.altitude),
            (None, Some(w20), None, None) => {
                finite(&key("w20"), w20, 0.0, "finite and >= 0 (m/s)")?;
                low_altitude_sigmas(w20, self.altitude)
            }
            (None, None, Some(su), Some(sw)) => {
                for (k, v) in sigmas {
                    finite(&key(k), v.unwrap_or(0.0), 0.0, "finite and >= 0 (m/s)")?;
                }
                (su, sw)
            }
            _ => {
                let given: Vec<&str> = [
                    ("intensity", self.intensity.is_some()),
                    ("w20", self.w20.is_some()),
                    ("sigma_u", self.sigma_u.is_some()),
                    ("sigma_w", self.sigma_w.is_some()),
                ]
                .iter()
                .filter(|g| g.1)
                .map(|g| g.0)
                .collect();
                let blamed = given
                    .get(1)
                    .or(given.first())
                    .copied()
                    .unwrap_or("intensity");
                return Err(invalid(
                    key(blamed),
                    format!("given: [{}]", given.join(", ")),
                    "exactly one of `intensity` (light, moderate, severe), `w20` (m/s), or both `sigma_u` and `sigma_w`",
                ));
            }
        };
        let (lu, lw) = low_altitude_scales(self.altitude);
        let mut lengths = [lu, lw];
        for (i, (k, v)) in [("length_u", self.length_u), ("length_w", self.length_w)]
            .into_iter()
            .enumerate()
        {
            if let Some(v) = v {
                positive(k, v)?;
                lengths[i] = v;
            }
        }
        let d = Dryden {
            sigma_u,
            sigma_w,
            length_u: lengths[0],
            length_w: lengths[1],
            speed,
        };
        d.validate()
            .map_err(|e| invalid(key("speed"), speed, e.to_string()))?;
        Ok(d)
    }
}

impl AirSpec {
    /// The wind field of this section (checked; errors keyed `air.<field>`).
    pub fn wind_spec(&self) -> Result<WindSpec, ScenarioError> {
        finite(
            "air.rho",
            self.rho,
            Real::MIN_POSITIVE,
            "finite and > 0 (kg/m^3)",
        )?;
        for (k, v) in [("air.wind_x", self.wind_x), ("air.wind_z", self.wind_z)] {
            if !v.is_finite() || v.abs() > 100.0 {
                return Err(invalid(k.into(), v, "finite, |w| <= 100 m/s"));
            }
        }
        let steady = [self.wind_x, self.wind_z];
        let turbulence = self
            .turbulence
            .as_ref()
            .map(|t| t.model(steady))
            .transpose()?;
        for (i, g) in self.gusts.iter().enumerate() {
            g.validate().map_err(|e| match e {
                air::AirError::Value {
                    key,
                    value,
                    allowed,
                } => invalid(format!("air.gusts[{i}].{key}"), value, allowed),
                other => invalid(format!("air.gusts[{i}]"), "", other.to_string()),
            })?;
        }
        Ok(WindSpec {
            steady,
            turbulence,
            dt: self.turbulence.as_ref().map_or(TURBULENCE_DT, |t| t.dt),
            gusts: self.gusts.clone(),
            seed: self.seed,
            sample: self.sample,
        })
    }
}

impl DragSpec {
    /// The team's drag in air of density `rho`; errors keyed `drag.<body>.<field>`.
    pub fn team(&self, rho: Real) -> Result<TeamDrag, ScenarioError> {
        for (body, b) in [
            ("drones", self.drones),
            ("beam", self.beam),
            ("ball", self.ball),
        ] {
            b.validate().map_err(|e| match e {
                air::AirError::Value {
                    key,
                    value,
                    allowed,
                } => invalid(format!("drag.{body}.{key}"), value, allowed),
                other => invalid(format!("drag.{body}"), "", other.to_string()),
            })?;
        }
        Ok(TeamDrag {
            rho,
            drone: self.drones,
            beam: self.beam,
            ball: self.ball,
        })
    }
}

impl Scenario {
    /// Checks `[air]` and `[drag]`: every value in range, and neither on a linear plant.
    pub fn validate_air(&self) -> Result<(), ScenarioError> {
        if let Some(a) = &self.air {
            a.wind_spec()?;
        }
        let rho = self.air.as_ref().map_or(air::RHO_SEA_LEVEL, |a| a.rho);
        if let Some(d) = &self.drag {
            d.team(rho)?;
        }
        if matches!(self.plant, PlantKind::Discrete | PlantKind::PaperLinear) {
            let key = if self.air.is_some() { "air" } else { "drag" };
            if self.air.is_some() || self.drag.is_some() {
                return Err(ScenarioError::Conflict {
                    key: key.into(),
                    value: format!("a [{key}] section"),
                    other: "plant".into(),
                    other_value: format!("{:?}", self.plant.name()),
                    allowed: "air and drag act on the multibody plants only (`paper-nonlinear`, `exact`); the linear plants are the study's model without air".into(),
                });
            }
        }
        Ok(())
    }

    /// The wind field of the scenario (`None` without `[air]`).
    pub fn wind_field(&self) -> Result<Option<WindField>, ScenarioError> {
        match &self.air {
            None => Ok(None),
            Some(a) => {
                let spec = a.wind_spec()?;
                WindField::new(&spec)
                    .map(Some)
                    .map_err(|e| invalid("air".into(), "", e.to_string()))
            }
        }
    }

    /// The multibody model with the scenario's drag.
    pub fn with_drag(&self, model: Multibody) -> Result<Multibody, ScenarioError> {
        let rho = self.air.as_ref().map_or(air::RHO_SEA_LEVEL, |a| a.rho);
        Ok(match &self.drag {
            Some(d) => model.with_drag(d.team(rho)?),
            None => model,
        })
    }

    /// The multibody plant of `model` with the scenario's drag and wind.
    pub fn air_plant(
        &self,
        label: &str,
        model: Multibody,
        ts: Real,
    ) -> Result<MultibodyPlant, ScenarioError> {
        let model = self.with_drag(model)?;
        let plant = MultibodyPlant::new(label, model, ts, crate::sim::MULTIBODY_TOLERANCES);
        Ok(match self.wind_field()? {
            Some(w) => plant.with_wind(w),
            None => plant,
        })
    }

    /// The cable-tension observer of the scenario's plant (`None` on the linear plants).
    pub fn tension_watch(&self) -> Result<Option<TensionWatch>, ScenarioError> {
        let variant = match self.plant {
            PlantKind::Discrete | PlantKind::PaperLinear => return Ok(None),
            PlantKind::PaperNonlinear => crate::model::Variant::Paper,
            PlantKind::Exact => crate::model::Variant::Exact,
        };
        let model = self.with_drag(Multibody::new(&self.params, variant, self.ball)?)?;
        let model = self.with_position_loop(model)?;
        Ok(Some(TensionWatch::new(model, self.wind_field()?)))
    }
}
