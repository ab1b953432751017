//! The extended Kalman filter on the exact plant, and offset-free MPC on the
//! disturbance-augmented model (issue 13, items 3 and 4).
//!
//! Randomness: the streams `ekf-measurement` of `colift::random::Stream`.

use colift::air::{BodyDrag, TeamDrag, WindField, WindSpec};
use colift::control::{dlqr, InputBounds, Mpc, MpcSettings, OffsetFreeMpc};
use colift::estimate::{
    DisturbanceModel, EstimateError, ExtendedKalman, Filter, LoadCell, Measured,
    OffsetFreeEstimator, Sensor, SensorSet, LOAD_FORCE,
};
use colift::lti::c2d;
use colift::model::{Ball, Multibody, Params, StateLayout, Variant, Workspace};
use colift::random::Stream;
use colift::sim::{
    Actuator, BallBound, DroneActuator, MultibodyPlant, Plant, Setup, Simulator,
    MULTIBODY_TOLERANCES,
};
use nalgebra::DMatrix;

const TS: f64 = 0.2;

fn exact() -> Multibody {
    Multibody::new(&Params::study(), Variant::Exact, Ball::Sliding).unwrap()
}

fn sensors() -> SensorSet {
    let m = |sensor, sigma| Measured { sensor, sigma };
    SensorSet::new(
        2,
        vec![
            m(Sensor::Altitude { drone: 1 }, 0.01),
            m(Sensor::Altitude { drone: 2 }, 0.01),
            m(Sensor::CableAngle { drone: 1 }, 0.005),
            m(Sensor::BallCamera, 0.01),
        ],
    )
    .unwrap()
}

fn cells() -> Vec<LoadCell> {
    vec![
        LoadCell {
            drone: 1,
            sigma: 0.5,
        },
        LoadCell {
            drone: 2,
            sigma: 0.5,
        },
    ]
}

fn diag(v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(v))
}

/// Process noise per sample: rates 1e-4, positions 1e-6 (the model is exact: small).
fn q_w() -> DMatrix<f64> {
    let mut v = vec![1e-4; 5];
    v.extend([1e-6; 5]);
    diag(&v)
}

/// The load cells' Jacobian (automatic differentiation) against central differences of the
/// tension along the mechanism (an independent second method).
#[test]
fn load_cell_jacobian_matches_central_differences() {
    let model = exact();
    let mut x = vec![0.0; 10];
    x[5] = 0.3;
    x[6] = 0.2;
    x[7] = -0.1;
    x[0] = 0.1;
    x[1] = -0.2;
    let x = model.hanging_start(&x).unwrap();
    let mut x = x;
    x[0] = 0.05;
    x[1] = 0.1;
    x[2] = -0.05;
    model.project(&mut x).unwrap();
    let mut ekf = ExtendedKalman::new(
        model.clone(),
        TS,
        &sensors(),
        &cells(),
        &q_w(),
        &x,
        &DMatrix::identity(10, 10),
    )
    .unwrap();
    let u = [1.5, -0.7];
    ekf.set_input(&u);
    let h = ekf.measurement_jacobian().unwrap();
    let mut ws: Workspace<f64> = model.workspace();
    let tension = |x: &[f64], ws: &mut Workspace<f64>| {
        let mut t = [0.0; 2];
        model.cable_tensions_in(x, &u, ws, &mut t).unwrap();
        t
    };
    let mut worst: f64 = 0.0;
    for j in 0..10 {
        let eps = 1e-6;
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[j] += eps;
        xm[j] -= eps;
        let (tp, tm) = (tension(&xp, &mut ws), tension(&xm, &mut ws));
        for i in 0..2 {
            let fd = (tp[i] - tm[i]) / (2.0 * eps);
            worst = worst.max((h[(4 + i, j)] - fd).abs() / (1.0 + fd.abs()));
        }
    }
    assert!(worst < 1e-6, "worst relative difference {worst:e}");
    // The linear rows read one state each.
    assert_eq!(h[(0, 6)], 1.0);
    assert_eq!(h[(3, 5)], 1.0);
}

/// From a wrong initial estimate (the team at rest, the truth 0.3 m of ball, 0.2 m and
/// -0.1 m of altitude away, moving) on the exact plant, under an LQR on the true state,
/// the EKF on altitudes, one cable angle, the camera and two load cells converges: from
/// 4 s to 20 s every position error is below 3 cm (or rad/100) and every rate error below
/// 6 cm/s, a tenth of the initial error of 0.3 m (measured: 1.9e-2 and 3.5e-2, with
/// sensor noise of 1 cm, 5 mrad and 0.5 N).
#[test]
fn ekf_converges_from_a_wrong_initial_estimate_on_the_exact_plant() {
    let model = exact();
    let lin = model.linearize().unwrap();
    let d = c2d(&lin.full, TS).unwrap();
    let mut q = vec![1.0; 10];
    q[5] = 10.0;
    let lqr = dlqr(&d, &diag(&q), &diag(&[0.004, 0.004])).unwrap();
    let mut plant = MultibodyPlant::new("exact", model.clone(), TS, MULTIBODY_TOLERANCES);
    let mut x = vec![0.0; 10];
    x[5] = 0.3;
    x[6] = 0.2;
    x[7] = -0.1;
    plant.prepare(&mut x, true).unwrap();
    let mut p0 = vec![0.25; 5];
    p0.extend([0.25; 5]);
    let mut ekf = ExtendedKalman::new(
        model.clone(),
        TS,
        &sensors(),
        &cells(),
        &q_w(),
        &[0.0; 10],
        &diag(&p0),
    )
    .unwrap();
    let s = sensors();
    let sig: Vec<f64> = s
        .sensors()
        .iter()
        .map(|m| m.sigma)
        .chain(cells().iter().map(|c| c.sigma))
        .collect();
    let mut noise = Stream::new(20261213, 0, "ekf-measurement");
    let mut ws = model.workspace();
    let mut u = vec![0.0; 2];
    let initial = (0..10)
        .map(|i| (x[i] - ekf.state()[i]).abs())
        .fold(0.0, f64::max);
    assert!(initial >= 0.3 - 1e-9);
    let (mut worst_pos, mut worst_rate): (f64, f64) = (0.0, 0.0);
    let mut nis = 0.0;
    let mut nis_n = 0usize;
    for k in 0..100 {
        // Measure the truth (load cells with the lift held over the last hold).
        let mut t = [0.0; 2];
        model.cable_tensions_in(&x, &u, &mut ws, &mut t).unwrap();
        let truth = [x[6], x[7], x[8], x[5], t[0], t[1]];
        let y: Vec<f64> = truth
            .iter()
            .zip(&sig)
            .map(|(v, s)| v + s * noise.normal())
            .collect();
        let info = ekf.measurement_update(&y, &[true; 6]);
        assert_eq!(info.rows_used, 6);
        if k >= 20 {
            nis += info.nis;
            nis_n += 1;
            let e: Vec<f64> = (0..10).map(|i| (x[i] - ekf.state()[i]).abs()).collect();
            worst_rate = worst_rate.max(e[..5].iter().cloned().fold(0.0, f64::max));
            worst_pos = worst_pos.max(e[5..].iter().cloned().fold(0.0, f64::max));
        }
        // Control on the truth; both advance over the hold.
        for (i, ui) in u.iter_mut().enumerate() {
            *ui = -(0..10).map(|j| lqr.k[(i, j)] * x[j]).sum::<f64>();
        }
        plant.advance(&mut x, &u, &mut |_, _| {}).unwrap();
        ekf.time_update(&u).unwrap();
    }
    println!(
        "EKF: initial error {initial:.3}; from 4 s to 20 s worst position error {worst_pos:.2e}, \
         worst rate error {worst_rate:.2e}; mean NIS {:.2} (6 rows)",
        nis / nis_n as f64
    );
    assert!(worst_pos < 3e-2, "position error {worst_pos:e}");
    assert!(worst_rate < 6e-2, "rate error {worst_rate:e}");
    // The covariance stays on the mechanism: no variance along the broken constraint.
    let (c, _) = model.constraint_residual(ekf.state());
    assert!(c < 1e-9, "estimate off the mechanism by {c:e}");
}

/// The camera and two load cells are not enough: the team's common altitude (an
/// integrator) enters neither, so the set is refused as undetectable.
#[test]
fn an_undetectable_ekf_sensor_set_is_refused() {
    let s = SensorSet::new(
        2,
        vec![Measured {
            sensor: Sensor::BallCamera,
            sigma: 0.01,
        }],
    )
    .unwrap();
    let err = ExtendedKalman::new(
        exact(),
        TS,
        &s,
        &cells(),
        &q_w(),
        &[0.0; 10],
        &DMatrix::identity(10, 10),
    )
    .unwrap_err();
    assert!(matches!(err, EstimateError::Undetectable { .. }), "{err}");
}

fn drag() -> TeamDrag {
    TeamDrag {
        rho: 1.225,
        drone: BodyDrag { cd: 1.0, area: 0.3 },
        beam: BodyDrag { cd: 1.2, area: 0.5 },
        ball: BodyDrag {
            cd: 0.47,
            area: 0.005,
        },
    }
}

struct Loop {
    final_state: Vec<f64>,
    /// Largest `|ball position|` over the run, m.
    peak: f64,
    last: Vec<Vec<f64>>,
}

fn closed_loop(controller: &mut dyn colift::control::Controller, duration: f64) -> Loop {
    let model = exact().with_drag(drag());
    let wind = WindField::new(&WindSpec {
        steady: [5.0, 0.0],
        turbulence: None,
        dt: 0.01,
        gusts: vec![],
        seed: 0,
        sample: 0,
    })
    .unwrap();
    let mut plant = MultibodyPlant::new("exact", model, TS, MULTIBODY_TOLERANCES).with_wind(wind);
    let bias = [2.0, -1.5];
    let drones: Vec<DroneActuator> = bias
        .iter()
        .map(|&b| DroneActuator {
            bias: b,
            ..DroneActuator::default()
        })
        .collect();
    let actuator = Actuator::new(&drones, TS, 0, 0).unwrap();
    let x0 = [0.0; 10];
    let mut x_ref = [0.0; 10];
    x_ref[6] = 0.5;
    x_ref[7] = 0.5;
    let setup = Setup {
        ts: TS,
        duration,
        x0: &x0,
        x_ref: &x_ref,
        events: &[],
        ball: BallBound {
            index: 5,
            half_length: 1.0,
        },
    };
    let mut sim = Simulator::new(&mut plant, controller, setup)
        .unwrap()
        .with_actuator(actuator)
        .unwrap();
    let run = sim.run();
    assert!(run.stopped.is_none(), "{:?}", run.stopped);
    assert!(run.crossings.is_empty());
    let n = run.samples.len();
    Loop {
        final_state: run.final_state.clone(),
        peak: run.peak_ball.value.abs(),
        last: run.samples[n - 10..].iter().map(|s| s.x.clone()).collect(),
    }
}

/// Offsets of the controlled outputs at the end: the ball's position and the mean altitude
/// against its reference 0.5 m.
fn offsets(x: &[f64]) -> (f64, f64) {
    (x[5].abs(), (0.5 * (x[6] + x[7]) - 0.5).abs())
}

fn design() -> (Multibody, DisturbanceModel, Mpc) {
    let model = exact();
    let dm = DisturbanceModel::load_and_bias(&model, TS).unwrap();
    let layout = StateLayout::new(2);
    let mpc = MpcSettings::study(layout, 1.0)
        .builder(dm.plant(), &InputBounds::study(2))
        .build("mpc")
        .unwrap();
    (model, dm, mpc)
}

/// The disturbances' random walk per sample, `[load_force_x, ball_force_x, bias1, bias2]`:
/// standard deviations 10 N, 0.03 N, 1 N, 1 N, the size of each disturbance (a 5 m/s wind
/// is 9 N on the beam and 0.036 N on the ball), so a step is learned in a few samples. A
/// slower filter (1e-2 on all four) lets the ball leave the beam in the transient.
fn q_d() -> DMatrix<f64> {
    diag(&[100.0, 1e-3, 1.0, 1.0])
}

fn offset_free(dm: &DisturbanceModel, mpc: Mpc) -> OffsetFreeMpc {
    offset_free_in(dm, mpc, InputBounds::study(2))
}

fn offset_free_in(dm: &DisturbanceModel, mpc: Mpc, bounds: InputBounds) -> OffsetFreeMpc {
    // Measured: the camera, both altitudes and cable angle 1 (4 rows for 4 disturbances).
    let mut c = DMatrix::zeros(4, 10);
    c[(0, 5)] = 1.0;
    c[(1, 6)] = 1.0;
    c[(2, 7)] = 1.0;
    c[(3, 8)] = 1.0;
    let rows: Vec<String> = ["ball_camera", "altitude1", "altitude2", "cable_angle1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let est = OffsetFreeEstimator::new(
        dm,
        &c,
        &diag(&[1e-4, 1e-4, 1e-4, 2.5e-5]),
        &rows,
        &q_w(),
        &q_d(),
    )
    .unwrap();
    let mut h = DMatrix::zeros(2, 10);
    h[(0, 5)] = 1.0;
    h[(1, 6)] = 0.5;
    h[(1, 7)] = 0.5;
    OffsetFreeMpc::new("offset-free mpc", mpc, bounds, dm, est, c, h).unwrap()
}

/// Under a steady 5 m/s crosswind on the exact plant with drag and lift biases of 2 N and
/// -1.5 N, the plain MPC (full state) settles with a tracking offset, and the offset-free
/// MPC (the camera, two altitudes and one cable angle only) drives the ball's position and the mean
/// altitude's error below 1e-6 m.
#[test]
fn offset_free_mpc_removes_the_offset_of_wind_and_lift_bias() {
    let (_, dm, mpc) = design();
    let mut plain = mpc.clone();
    let p = closed_loop(&mut plain, 120.0);
    let (pb, pz) = offsets(&p.final_state);
    let mut of = offset_free(&dm, mpc);
    let o = closed_loop(&mut of, 120.0);
    let (ob, oz) = offsets(&o.final_state);
    let d = of.estimator().disturbance().to_vec();
    println!(
        "plain MPC: ball {pb:.3e} m, mean altitude {pz:.3e} m, peak ball {:.3} m; offset-free: \
         ball {ob:.3e} m, mean altitude {oz:.3e} m, peak ball {:.3} m; d_hat = {d:?} ({})",
        p.peak,
        o.peak,
        dm.names().join(", ")
    );
    // The plain MPC has settled (not still moving) with an offset.
    let drift = p
        .last
        .windows(2)
        .map(|w| (w[1][6] - w[0][6]).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-6, "plain MPC still moving: {drift:e}");
    assert!(pz > 1e-3 || pb > 1e-3, "plain MPC offsets {pb:e}, {pz:e}");
    assert!(ob < 1e-6 && oz < 1e-6, "offset-free offsets {ob:e}, {oz:e}");
    // Its transient keeps the ball nearer the centre than the plain MPC's.
    assert!(
        o.peak < p.peak,
        "peaks {} (offset-free), {} (plain)",
        o.peak,
        p.peak
    );
    // The biases (d = [load_force_x, ball_force_x, bias1, bias2]) are estimated as what the
    // drones add (their sign and size).
    assert!(
        (d[2] - 2.0).abs() < 0.5 && (d[3] + 1.5).abs() < 0.5,
        "{d:?}"
    );
    assert_eq!(dm.names()[0], LOAD_FORCE);
}

/// The input `u = u_s + du` is clipped to the lift bounds given to the controller (the
/// MPC's own bounds bound `du`), and the filter predicts with the clipped input.
#[test]
fn offset_free_mpc_input_stays_in_its_bounds() {
    use colift::control::Controller;
    let (_, dm, mpc) = design();
    let narrow = InputBounds {
        lower: vec![-3.0, -3.0],
        upper: vec![2.0, 2.0],
    };
    let mut wide = offset_free(&dm, mpc.clone());
    let mut of = offset_free_in(&dm, mpc, narrow);
    let (x, mut x_ref) = ([0.0; 10], [0.0; 10]);
    x_ref[6] = 0.5;
    x_ref[7] = 0.5;
    let (mut uw, mut u) = ([0.0; 2], [0.0; 2]);
    wide.step(&x, &x_ref, &mut uw);
    of.step(&x, &x_ref, &mut u);
    // Unclipped, the first step climbs with more than 2 N on each drone (6.04 N).
    assert!(uw.iter().all(|&v| v > 2.0), "{uw:?}");
    assert_eq!(u, [2.0, 2.0]);
    // The prediction used the clipped input: the climb rates differ by B (6.04 - 2).
    assert!(of.estimator().state()[1] < wide.estimator().state()[1]);
}

/// More disturbances than measurements are refused; the augmented pair's detectability is
/// checked.
#[test]
fn augmented_model_needs_enough_measurements() {
    let (_, dm, _) = design();
    let mut c = DMatrix::zeros(2, 10);
    c[(0, 6)] = 1.0;
    c[(1, 7)] = 1.0;
    let rows = vec!["altitude1".to_string(), "altitude2".to_string()];
    let err = OffsetFreeEstimator::new(
        &dm,
        &c,
        &diag(&[1e-4, 1e-4]),
        &rows,
        &q_w(),
        &diag(&[1e-2; 4]),
    )
    .unwrap_err();
    assert!(err.to_string().contains("4 disturbances"), "{err}");
    // Four rows, but the camera and the altitudes do not see the load force at steady
    // state (it only deflects the cables): not detectable, the error names it.
    let mut c = DMatrix::zeros(4, 10);
    c[(0, 6)] = 1.0;
    c[(1, 7)] = 1.0;
    c[(2, 1)] = 1.0;
    c[(3, 5)] = 1.0;
    let rows: Vec<String> = ["altitude1", "altitude2", "climb_rate1", "ball_camera"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let err =
        OffsetFreeEstimator::new(&dm, &c, &diag(&[1e-4; 4]), &rows, &q_w(), &diag(&[1e-2; 4]))
            .unwrap_err();
    println!("{err}");
    assert!(matches!(err, EstimateError::Undetectable { .. }), "{err}");
    assert!(err.to_string().contains("d_load_force_x"), "{err}");
}

mod distributed {
    use super::diag;
    use colift::control::dlqr;
    use colift::estimate::{
        ConsensusKalman, EstimateError, Measured, Sensor, SensorSet, TimeVaryingKalman,
    };
    use colift::lti::{c2d, DiscreteSs};
    use colift::model::{Ball, Multibody, Params, Variant};
    use colift::random::Stream;
    use nalgebra::DMatrix;

    /// Three drones in a line (neighbours 1-2, 2-3), the exact model linearized at rest.
    fn three() -> DiscreteSs {
        let mut p = Params::study();
        p.m_drones = vec![10.0; 3];
        let lin = Multibody::new(&p, Variant::Exact, Ball::Sliding)
            .unwrap()
            .linearize()
            .unwrap();
        c2d(&lin.full, 0.2).unwrap()
    }

    /// Drone 1: altitude and cable angle; drone 2: climb rate and the ball camera it
    /// carries; drone 3: altitude and cable angle.
    fn sensors() -> SensorSet {
        let m = |sensor, sigma| Measured { sensor, sigma };
        SensorSet::new(
            3,
            vec![
                m(Sensor::Altitude { drone: 1 }, 0.01),
                m(Sensor::CableAngle { drone: 1 }, 0.005),
                m(Sensor::ClimbRate { drone: 2 }, 0.02),
                m(Sensor::BallCamera, 0.01),
                m(Sensor::Altitude { drone: 3 }, 0.01),
                m(Sensor::CableAngle { drone: 3 }, 0.005),
            ],
        )
        .unwrap()
        .with_camera_on(2)
        .unwrap()
    }

    const EDGES: [(usize, usize); 2] = [(1, 2), (2, 3)];

    fn q_w(n: usize) -> DMatrix<f64> {
        let mut v = vec![1e-4; n / 2];
        v.extend(vec![1e-6; n / 2]);
        diag(&v)
    }

    struct Trial {
        /// Worst `|x_i - x_central|` over nodes and samples after 4 s.
        to_central: f64,
        messages: u64,
        bytes: u64,
        /// Node 2's covariance trace on the altitudes at 2 s and 20 s.
        node2_altitude_var: (f64, f64),
        /// Worst `|x_1 - x_local|` (node 1 against drone 1's own Kalman filter).
        node1_to_local: f64,
    }

    fn trial(rounds: usize) -> Trial {
        let sys = three();
        let n = sys.n_states();
        let s = sensors();
        let q = q_w(n);
        let mut rq = vec![1.0; n];
        rq[n / 2] = 10.0;
        let lqr = dlqr(&sys, &diag(&rq), &diag(&[0.004; 3])).unwrap();
        let p0 = DMatrix::identity(n, n) * 0.04;
        let x0 = vec![0.0; n];
        let mut dkf = ConsensusKalman::new(&sys, &s, &EDGES, rounds, &q, &x0, &p0).unwrap();
        let mut central = TimeVaryingKalman::new(&sys, &s, &q, &x0, &p0).unwrap();
        let local1 = s.local(1);
        let mut own1 = Some(TimeVaryingKalman::new(&sys, &local1, &q, &x0, &p0).unwrap());
        let mut x = vec![0.0; n];
        x[n / 2] = 0.2; // the ball 0.2 m off
        x[n / 2 + 1] = 0.1;
        let mut gw = Stream::new(20261213, 0, "estimate-process");
        let mut gv = Stream::new(20261213, 0, "estimate-measurement");
        let c = s.c();
        let sig: Vec<f64> = s.sensors().iter().map(|m| m.sigma).collect();
        let valid = vec![true; s.len()];
        let rows1: Vec<usize> = (0..s.len())
            .filter(|&r| s.owner(&s.sensors()[r].sensor) == Some(1))
            .collect();
        let mut t = Trial {
            to_central: 0.0,
            messages: 0,
            bytes: 0,
            node2_altitude_var: (0.0, 0.0),
            node1_to_local: 0.0,
        };
        let zvar = |p: &DMatrix<f64>| (n / 2 + 1..n / 2 + 4).map(|i| p[(i, i)]).sum::<f64>();
        for k in 0..100 {
            let y: Vec<f64> = (0..s.len())
                .map(|r| (0..n).map(|j| c[(r, j)] * x[j]).sum::<f64>() + sig[r] * gv.normal())
                .collect();
            dkf.update(&y, &valid).unwrap();
            central.update(&y, &valid);
            if let Some(f) = own1.as_mut() {
                let y1: Vec<f64> = rows1.iter().map(|&r| y[r]).collect();
                f.update(&y1, &vec![true; y1.len()]);
                let e = (0..n)
                    .map(|i| (dkf.state(1)[i] - f.state()[i]).abs())
                    .fold(0.0, f64::max);
                t.node1_to_local = t.node1_to_local.max(e);
            }
            if k >= 20 {
                for d in 1..=3 {
                    let e = (0..n)
                        .map(|i| (dkf.state(d)[i] - central.state()[i]).abs())
                        .fold(0.0, f64::max);
                    t.to_central = t.to_central.max(e);
                }
            }
            if k == 10 {
                t.node2_altitude_var.0 = zvar(dkf.covariance(2));
            }
            if k == 99 {
                t.node2_altitude_var.1 = zvar(dkf.covariance(2));
            }
            let u: Vec<f64> = (0..3)
                .map(|i| -(0..n).map(|j| lqr.k[(i, j)] * x[j]).sum::<f64>())
                .collect();
            let mut next = vec![0.0; n];
            for i in 0..n {
                next[i] = (0..n).map(|j| sys.a[(i, j)] * x[j]).sum::<f64>()
                    + (0..3).map(|j| sys.b[(i, j)] * u[j]).sum::<f64>()
                    + q[(i, i)].sqrt() * gw.normal();
            }
            x = next;
            dkf.predict(&u);
            central.predict(&u);
            if let Some(f) = own1.as_mut() {
                f.predict(&u);
            }
        }
        let tr = dkf.traffic();
        t.messages = tr.messages;
        t.bytes = tr.bytes;
        t
    }

    /// The consensus filter's estimates approach the centralized filter's as the rounds
    /// grow; messages are counted (4 directed links per round, 100 samples); with no
    /// messages, drone 1 is its own Kalman filter, and drone 2 (a climb rate and the
    /// camera: no altitude) is undetectable alone, its altitude variance growing.
    #[test]
    fn consensus_approaches_the_centralized_filter_and_without_messages_is_local() {
        let mut table = Vec::new();
        for rounds in [0usize, 1, 2, 5, 10, 20, 50] {
            let t = trial(rounds);
            println!(
                "rounds {rounds:>2}: max |x_i - x_central| after 4 s {:.3e}; {} messages, {} bytes",
                t.to_central, t.messages, t.bytes
            );
            assert_eq!(t.messages, 100 * 4 * rounds as u64);
            table.push((rounds, t));
        }
        // Monotone in the rounds from one round on, and close at 50.
        for w in table[1..].windows(2) {
            assert!(w[1].1.to_central <= w[0].1.to_central * 1.05, "{}", w[1].0);
        }
        let (first, last) = (table[1].1.to_central, table.last().unwrap().1.to_central);
        assert!(last < 1e-3 * first || last < 1e-8, "{first:e} -> {last:e}");
        // No messages: node 1 equals drone 1's own filter, node 2's altitudes drift.
        let none = &table[0].1;
        assert!(none.node1_to_local < 1e-9, "{:e}", none.node1_to_local);
        let (early, late) = none.node2_altitude_var;
        // At least the process noise of 89 samples on three altitudes (1e-6 each): nothing
        // observes them, so nothing takes it back.
        assert!(
            late - early >= 0.99 * 89.0 * 3e-6,
            "altitude variance {early:e} -> {late:e}"
        );
        let s = sensors().local(2);
        let err = TimeVaryingKalman::new(
            &three(),
            &s,
            &q_w(14),
            &[0.0; 14],
            &DMatrix::identity(14, 14),
        )
        .unwrap_err();
        assert!(matches!(err, EstimateError::Undetectable { .. }), "{err}");
    }
}
