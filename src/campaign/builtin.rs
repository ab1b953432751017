//! Built-in campaigns: the study's Fig. 5 on the exact plant under uncertain masses and
//! cable length, in a turbulent crosswind, with lagging lifts, and sweeps of the
//! uncertainty's spread and of the turbulence's intensity.
//!
//! Every built-in is `fig5` (MPC and saturated LQR, designed on the study's model, which
//! knows nothing of the air or the lag) on the exact plant with:
//!
//! * the ball, beam and both drone masses and the cable length each uniform within +-10 %
//!   of the study's value (`params.*` draws, stream `params`);
//! * a steady crosswind of [`CROSSWIND`] m/s toward drone 2 with Dryden turbulence
//!   (MIL-HDBK-1797 low altitude at [`ALTITUDE`] m, moderate: `W20` = 30 kt, drawn per
//!   sample from the stream `air.turbulence`), and the drag of `examples/crosswind.toml`
//!   on every body (drones `Cd A` = 0.15 m^2, beam 0.096 m^2, ball 0.0014 m^2), without
//!   which the air would not touch the team;
//! * a first-order lift lag of [`LAG`] s on each drone (`[actuator] tau`).
//!
//! The built-ins:
//!
//! * `fig5-uncertain`: the above.
//! * `fig5-spread-P` for `P` in [`SPREADS`]: the same with +-P %; run them in turn for the
//!   sweep (`for p in 5 10 20; do colift montecarlo fig5-spread-$p ..; done`).
//! * `fig5-turbulence-I` for `I` in `light`, `moderate`, `severe` (`W20` = 15, 30, 45 kt):
//!   the same with that intensity (`fig5-turbulence-moderate` is `fig5-uncertain` under
//!   another name).
//! * `fig5-uncertain-sensors` (the cost of partial measurement): `fig5-uncertain` with each
//!   drone's altitude, climb rate and cable angle, a load cell on drone 1 and a ball camera
//!   on drone 2 ([`partial_measurement`]), the MPC and the saturated LQR each reading the
//!   true state, the time-varying Kalman filter and the EKF (six runs, paired on the same
//!   drawn plants and the same readings). `fig5-hover-sensors`: the same from a hover at the
//!   reference (altitudes 2 m, ball at the centre), from which the full-state controllers
//!   keep the ball until fig5's events (fig5's start is infeasible under the uncertainty:
//!   every sample loses it at once), so the cost shows in the time of the first fall and the
//!   time off the beam. `hover-uncertain-sensors` ([`hover_uncertain_sensors`]): a start
//!   the full-state controllers survive (the ball 0.25 m off, a hover, a knock and a
//!   reference step, no fig5 events), each controller also reading the consensus filter,
//!   so P(fall) separates them. Sensor streams `sensor-noise-<name>`,
//!   `sensor-dropout-<name>` at `(seed, sample)`.

use super::Campaign;
use crate::air::{BodyDrag, Intensity};
use crate::scenario::{
    builtin as scenario_builtin, AirSpec, Distribution, DragSpec, PlantKind, ScenarioError,
    TurbulenceSpec, Uncertainty,
};
use crate::sim::DroneActuator;
use crate::Real;

/// Steady crosswind of the built-ins, m/s along `+x` (toward drone 2).
pub const CROSSWIND: Real = 5.0;

/// Altitude of the turbulence model, m (clamped by the model to 10 ft and up).
pub const ALTITUDE: Real = 3.0;

/// Lift time constant of every drone, s.
pub const LAG: Real = 0.05;

/// Intensities of the `fig5-turbulence-I` sweep, with their names.
pub const INTENSITIES: [(&str, Intensity); 3] = [
    ("light", Intensity::Light),
    ("moderate", Intensity::Moderate),
    ("severe", Intensity::Severe),
];

/// Spreads of the `fig5-spread-P` sweep, percent.
pub const SPREADS: [u32; 3] = [5, 10, 20];

/// Names of the built-in campaigns.
pub fn names() -> Vec<String> {
    std::iter::once("fig5-uncertain".to_string())
        .chain(SPREADS.iter().map(|p| format!("fig5-spread-{p}")))
        .chain(
            INTENSITIES
                .iter()
                .map(|(n, _)| format!("fig5-turbulence-{n}")),
        )
        .chain(PARTIAL_MEASUREMENT.iter().map(|n| n.to_string()))
        .chain(std::iter::once(HOVER_SENSORS.to_string()))
        .collect()
}

/// Names of the campaigns of the cost of partial measurement.
pub const PARTIAL_MEASUREMENT: [&str; 2] = ["fig5-uncertain-sensors", "fig5-hover-sensors"];

/// The estimators every controller is run with in the partial-measurement campaigns:
/// `(run label suffix, estimator kind)`.
pub const PARTIAL_ESTIMATORS: [(&str, &str); 3] = [
    ("true-state", "none"),
    ("kalman-tv", "kalman-tv"),
    ("ekf", "ekf"),
];

/// Name of the campaign of the cost of partial measurement that starts feasible.
pub const HOVER_SENSORS: &str = "hover-uncertain-sensors";

/// The estimators of [`HOVER_SENSORS`]: those of [`PARTIAL_ESTIMATORS`] and the consensus
/// filter (one node per drone, [`HOVER_ROUNDS`] rounds).
pub const HOVER_ESTIMATORS: [(&str, &str); 4] = [
    ("true-state", "none"),
    ("kalman-tv", "kalman-tv"),
    ("ekf", "ekf"),
    ("consensus", "consensus"),
];

/// Consensus rounds per sample of [`HOVER_SENSORS`]: none, each drone its own filter (with
/// two drones one round already averages exactly, Metropolis weights 1/2, so any
/// `rounds >= 1` is the centralized `kalman-tv` to round-off: README).
pub const HOVER_ROUNDS: u64 = 0;

/// Start of [`HOVER_SENSORS`]: the ball this far off the centre, m.
pub const HOVER_BALL: Real = 0.25;

/// `hover-uncertain-sensors`: the uncertain plant, crosswind, turbulence, lag and sensors
/// of [`partial_measurement`], 30 s from a hover at the reference (altitudes 2 m) with the
/// ball at [`HOVER_BALL`], drone 1 knocked 0.2 m down at 10 s (`z1` set to 1.8 m) and both
/// references stepped to 2.5 m at 20 s, without fig5's events (which knock the ball off
/// even with the true state); the MPC and the saturated LQR each reading the true state,
/// the time-varying Kalman filter, the EKF and the consensus filter ([`HOVER_ESTIMATORS`]),
/// whose process noise covers the air's drag on the beam and the ball
/// (`[estimator] force_sd` = [`wind_force_sd`]).
pub fn hover_uncertain_sensors(seed: u64) -> Result<Campaign, ScenarioError> {
    use crate::sim::{Event, EventAction};
    let mut c = with_sensors(true, seed, &HOVER_ESTIMATORS)?;
    let sc = &mut c.scenario;
    let layout = sc.layout();
    let (x, z1, z2) = (
        layout.position(crate::model::Quantity::BallPosition),
        layout.position(crate::model::Quantity::Altitude(0)),
        layout.position(crate::model::Quantity::Altitude(1)),
    );
    sc.x0[x] = HOVER_BALL;
    sc.duration = 30.0;
    let set = |t, index, value| Event {
        t,
        action: EventAction::SetState { index, value },
    };
    let reference = |t, index, value| Event {
        t,
        action: EventAction::SetReference { index, value },
    };
    sc.events = vec![
        set(10.0, z1, 1.8),
        reference(20.0, z1, 2.5),
        reference(20.0, z2, 2.5),
    ];
    // The filters' process noise covers the air's drag (README: without it every filter
    // trusts its windless model, its NEES per state is 500-900 and the ball is lost).
    let force_sd = wind_force_sd(sc)?.map(|f| f.to_vec());
    if let Some(e) = &mut sc.estimator {
        e.rounds = Some(HOVER_ROUNDS);
        e.force_sd = force_sd;
    }
    sc.name = HOVER_SENSORS.into();
    sc.description = format!(
        "The cost of partial measurement from a feasible start: the exact plant, masses and cable length uniform within +-10 %, a {CROSSWIND} m/s crosswind with moderate Dryden turbulence, lifts lagging by {} ms; 30 s from a hover at 2 m with the ball at {HOVER_BALL} m, z1 knocked to 1.8 m at 10 s, both references to 2.5 m at 20 s. MPC and saturated LQR each read the true state, a time-varying Kalman filter, an EKF and a consensus filter with no messages (each drone its own filter), fed by each drone's altitude, climb rate and cable angle, a load cell on drone 1 and a ball camera on drone 2 (1 sample late, 5 % lost).",
        LAG * 1000.0
    );
    Ok(c)
}

/// `fig5-uncertain` (`hover`: from a hover at the reference) with partial measurement: at
/// the control rate (5 Hz) each drone's altitude (0.02 m), climb rate (0.05 m/s) and cable
/// angle (0.005 rad), drone 1 a load cell (0.5 N), drone 2 a ball camera (0.01 m, one
/// sample late, 5 % of its pictures lost); `[estimator]` with lift noise 1 N, state noise
/// 1e-4 and initial sd 0.1; every run of fig5 once per [`PARTIAL_ESTIMATORS`] entry
/// (`mpc-true-state`, `mpc-kalman-tv`, `mpc-ekf`, `lqr-sat-..`).
pub fn partial_measurement(hover: bool, seed: u64) -> Result<Campaign, ScenarioError> {
    with_sensors(hover, seed, &PARTIAL_ESTIMATORS)
}

/// [`partial_measurement`] with the runs of `estimators` (`(label suffix, kind)`).
fn with_sensors(
    hover: bool,
    seed: u64,
    estimators: &[(&str, &str)],
) -> Result<Campaign, ScenarioError> {
    use crate::scenario::{EstimatorFile, SensorFile};
    let mut c = fig5_with_spread(0.1, seed)?;
    let sc = &mut c.scenario;
    let sensor = |kind: &str, drone: Option<u64>, sigma: Real| SensorFile {
        kind: kind.into(),
        drone,
        sigma,
        rate: None,
        latency: 0,
        dropout: 0.0,
    };
    for d in 1..=sc.params.n_drones() as u64 {
        sc.sensors.push(sensor("altitude", Some(d), 0.02));
        sc.sensors.push(sensor("climb_rate", Some(d), 0.05));
        sc.sensors.push(sensor("cable_angle", Some(d), 0.005));
    }
    sc.sensors.push(sensor("tension", Some(1), 0.5));
    sc.sensors.push(SensorFile {
        latency: 1,
        dropout: 0.05,
        ..sensor("ball_camera", Some(2), 0.01)
    });
    let mut runs = vec![];
    let mut per_run = vec![];
    for run in &sc.runs {
        for &(suffix, kind) in estimators {
            let mut r = run.clone();
            r.label = format!("{}-{suffix}", run.label);
            per_run.push((r.label.clone(), kind.to_string()));
            runs.push(r);
        }
    }
    sc.runs = runs;
    sc.estimator = Some(EstimatorFile {
        kind: "none".into(),
        lift_sd: Some(1.0),
        state_sd: Some(1e-4),
        initial_sd: Some(0.1),
        force_sd: None,
        disturbance_sd: None,
        disturbance_initial_sd: None,
        rounds: None,
        edges: None,
        camera_drone: None,
        per_run,
        // The filters are built on the nominal parameters (the draws change the plant's).
        model: Some(sc.params.clone()),
    });
    let base = sc.description.clone();
    if hover {
        let layout = sc.layout();
        for i in 0..layout.n_drones {
            let z = layout.position(crate::model::Quantity::Altitude(i));
            sc.x0[z] = sc.x_ref[z];
        }
    }
    sc.name = PARTIAL_MEASUREMENT[usize::from(hover)].into();
    sc.description = format!(
        "The cost of partial measurement: {base} Each controller reads the true state, a time-varying Kalman filter (design model) and an EKF (exact model, load cell used), fed by each drone's altitude, climb rate and cable angle, a load cell on drone 1 and a ball camera on drone 2 (1 sample late, 5 % lost){}.",
        if hover { "; from a hover at the reference (altitudes 2 m, ball at the centre)" } else { "" }
    );
    Ok(c)
}

/// The air's drag as the filters' process noise: `[load_force_x, ball_force_x]`, N, the RMS
/// horizontal drag on the beam and on the ball at rest in the scenario's air (`None`
/// without `[air]` or `[drag]`). With the wind `(w_x + u, w_z)`, `u ~ N(0, s_u^2)` and
/// `w_z ~ N(0, s_w^2)` independent (the Dryden model's intensities; 0 without turbulence),
/// the drag `F_x = -k |v - w| (v_x - w_x)`, `k = 1/2 rho Cd A`, at rest has
///
/// ```text
/// E[F_x^2] = k^2 (E[w_x^4] + s_w^2 E[w_x^2]),
/// E[w_x^4] = w^4 + 6 w^2 s_u^2 + 3 s_u^4,   E[w_x^2] = w^2 + s_u^2
/// ```
///
/// exactly (`(|w| w_x)^2 = (w_x^2 + w_z^2) w_x^2`). In `hover-uncertain-sensors` (5 m/s,
/// moderate turbulence: `s_u` = 3.03, `s_w` = 1.54 m/s) that is 2.84 N on the beam and
/// 0.042 N on the ball, against a steady drag of 1.47 N and 0.022 N.
pub fn wind_force_sd(sc: &crate::scenario::Scenario) -> Result<Option<[Real; 2]>, ScenarioError> {
    let (Some(air), Some(drag)) = (&sc.air, &sc.drag) else {
        return Ok(None);
    };
    let (su, sw) = match &air.turbulence {
        Some(t) => {
            let d = t.model([air.wind_x, air.wind_z])?;
            (d.sigma_u, d.sigma_w)
        }
        None => (0.0, 0.0),
    };
    let w = air.wind_x;
    let w2 = w * w + su * su;
    let w4 = w.powi(4) + 6.0 * w * w * su * su + 3.0 * su.powi(4);
    let f = |b: &BodyDrag| 0.5 * air.rho * b.drag_area() * (w4 + sw * sw * w2).sqrt();
    Ok(Some([f(&drag.beam), f(&drag.ball)]))
}

/// Fig. 5 on the exact plant with masses and cable length uniform within `+-spread`
/// (a fraction, `0 < spread < 1`), in moderate turbulence (see the module documentation).
pub fn fig5_with_spread(spread: Real, seed: u64) -> Result<Campaign, ScenarioError> {
    fig5_campaign(spread, Intensity::Moderate, seed)
}

/// Fig. 5 on the exact plant with masses and cable length uniform within `+-spread`, in a
/// crosswind with turbulence of `intensity`, with lagging lifts (the module documentation).
pub fn fig5_campaign(
    spread: Real,
    intensity: Intensity,
    seed: u64,
) -> Result<Campaign, ScenarioError> {
    let mut scenario = scenario_builtin("fig5")?;
    scenario.plant = PlantKind::Exact;
    scenario.air = Some(AirSpec {
        rho: crate::air::RHO_SEA_LEVEL,
        wind_x: CROSSWIND,
        wind_z: 0.0,
        seed: 0,
        sample: 0,
        turbulence: Some(TurbulenceSpec {
            intensity: Some(intensity),
            w20: None,
            sigma_u: None,
            sigma_w: None,
            length_u: None,
            length_w: None,
            altitude: ALTITUDE,
            speed: None,
            dt: crate::scenario::TURBULENCE_DT,
        }),
        gusts: vec![],
    });
    scenario.drag = Some(DragSpec {
        drones: BodyDrag {
            cd: 1.0,
            area: 0.15,
        },
        beam: BodyDrag {
            cd: 1.2,
            area: 0.08,
        },
        ball: BodyDrag {
            cd: 0.47,
            area: 0.003,
        },
    });
    scenario.actuator = vec![
        DroneActuator {
            tau: LAG,
            ..DroneActuator::default()
        };
        scenario.params.n_drones()
    ];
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
    let name = INTENSITIES
        .iter()
        .find(|(_, i)| *i == intensity)
        .map_or("moderate", |(n, _)| n);
    scenario.description = format!(
        "fig5 (MPC vs saturated LQR, designed on the study's model) on the exact plant, masses and cable length uniform within +-{} % of the study's values, in a {CROSSWIND} m/s crosswind with {name} Dryden turbulence, lifts lagging by {} ms. Study (deterministic, still air, perfect drones): the MPC keeps the ball and recovers faster.",
        (spread * 100.0).round(),
        LAG * 1000.0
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
    if name == HOVER_SENSORS {
        return hover_uncertain_sensors(seed);
    }
    if let Some(i) = PARTIAL_MEASUREMENT.iter().position(|n| *n == name) {
        return partial_measurement(i == 1, seed);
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
    if let Some((n, i)) = name
        .strip_prefix("fig5-turbulence-")
        .and_then(|n| INTENSITIES.iter().find(|(m, _)| *m == n))
    {
        let mut c = fig5_campaign(0.1, *i, seed)?;
        c.scenario.name = format!("fig5-turbulence-{n}");
        return Ok(c);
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
