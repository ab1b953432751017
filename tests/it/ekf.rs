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
    let d = of.disturbance().to_vec();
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
    assert!(of.estimator().unwrap().state()[1] < wide.estimator().unwrap().state()[1]);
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

/// The offset-free MPC of `examples/offset-free.toml` on the readings (the noisy camera at
/// 2.5 Hz, one sample late, 10 % lost; altitudes 1 cm, cable angle 5 mrad), with `seed`.
mod readings {
    use colift::control::{Controller, StepInfo};
    use colift::scenario::{parse, ControllerSpec, Scenario};
    use colift::sim::{EstimateStep, Observer, Step};

    pub const EXAMPLE: &str = include_str!("../../examples/offset-free.toml");

    /// The example with its seed replaced by `seed` (the plain MPC reads the true state: no
    /// randomness).
    pub fn scenario(seed: u64) -> Scenario {
        assert!(EXAMPLE.contains("\nseed = 13 "));
        let text = EXAMPLE.replace("\nseed = 13 ", &format!("\nseed = {seed} "));
        parse("offset-free.toml", &text).unwrap()
    }

    /// Forwards to the offset-free MPC and keeps the `d_hat` it is given each sample.
    pub struct KeepDisturbance<'a> {
        pub inner: &'a mut colift::control::OffsetFreeMpc,
        pub d: Vec<Vec<f64>>,
    }

    impl Controller for KeepDisturbance<'_> {
        fn label(&self) -> &str {
            self.inner.label()
        }
        fn step(&mut self, x: &[f64], x_ref: &[f64], u: &mut [f64]) -> StepInfo {
            self.inner.step(x, x_ref, u)
        }
        fn reset(&mut self) {
            self.inner.reset()
        }
        fn read_disturbance(&mut self, d_hat: &[f64]) {
            self.d.push(d_hat.to_vec());
            self.inner.read_disturbance(d_hat)
        }
    }

    /// The true state of every sample and the estimate's count.
    #[derive(Default)]
    pub struct States {
        pub x: Vec<Vec<f64>>,
        pub estimates: usize,
    }

    impl Observer for States {
        fn estimate(&mut self, _e: &EstimateStep<'_>) {
            self.estimates += 1;
        }
        fn sample(&mut self, step: &Step<'_>) {
            self.x.push(step.x.to_vec());
        }
    }

    /// One run of `label`: the true states and, for the offset-free run, `d_hat` per sample.
    pub fn run(sc: &Scenario, label: &str) -> (States, Vec<Vec<f64>>) {
        let i = sc.run_index(label).unwrap();
        let mut states = States::default();
        let mut d = vec![];
        if sc.run_estimator(i).unwrap().in_the_loop() {
            let ControllerSpec::Mpc(settings) = &sc.runs[i].controller else {
                panic!("an MPC run")
            };
            let mut of = sc.offset_free_controller(i, settings).unwrap();
            let mut keep = KeepDisturbance {
                inner: &mut of,
                d: vec![],
            };
            let run = sc.run_observed(&mut keep, &mut [&mut states]).unwrap();
            assert!(run.stopped.is_none() && run.crossings.is_empty(), "{run:?}");
            d = keep.d;
        } else {
            let mut c = sc.controllers().unwrap().swap_remove(i);
            let run = sc.run_observed(c.as_mut(), &mut [&mut states]).unwrap();
            assert!(run.stopped.is_none() && run.crossings.is_empty(), "{run:?}");
        }
        (states, d)
    }

    /// Means over the last `window` samples of the ball's position and of the mean altitude
    /// less its reference 0.5 m.
    pub fn mean_errors(x: &[Vec<f64>], window: usize) -> (f64, f64) {
        let last = &x[x.len() - window..];
        let w = window as f64;
        let ball = last.iter().map(|s| s[5]).sum::<f64>() / w;
        let alt = last.iter().map(|s| 0.5 * (s[6] + s[7]) - 0.5).sum::<f64>() / w;
        (ball, alt)
    }
}

/// Offset-free MPC on the sensors' real readings (`examples/offset-free.toml`: exact plant,
/// steady 5 m/s crosswind with drag, lift biases +2 N and -1.5 N; the camera 1 cm at 2.5 Hz,
/// one sample late, 10 % lost; altitudes 1 cm and cable angle 5 mrad at 5 Hz; seed 13).
///
/// The bound, from the noise: with integrating disturbances the loop's gain at zero
/// frequency from a measured controlled output's noise to the output is -1 (the mean
/// innovation is zero and the target puts the mean measured output on its reference), so
/// over a window long against the loop's settling the mean ball error is minus the mean
/// camera noise of the readings in it: standard deviation `0.01 / sqrt(n_cam)` with
/// `n_cam = 200 / 2 * 0.9 = 90` readings in the last 40 s (1.05 mm), and for the mean
/// altitude `0.01 / sqrt(2 * 200)` (0.5 mm). The mean altitude is held below 4 standard
/// deviations (two-sided normal: 99.994 %; the seeded run is one draw; measured over 8 seeds
/// its RMS is 5.6e-4 m, the derivation's 5.0e-4). The ball is not at that level: its 40 s
/// mean wanders with the other sensors' noise through the slow ball loop (RMS over 8 seeds
/// 1.4e-2 m; 5.3e-3 m with a 10 times slower random walk; README), so its bound, 0.05 m, is
/// measured, not derived (3.6 times that RMS), while the plain MPC keeps 0.41 m. `d_hat` over the last 40 s: the lift biases within 0.05 N
/// of the true 2 N and -1.5 N, the load force within 2 % of the beam's drag
/// `1/2 rho cd A v^2 = 9.19 N` and the ball force within 20 % of the ball's 0.036 N.
#[test]
fn offset_free_mpc_on_noisy_multirate_readings_ends_at_noise_level() {
    let sc = readings::scenario(13);
    let window = 200;
    let (plain, _) = readings::run(&sc, "mpc");
    let (pb, pz) = readings::mean_errors(&plain.x, window);
    let (of, d) = readings::run(&sc, "mpc-offset-free");
    assert_eq!(of.estimates, of.x.len(), "an estimate every sample");
    let (ob, oz) = readings::mean_errors(&of.x, window);
    let n = d.len();
    let d_mean: Vec<f64> = (0..4)
        .map(|j| d[n - window..].iter().map(|v| v[j]).sum::<f64>() / window as f64)
        .collect();
    let d_sd: Vec<f64> = (0..4)
        .map(|j| {
            let m = d_mean[j];
            (d[n - window..]
                .iter()
                .map(|v| (v[j] - m).powi(2))
                .sum::<f64>()
                / window as f64)
                .sqrt()
        })
        .collect();
    let sd_ball = 0.01 / (window as f64 / 2.0 * 0.9).sqrt();
    let sd_alt = 0.01 / (2.0 * window as f64).sqrt();
    println!(
        "last 40 s: plain MPC mean ball {pb:.3e} m, mean altitude {pz:.3e} m; offset-free \
         mean ball {ob:.3e} m ({:.2} sd), mean altitude {oz:.3e} m ({:.2} sd); d_hat mean \
         {d_mean:?}, sd over the window {d_sd:?}",
        ob / sd_ball,
        oz / sd_alt
    );
    assert!(pb.abs() > 0.3, "plain MPC ball offset {pb}");
    assert!(ob.abs() < 0.05, "ball {ob:e} (camera-noise sd {sd_ball:e})");
    assert!(
        oz.abs() < 4.0 * sd_alt,
        "altitude {oz:e} against sd {sd_alt:e}"
    );
    assert!((d_mean[2] - 2.0).abs() < 0.05, "{d_mean:?}");
    assert!((d_mean[3] + 1.5).abs() < 0.05, "{d_mean:?}");
    let drag = |cd: f64, area: f64| 0.5 * 1.225 * cd * area * 25.0;
    assert!(
        (d_mean[0] / drag(1.2, 0.5) - 1.0).abs() < 0.02,
        "{d_mean:?}"
    );
    assert!(
        (d_mean[1] / drag(0.47, 0.005) - 1.0).abs() < 0.2,
        "{d_mean:?}"
    );
}

/// Three drones (the middle one at the beam's centre): a lift bias on every drone leaves
/// bias combinations that move nothing (an internal force on the rigid load), which no
/// sensor of the state sees; biases on the outer drones carry every bias that acts.
#[test]
fn three_drones_take_the_outer_drones_biases() {
    let mut params = Params::study();
    params.m_drones = vec![10.0; 3];
    let model = Multibody::new(&params, Variant::Exact, Ball::Sliding).unwrap();
    let layout = StateLayout::new(3);
    let names = layout.state_names();
    let row = |name: &str| names.iter().position(|s| s == name).unwrap();
    let c_of = |rows: &[&str]| {
        let mut c = DMatrix::zeros(rows.len(), layout.n_states());
        for (i, r) in rows.iter().enumerate() {
            c[(i, row(r))] = 1.0;
        }
        c
    };
    let q_x = DMatrix::from_diagonal_element(14, 14, 1e-6);
    let all = DisturbanceModel::load_and_bias(&model, TS).unwrap();
    let rows = ["x", "z1", "z2", "z3", "phi1"];
    let labels: Vec<String> = rows.iter().map(|s| s.to_string()).collect();
    let every = OffsetFreeEstimator::new(
        &all,
        &c_of(&rows),
        &diag(&[1e-4; 5]),
        &labels,
        &q_x,
        &diag(&[1.0; 5]),
    );
    // The internal force `+1, -2, +1` (normalized) is named: no sensor sees it.
    let err = every.unwrap_err();
    println!("biases on all three drones: {err}");
    assert!(matches!(err, EstimateError::Undetectable { .. }), "{err}");
    assert!(
        err.to_string()
            .contains("0.816 d_bias2 - 0.408 d_bias1 - 0.408 d_bias3"),
        "{err}"
    );
    let outer = DisturbanceModel::load_and_bias_on(&model, TS, &[1, 3]).unwrap();
    assert_eq!(
        outer.names(),
        ["load_force_x", "ball_force_x", "bias1", "bias3"]
    );
    let rows = ["x", "z1", "z3", "phi1"];
    let labels: Vec<String> = rows.iter().map(|s| s.to_string()).collect();
    OffsetFreeEstimator::new(
        &outer,
        &c_of(&rows),
        &diag(&[1e-4; 4]),
        &labels,
        &q_x,
        &diag(&[1.0; 4]),
    )
    .unwrap();
    assert!(DisturbanceModel::load_and_bias_on(&model, TS, &[3, 1]).is_err());
    assert!(DisturbanceModel::load_and_bias_on(&model, TS, &[0]).is_err());
}

/// The offset-free MPC from a file on three drones: the example with a third drone (the
/// middle one at the beam's centre), lift biases +2, -1 and -1.5 N, the camera, the outer
/// drones' altitudes and cable angle 1; as for two drones, the mean altitude error over the
/// last 40 s is within 4 standard deviations of the mean altitude noise (two altitudes
/// measured here) and the mean ball error below 0.05 m, while the plain MPC keeps an offset.
#[test]
fn offset_free_mpc_on_three_drones() {
    let text = readings::EXAMPLE
        .replace(
            "[reference]\n",
            "[params]\nm_ball = 0.1\nm_beam = 4.0\nhalf_length = 1.0\n\
             m_drones = [10.0, 10.0, 10.0]\ncable = 1.0\ndamping = 0.5\ngravity = 9.81\n\n\
             [reference]\n",
        )
        .replace("z2 = 0.5\n", "z2 = 0.5\nz3 = 0.5\n")
        .replace("bias = [2.0, -1.5]", "bias = [2.0, -1.0, -1.5]")
        .replace(
            "kind = \"altitude\"\ndrone = 2",
            "kind = \"altitude\"\ndrone = 3",
        );
    assert!(text.contains("drone = 3") && text.contains("-1.0, -1.5"));
    let sc = colift::scenario::parse("three.toml", &text).unwrap();
    let window = 200;
    let (plain, _) = readings::run(&sc, "mpc");
    let (of, d) = readings::run(&sc, "mpc-offset-free");
    let mean = |x: &[Vec<f64>]| {
        let last = &x[x.len() - window..];
        let w = window as f64;
        let ball = last.iter().map(|s| s[7]).sum::<f64>() / w;
        let alt = last
            .iter()
            .map(|s| (s[8] + s[9] + s[10]) / 3.0 - 0.5)
            .sum::<f64>()
            / w;
        (ball, alt)
    };
    let (pb, pz) = mean(&plain.x);
    let (ob, oz) = mean(&of.x);
    let sd_ball = 0.01 / (window as f64 / 2.0 * 0.9).sqrt();
    let sd_alt = 0.01 / (2.0 * window as f64).sqrt();
    println!(
        "three drones, last 40 s: plain MPC ball {pb:.3e} m, mean altitude {pz:.3e} m; \
         offset-free ball {ob:.3e} m ({:.2} sd), mean altitude {oz:.3e} m ({:.2} sd); last \
         d_hat {:?}",
        ob / sd_ball,
        oz / sd_alt,
        d.last()
    );
    assert!(pb.abs() > 0.1 || pz.abs() > 1e-2, "plain {pb:e} {pz:e}");
    assert!(ob.abs() < 0.05, "ball {ob:e} (camera-noise sd {sd_ball:e})");
    assert!(
        oz.abs() < 4.0 * sd_alt,
        "altitude {oz:e} against sd {sd_alt:e}"
    );
}

/// The spread of the offset-free MPC's mean errors over seeds against the noise bound of
/// `offset_free_mpc_on_noisy_multirate_readings_ends_at_noise_level` (prints; ignored: 20
/// runs of 120 s on the exact plant). `cargo test --test it ekf::offset_free_seeds --
/// --ignored --nocapture`.
#[test]
#[ignore = "exploration: prints the offset-free loop over 20 seeds and tunings"]
fn offset_free_seeds() {
    let env = |k: &str| std::env::var(k).ok();
    // Experiments: OFFSET_FREE_FILE a scenario file instead of the example,
    // OFFSET_FREE_WINDOW the window in samples.
    let window: usize = env("OFFSET_FREE_WINDOW").map_or(200, |v| v.parse().unwrap());
    let sd_ball = 0.01 / (window as f64 / 2.0 * 0.9).sqrt();
    let sd_alt = 0.01 / (2.0 * window as f64).sqrt();
    let (mut b, mut z, mut d) = (vec![], vec![], vec![]);
    // Experiments: OFFSET_FREE_SD="1,0.003,0.1,0.1" replaces disturbance_sd (and
    // OFFSET_FREE_SD0 disturbance_initial_sd),
    // OFFSET_FREE_SEEDS="5" the number of seeds.
    let sd = std::env::var("OFFSET_FREE_SD").ok();
    let seeds: u64 = std::env::var("OFFSET_FREE_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    for seed in 1..=seeds {
        let mut sc = match env("OFFSET_FREE_FILE") {
            Some(path) => {
                let text = std::fs::read_to_string(path).unwrap();
                let text = text.replace("\nseed = 13 ", &format!("\nseed = {seed} "));
                colift::scenario::parse("experiment.toml", &text).unwrap()
            }
            None => readings::scenario(seed),
        };
        let list = |v: &String| -> Vec<f64> { v.split(',').map(|x| x.parse().unwrap()).collect() };
        let e = sc.estimator.as_mut().unwrap();
        if let Some(v) = &sd {
            e.disturbance_sd = Some(list(v));
        }
        if let Some(v) = env("OFFSET_FREE_SD0") {
            e.disturbance_initial_sd = Some(list(&v));
        }
        let (of, dh) = readings::run(&sc, "mpc-offset-free");
        let (ob, oz) = readings::mean_errors(&of.x, window);
        let n = dh.len();
        let dm: Vec<f64> = (0..4)
            .map(|j| dh[n - window..].iter().map(|v| v[j]).sum::<f64>() / window as f64)
            .collect();
        println!("seed {seed}: ball {ob:.3e} m, mean altitude {oz:.3e} m, d_hat {dm:?}");
        if seed == 1 {
            let blocks: Vec<String> =
                of.x.chunks(100)
                    .map(|c| {
                        format!(
                            "{:.1e}",
                            c.iter().map(|s| s[5]).sum::<f64>() / c.len() as f64
                        )
                    })
                    .collect();
            println!("seed 1: mean ball per 20 s: {}", blocks.join(" "));
        }
        b.push(ob);
        z.push(oz);
        d.push(dm);
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    println!(
        "over {seeds} seeds: RMS mean ball error {:.3e} m (predicted sd {sd_ball:.3e}), RMS mean \
         altitude error {:.3e} m (predicted {sd_alt:.3e})",
        rms(&b),
        rms(&z)
    );
    for j in 0..4 {
        let v: Vec<f64> = d.iter().map(|x| x[j]).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        println!("d_hat[{j}] window mean over seeds: {m:.4} +/- {s:.4} (sd)");
    }
}

/// The offset-free loop's sample allocates nothing: the readings, the augmented filter's
/// update (with the camera's late readings filtered again), `d_hat` handed over, the
/// controller's step and the filter's prediction (peak bytes held during a sample, after the
/// first samples; counting allocator of `alloc`).
#[test]
fn offset_free_loop_sample_allocates_nothing() {
    use colift::control::Controller;
    let sc = readings::scenario(13);
    let i = sc.run_index("mpc-offset-free").unwrap();
    let colift::scenario::ControllerSpec::Mpc(settings) = &sc.runs[i].controller else {
        panic!("an MPC run")
    };
    let mut of = sc.offset_free_controller(i, settings).unwrap();
    let mut est = sc.run_estimation(i, 0).unwrap().expect("the loop's filter");
    assert_eq!(est.disturbance().len(), 4);
    of.reset();
    est.reset();
    let (x, mut x_ref) = ([0.0; 10], [0.0; 10]);
    x_ref[6] = 0.5;
    x_ref[7] = 0.5;
    let mut u = [0.0; 2];
    let mut sample = |k: usize, u: &mut [f64; 2]| {
        let x_hat = est.observe(k, k as f64 * TS, &x).to_vec();
        of.read_disturbance(est.disturbance());
        let info = of.step(&x_hat, &x_ref, u);
        est.command(u);
        info
    };
    for k in 0..5 {
        sample(k, &mut u);
    }
    let mut worst = 0;
    for k in 5..60 {
        let mut x_hat = [0.0; 10];
        let bytes = super::alloc::peak_bytes(|| {
            x_hat.copy_from_slice(est.observe(k, k as f64 * TS, &x));
            of.read_disturbance(est.disturbance());
            let info = of.step(&x_hat, &x_ref, &mut u);
            assert_eq!(info.status, colift::control::StepStatus::Solved, "{info:?}");
            est.command(&u);
        });
        worst = worst.max(bytes);
    }
    assert_eq!(worst, 0, "bytes held during a sample");
    // Without d_hat given the step is refused (hover, BadInput).
    let info = of.step(&x, &x_ref, &mut u);
    assert_eq!(info.status, colift::control::StepStatus::BadInput);
    assert_eq!(u, [0.0; 2]);
}
