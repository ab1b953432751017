//! Drones held horizontally by a position loop of finite stiffness and damping (issue 12,
//! item 2): the stiff limit is the rigid rail, the small oscillations are the hand-derived
//! spring-pendulum modes, energy is conserved without damping, a steady crosswind displaces
//! each drone by its drag over the stiffness, and the scenario section runs end to end.

use colift::air::{BodyDrag, TeamDrag};
use colift::model::{Ball, Multibody, Params, PositionLoop, Variant};
use colift::ode::Tolerances;
use colift::sim::{MultibodyPlant, Plant};
use nalgebra::DMatrix;

const TIGHT: Tolerances = Tolerances {
    rtol: 1e-12,
    atol: 1e-12,
    max_step: 0.02,
};

fn exact(p: &Params) -> Multibody {
    Multibody::new(p, Variant::Exact, Ball::Sliding).unwrap()
}

fn looped(p: &Params, k: f64, c: f64) -> Multibody {
    exact(p)
        .with_position_loop(PositionLoop::uniform(p.n_drones(), k, c))
        .unwrap()
}

/// Eigenvalues of `a` as `(re, im)`.
fn eigenvalues(a: &DMatrix<f64>) -> Vec<(f64, f64)> {
    a.complex_eigenvalues()
        .iter()
        .map(|z| (z.re, z.im))
        .collect()
}

/// Distance from `(re, im)` to the nearest eigenvalue, relative to `|(re, im)|`.
fn nearest(eigs: &[(f64, f64)], re: f64, im: f64) -> f64 {
    let scale = re.hypot(im);
    eigs.iter()
        .map(|&(r, i)| (r - re).hypot(i - im.abs().copysign(i)))
        .fold(f64::INFINITY, f64::min)
        / scale
}

/// Roots of `a s^2 + b s + c` with `b^2 < 4 a c`: `(re, im)`, `im > 0`.
fn underdamped(a: f64, b: f64, c: f64) -> (f64, f64) {
    (-b / (2.0 * a), (4.0 * a * c - b * b).sqrt() / (2.0 * a))
}

#[test]
fn small_oscillations_are_the_spring_pendulum_modes() {
    // No cable damping: the loops' dampers are the only dissipation.
    let mut p = Params::study();
    p.damping = 0.0;
    let (k, c) = (200.0, 6.0);
    let (md, h, g) = (p.m_drones[0], p.cable, p.gravity);
    // Mode 1 (the drones toward each other, the beam still): each cable end is held by the
    // rigid beam, the cable tilts by -y/h and pulls the drone back with T y / h, T the
    // tension at rest, (m_B + m_b) g / 2: m_d y'' + c y' + (k + T/h) y = 0. Exact for any
    // ball.
    // Mode 2 (the drones together, the load swinging under them as a pendulum, the beam
    // level): the drones (2 m_d, springs 2k, dampers 2c) carry a pendulum of mass m_B and
    // length h; the frictionless ball does not move sideways with a level beam, so with a
    // light ball (1e-6 kg) the 2x2 system is
    //   2 m_d y'' + 2c y' + 2k y - (m_B g / h)(X - y) = 0,  m_B X'' + (m_B g / h)(X - y) = 0,
    // whose characteristic polynomial's roots are found by a companion matrix.
    let mut light = p.clone();
    light.m_ball = 1e-6;
    let mb = light.m_beam;
    let kg = mb * g / h;
    let (m1, c1, k1) = (2.0 * md, 2.0 * c, 2.0 * k);
    // (m1 s^2 + c1 s + k1 + kg)(mb s^2 + kg) - kg^2 = 0, monic quartic coefficients:
    let a4 = m1 * mb;
    let coeff = [
        (c1 * mb) / a4,
        (m1 * kg + (k1 + kg) * mb) / a4,
        (c1 * kg) / a4,
        ((k1 + kg) * kg - kg * kg) / a4,
    ];
    let mut companion = DMatrix::zeros(4, 4);
    for j in 0..4 {
        companion[(0, j)] = -coeff[j];
    }
    for i in 1..4 {
        companion[(i, i - 1)] = 1.0;
    }
    let swing = eigenvalues(&companion);
    for (params, label) in [(&p, "study"), (&light, "light ball")] {
        let model = looped(params, k, c);
        let lin = model.linearize().unwrap();
        // The exact chain with two loops: 5 + 2 coordinates, one constraint, 12 states.
        assert_eq!(lin.minimal.n_states(), 12, "{label}");
        let eigs = eigenvalues(&lin.minimal.a);
        // Second method: the Jacobian of the whole right-hand side by dual numbers (its
        // constraint-breaking directions add zero eigenvalues only).
        let zero = vec![0.0; 2 * model.n_coordinates()];
        let full = model.linearize_at(&zero, &[0.0, 0.0]).unwrap();
        let eigs_full = eigenvalues(&full.a);
        let t = (params.m_beam + params.m_ball) * g / 2.0;
        let (re1, im1) = underdamped(md, c, k + t / h);
        let e1 = nearest(&eigs, re1, im1);
        eprintln!(
            "{label}: mode 1 {re1} +- {im1} i, off by {e1:e} (minimal), {:e} (dual numbers)",
            nearest(&eigs_full, re1, im1)
        );
        assert!(e1 < 1e-9, "{label}: mode 1 {re1} +- {im1} i off by {e1:e}");
        assert!(
            nearest(&eigs_full, re1, im1) < 1e-7,
            "{label}: mode 1, dual numbers"
        );
        if label == "light ball" {
            for &(re, im) in swing.iter().filter(|z| z.1 > 0.0) {
                let e = nearest(&eigs, re, im);
                eprintln!(
                    "swing mode {re} +- {im} i, off by {e:e} (minimal), {:e} (dual numbers)",
                    nearest(&eigs_full, re, im)
                );
                assert!(e < 1e-6, "swing mode {re} +- {im} i off by {e:e}");
                assert!(nearest(&eigs_full, re, im) < 1e-6, "swing, dual numbers");
            }
        }
    }
}

/// The extended state `[x', z', phi', x, z, phi, y', y]` of two drones at rest with
/// coordinates `[x, z1, z2, phi1, phi2]` and offsets `y`.
fn extended_at_rest(q: [f64; 5], y: [f64; 2]) -> Vec<f64> {
    let mut e = vec![0.0; 14];
    e[5..10].copy_from_slice(&q);
    e[12..].copy_from_slice(&y);
    e
}

#[test]
fn energy_is_conserved_without_damping_drag_or_varying_lifts() {
    let mut p = Params::study();
    p.damping = 0.0;
    let model = looped(&p, 200.0, 0.0);
    let u = [0.0, 0.0];
    let mut plant = MultibodyPlant::new("loop", model.clone(), 0.2, TIGHT);
    assert_eq!((plant.n_states(), plant.n_extra_states()), (Some(14), 4));
    // Drones pushed off their abscissas, the load swung, the ball off centre; the start is
    // made consistent by the plant (hanging angles for the given offsets).
    let mut x = extended_at_rest([0.3, 0.0, 0.0, 0.4, -0.4], [0.08, -0.03]);
    plant.prepare(&mut x, true).unwrap();
    let mut m = vec![0.0; 14];
    let energy = |e: &[f64], m: &mut Vec<f64>| {
        model.from_extended(e, m);
        model.energy(m, &u)
    };
    let e0 = energy(&x, &mut m);
    let spring0 = 0.5 * 200.0 * (0.08f64.powi(2) + 0.03f64.powi(2));
    let (mut drift, mut moved, mut residual) = (0.0f64, 0.0f64, 0.0f64);
    let mut mm = vec![0.0; 14];
    for _ in 0..50 {
        plant
            .advance(&mut x, &u, &mut |_, xs| {
                drift = drift.max((energy(xs, &mut mm) - e0).abs());
                moved = moved.max((xs[12] - 0.08).abs());
                model.from_extended(xs, &mut mm);
                residual = residual.max(model.constraint_residual(&mm).0);
            })
            .unwrap();
    }
    eprintln!("energy drift {drift:e} J, spring energy {spring0} J, residual {residual:e} m");
    // The drones really oscillate on their springs (over 10 s).
    assert!(moved > 0.05, "drone 1 moved {moved} m");
    assert!(
        drift <= 1e-8 * spring0,
        "energy drift {drift:e} J against the {spring0} J in the springs at the start"
    );
    assert!(residual < 1e-9, "constraint residual {residual:e} m");
}

#[test]
fn a_steady_crosswind_displaces_each_drone_by_its_drag_over_the_stiffness() {
    let p = Params::study();
    let (k, w) = (200.0, 6.0);
    let rho = 1.225;
    let drone = BodyDrag {
        cd: 1.0,
        area: 0.12,
    };
    let beam = BodyDrag {
        cd: 1.2,
        area: 0.08,
    };
    let none = BodyDrag { cd: 0.0, area: 0.0 };
    let force = |b: &BodyDrag| 0.5 * rho * b.cd * b.area * w * w;
    let load = (p.m_beam + p.m_ball) * p.gravity;
    for (beam_drag, label) in [(none, "drones only"), (beam, "drones and beam")] {
        let team = TeamDrag {
            rho,
            drone,
            beam: beam_drag,
            ball: none,
        };
        let model = looped(&p, k, 40.0).with_drag(team);
        // Statics: each drone's spring carries its own drag and half the beam's (passed up
        // the cable); the cables lean downwind by tan(theta) = D_beam / W, the beam level.
        let (dd, db) = (force(&drone), force(&beam_drag));
        let y = (dd + db / 2.0) / k;
        let theta = (db / load).atan();
        // Model order [q', q], q = [x, z1, z2, phi1, phi2, y1, y2]; phi1 = theta, phi2 =
        // -theta (positive angles tilt inward).
        let mut x = vec![0.0; 14];
        x[7..].copy_from_slice(&[0.0, 0.0, 0.0, theta, -theta, y, y]);
        let u = [0.0, 0.0, w, 0.0];
        let (acc, _) = model.accelerations(&x, &u).unwrap();
        eprintln!(
            "{label}: y = {y} m, theta = {theta} rad, |q''| = {:e}",
            acc.amax()
        );
        assert!(
            acc.amax() < 1e-10,
            "{label}: at y = {y} m the accelerations are {acc:?}"
        );
        // Off that displacement the drones are pushed back: not an equilibrium.
        let mut off = x.clone();
        off[12] *= 1.1;
        off[13] *= 1.1;
        let (acc_off, _) = model.accelerations(&off, &u).unwrap();
        assert!(acc_off.amax() > 1e-3, "{label}");
        // The cables carry half the load's weight and half the beam's drag.
        let mut ws = model.workspace();
        let mut tension = [0.0; 2];
        let mut e = vec![0.0; 14];
        model.to_extended(&x, &mut e);
        model
            .cable_tensions_in(&e, &u, &mut ws, &mut tension)
            .unwrap();
        let want = (load / 2.0).hypot(db / 2.0);
        for t in tension {
            assert!((t - want).abs() < 1e-9 * want, "{label}: {t} vs {want}");
        }
    }
}

#[test]
fn stiff_loops_converge_to_the_rigid_rail_as_one_over_the_stiffness() {
    let p = Params::study();
    // Unequal altitudes: the cables lean, and pull the drones sideways.
    let q0 = [0.2, 2.5, 1.8, 0.0, 0.0];
    let u = [3.0, -3.0];
    let holds = 10;
    let rigid = exact(&p);
    let mut plant = MultibodyPlant::new("rail", rigid, 0.2, TIGHT);
    let mut xr = vec![0.0; 10];
    xr[5..].copy_from_slice(&q0);
    plant.prepare(&mut xr, true).unwrap();
    let start = xr.clone();
    for _ in 0..holds {
        plant.advance(&mut xr, &u, &mut |_, _| {}).unwrap();
    }
    let mut diffs = vec![];
    for k in [1e3, 1e4, 1e5] {
        let md = p.m_drones[0];
        let c = 2.0 * (k * md).sqrt();
        let mut plant = MultibodyPlant::new("loop", looped(&p, k, c), 0.2, TIGHT);
        let mut x = extended_at_rest(q0, [0.0, 0.0]);
        plant.prepare(&mut x, true).unwrap();
        // The same hanging start as on the rail, the drones at their abscissas.
        assert_eq!(x[..10], start[..], "k = {k}");
        assert_eq!(x[10..], [0.0; 4]);
        for _ in 0..holds {
            plant.advance(&mut x, &u, &mut |_, _| {}).unwrap();
        }
        let d = (0..10).map(|i| (x[i] - xr[i]).abs()).fold(0.0, f64::max);
        diffs.push(d);
    }
    eprintln!("state difference after 2 s for k = 1e3, 1e4, 1e5 N/m: {diffs:?}");
    // Each tenfold stiffness cuts the difference about tenfold (first order in 1/k).
    for w in diffs.windows(2) {
        let ratio = w[1] / w[0];
        assert!(
            (0.05..0.2).contains(&ratio),
            "differences {diffs:?}: ratio {ratio}"
        );
    }
    assert!(diffs[2] < 1e-3, "{diffs:?}");
}

/// A scenario on the exact plant with the drones on position loops.
fn scenario(extra: &str) -> String {
    format!(
        "name = \"loop\"\ndescription = \"\"\nduration = 2.0\nts = 0.1\nplant = \"exact\"\n\
         [initial]\nx = 0.2\nz1 = 2.2\nz2 = 1.9\n[reference]\nz1 = 2.0\nz2 = 2.0\n\
         [position_loop]\n{extra}\n\
         [[runs]]\nlabel = \"lqr\"\ncontroller = {{ type = \"lqr\", q = 1.0, r = 0.004, saturate = false }}\n"
    )
}

#[test]
fn the_scenario_section_runs_and_writes_the_offsets() {
    let sc = colift::scenario::parse("loop.toml", &scenario("stiffness = 200.0\ndamping = 40.0"))
        .unwrap();
    let mut controllers = sc.controllers().unwrap();
    let mut w = colift::report::CsvWriter::with_columns(
        Vec::new(),
        sc.layout(),
        sc.ts,
        colift::report::TensionColumns::columns_of(&sc).unwrap(),
    )
    .unwrap();
    let mut watch = sc.tension_watch().unwrap().unwrap();
    let run = sc
        .run_observed(
            controllers[0].as_mut(),
            &mut [&mut w as &mut dyn colift::sim::Observer, &mut watch],
        )
        .unwrap();
    assert!(run.stopped.is_none(), "{:?}", run.stopped);
    assert_eq!(run.final_state.len(), 14);
    let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let n = header.len();
    assert_eq!(&header[n - 4..], ["T1", "T2", "y1", "y2"]);
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .skip(n - 4)
        .map(|c| c.parse().unwrap())
        .collect();
    // The offsets written are the plant's, and the drones did move off their abscissas.
    assert_eq!(last[2..], run.final_state[12..]);
    assert!(last[2].abs() > 1e-5, "{last:?}");
    let least = watch.summary().least().unwrap();
    assert!(least.value > 0.0, "{least:?}");
}

#[test]
fn bad_position_loop_values_are_located_errors() {
    for (extra, needle) in [
        ("stiffness = -5.0", "position_loop.stiffness"),
        ("stiffness = [200.0, 0.0]", "position_loop.stiffness[1]"),
        ("stiffness = 200.0\ndamping = -1.0", "position_loop.damping"),
        ("stiffness = 200.0\nstiff = 3.0", "unknown field"),
        ("stiffness = [200.0]", "position_loop.stiffness"),
    ] {
        let err = colift::scenario::parse("bad.toml", &scenario(extra)).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("bad.toml:"), "{msg}");
        assert!(msg.contains(needle), "{extra}: {msg}");
        let line: usize = msg.split(':').nth(1).unwrap().parse().unwrap();
        assert!(line >= 13, "{extra}: {msg}");
    }
    // Only on the multibody plants.
    let text = scenario("stiffness = 200.0").replace("plant = \"exact\"", "plant = \"discrete\"");
    let msg = colift::scenario::parse("bad.toml", &text)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("position_loop"), "{msg}");
    // A load cell reads the rigid rail's tension model: refused with a position loop.
    let text = format!(
        "{}[[sensor]]\nkind = \"tension\"\ndrone = 1\nsigma = 0.5\n",
        scenario("stiffness = 200.0")
    );
    let msg = colift::scenario::parse("bad.toml", &text)
        .unwrap_err()
        .to_string();
    assert!(msg.starts_with("bad.toml:"), "{msg}");
    assert!(msg.contains("sensor[0].kind"), "{msg}");
    assert!(msg.contains("position_loop"), "{msg}");
}

#[test]
fn a_campaign_may_draw_the_loops_stiffness_and_damping() {
    use colift::scenario::{Distribution, PerDrone, Uncertainty};
    let text = scenario("stiffness = 200.0\ndamping = 40.0");
    // In the file: a distribution in place of the number, checked and located like any.
    let drawn = text.replace(
        "stiffness = 200.0",
        "stiffness = { dist = \"uniform\", low = 150.0, high = 250.0 }",
    );
    let parsed = colift::scenario::parse_uncertain(
        "loop.toml",
        &drawn,
        &colift::scenario::WorkLimits::default(),
    );
    let mut sc = colift::scenario::parse("loop.toml", &text).unwrap();
    let u = Uncertainty::from_keys(&[
        (
            "position_loop.stiffness[1]",
            Distribution::Uniform {
                low: 100.0,
                high: 300.0,
            },
        ),
        (
            "position_loop.damping",
            Distribution::Uniform {
                low: 10.0,
                high: 50.0,
            },
        ),
    ])
    .unwrap();
    u.apply(&mut sc, &[120.0, 25.0]).unwrap();
    let spec = sc.position_loop.as_ref().unwrap();
    assert_eq!(spec.stiffness, PerDrone::Each(vec![200.0, 120.0]));
    assert_eq!(spec.damping, PerDrone::All(25.0));
    sc.validate().unwrap();
    // Drawn into a scenario without the section: named.
    let mut bare = colift::scenario::builtin("fig5").unwrap();
    let e = u.apply(&mut bare, &[120.0, 25.0]).unwrap_err();
    assert!(e.contains("position_loop"), "{e}");
    // The file form parses to the nominal value (the uniform's mean), the draw recorded.
    let (nominal, unc) = parsed.unwrap();
    let s = nominal.position_loop.unwrap();
    assert_eq!(s.stiffness, PerDrone::All(200.0));
    assert_eq!(unc.nominal(), vec![200.0]);
}
