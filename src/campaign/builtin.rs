//! Built-in campaigns: the study's Fig. 5 on the exact plant under uncertain masses and
//! cable length, and a sweep of that uncertainty's spread.
//!
//! * `fig5-uncertain`: `fig5` (MPC and saturated LQR, designed on the study's model) on the
//!   exact plant, with the ball, beam and both drone masses and the cable length each
//!   uniform within +-10 % of the study's value.
//! * `fig5-spread-P` for `P` in [`SPREADS`]: the same with +-P %; run them in turn for the
//!   sweep (`for p in 5 10 20; do colift montecarlo fig5-spread-$p ..; done`).
//!
//! AIR / ACTUATOR (to add when those branches merge): moderate Dryden turbulence, a steady
//! crosswind and a 50 ms lift lag belong in `fig5_uncertain` below, as `[air]` and
//! `[actuator]` settings of the scenario and, where uncertain, lines of `pairs`.

use super::Campaign;
use crate::scenario::{
    builtin as scenario_builtin, Distribution, PlantKind, ScenarioError, Uncertainty,
};
use crate::Real;

/// Spreads of the `fig5-spread-P` sweep, percent.
pub const SPREADS: [u32; 3] = [5, 10, 20];

/// Names of the built-in campaigns.
pub fn names() -> Vec<String> {
    std::iter::once("fig5-uncertain".to_string())
        .chain(SPREADS.iter().map(|p| format!("fig5-spread-{p}")))
        .collect()
}

/// Fig. 5 on the exact plant with masses and cable length uniform within `+-spread`
/// (a fraction, `0 < spread < 1`).
pub fn fig5_with_spread(spread: Real, seed: u64) -> Result<Campaign, ScenarioError> {
    let mut scenario = scenario_builtin("fig5")?;
    scenario.plant = PlantKind::Exact;
    let p = scenario.params.clone();
    let around = |v: Real| Distribution::Uniform {
        low: v * (1.0 - spread),
        high: v * (1.0 + spread),
    };
    let pairs = [
        ("params.m_ball", around(p.m_ball)),
        ("params.m_beam", around(p.m_beam)),
        ("params.m_drones[0]", around(p.m_drones[0])),
        ("params.m_drones[1]", around(p.m_drones[1])),
        ("params.cable", around(p.cable)),
        // AIR / ACTUATOR: uncertain wind, turbulence and lag keys join here.
    ];
    let uncertainty = Uncertainty::from_keys(&pairs).map_err(|allowed| ScenarioError::Invalid {
        key: "spread".into(),
        value: spread.to_string(),
        allowed,
    })?;
    // The design sees the nominal: the midpoints, the study's values (to round-off).
    uncertainty
        .apply(&mut scenario, &uncertainty.nominal())
        .map_err(|allowed| ScenarioError::Invalid {
            key: "spread".into(),
            value: spread.to_string(),
            allowed,
        })?;
    scenario.name = if (spread - 0.1).abs() < 1e-12 {
        "fig5-uncertain".into()
    } else {
        format!("fig5-spread-{}", (spread * 100.0).round())
    };
    scenario.description = format!(
        "fig5 (MPC vs saturated LQR, designed on the study's model) on the exact plant, masses and cable length uniform within +-{} % of the study's values. Study (deterministic): the MPC keeps the ball and recovers faster.",
        (spread * 100.0).round()
    );
    Ok(Campaign {
        scenario,
        uncertainty,
        seed,
    })
}

/// A built-in campaign by name.
pub fn builtin(name: &str, seed: u64) -> Result<Campaign, ScenarioError> {
    if name == "fig5-uncertain" {
        return fig5_with_spread(0.1, seed);
    }
    if let Some(p) = name
        .strip_prefix("fig5-spread-")
        .and_then(|p| p.parse::<u32>().ok())
    {
        if SPREADS.contains(&p) {
            let mut c = fig5_with_spread(Real::from(p) / 100.0, seed)?;
            c.scenario.name = name.into();
            return Ok(c);
        }
    }
    Err(ScenarioError::Invalid {
        key: "campaign".into(),
        value: format!("{name:?}"),
        allowed: format!(
            "a built-in campaign ({}) or a scenario file",
            names().join(", ")
        ),
    })
}
