//! The set-up at scale: the pre-stabilizing LQR's `dare` on teams of 4, 8 and 16 drones
//! (above 10 states its Newton polish solves the Stein equation by Smith's doubling instead of
//! the Kronecker form), checked against facts that need no other solver: the Riccati residual,
//! the closed loop's spectral radius, and the simulated closed-loop cost `x0' P x0`. And the
//! structured set-up of long horizons (the dual Hessian handed over as its distinct block, the
//! plan solved with the Hessian's factor) against an independent dense solve; and the implicit
//! dual Hessian of long horizons (columns on demand) against the stored one, and its memory.

use colift::control::{dare, riccati_residual};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{Ball, Multibody, Params, StateLayout, Variant};
use nalgebra::{DMatrix, DVector};

/// The exact model's linearization of `n` drones at 0.2 s, and the study's weights
/// (`Q = I`, `R = 0.004 I`, as [`colift::control::MpcSettings::study`]).
fn team(n: usize) -> (DiscreteSs, DMatrix<f64>, DMatrix<f64>) {
    let mut p = Params::study();
    p.m_drones = vec![10.0; n];
    let full = Multibody::new(&p, Variant::Exact, Ball::Sliding)
        .unwrap()
        .linearize()
        .unwrap()
        .full;
    let sys = c2d(&full, 0.2).unwrap();
    let nx = StateLayout::new(n).n_states();
    assert_eq!(sys.n_states(), nx);
    (
        sys,
        DMatrix::identity(nx, nx),
        DMatrix::identity(n, n) * 0.004,
    )
}

/// `dare` at 4, 8 and 16 drones (18, 34, 66 states): the relative residual of the Riccati
/// equation, computed here independently, at most 1e-9; `A - BK` stable (its powers vanish);
/// and the closed loop's cost from a fixed start, summed by simulation until the
/// state has decayed below 1e-13 of its start, equals `x0' P x0` to 1e-9 relative (the
/// stabilizing solution is the cost-to-go of its own gain).
#[test]
fn team_dare_solves_the_riccati_equation_and_is_the_cost_to_go() {
    for n in [4, 8, 16] {
        let (sys, q, r) = team(n);
        let d = dare(&sys, &q, &r).unwrap();
        let (a, b) = (&sys.a, &sys.b);
        let g = &r + b.transpose() * &d.p * b;
        let bpa = b.transpose() * &d.p * a;
        let apa = a.transpose() * &d.p * a;
        let f = &apa - &d.p - bpa.transpose() * g.clone().lu().solve(&bpa).unwrap() + &q;
        let rel = f.norm() / (q.norm() + apa.norm() + d.p.norm());
        assert!(rel <= 1e-9, "{n} drones: residual {rel:e}");
        assert!(riccati_residual(&sys, &q, &r, &d.p) <= 1e-9);
        assert!(d.residual <= 1e-9, "{n} drones: {:e}", d.residual);
        // The gain is the one of P.
        let k = g.lu().solve(&bpa).unwrap();
        assert!((&k - &d.k).norm() <= 1e-9 * k.norm(), "{n} drones: gain");
        let acl = a - b * &d.k;
        let rho = d.spectral_radius;
        assert!(rho < 1.0, "{n} drones: spectral radius {rho}");
        // Independently of the eigenvalue routine: `||A_cl^(2^j)||` falls below 1e-6 within 40
        // squarings (a spectral radius at or above 1 keeps it from 0).
        let mut pow = acl.clone();
        let mut squarings = 0;
        while pow.norm() > 1e-6 {
            pow = &pow * &pow;
            squarings += 1;
            assert!(squarings <= 40, "{n} drones: A - BK is not stable");
        }
        // Closed-loop cost of a start that excites every state.
        let nx = sys.n_states();
        let x0 = DVector::from_fn(nx, |i, _| 0.3 + 0.1 * ((i * 7) % 5) as f64 - 0.2);
        let (mut x, mut cost) = (x0.clone(), 0.0);
        let mut steps = 0;
        while x.norm() > 1e-13 * x0.norm() {
            let u = -&d.k * &x;
            cost += x.dot(&(&q * &x)) + u.dot(&(&r * &u));
            x = &acl * &x;
            steps += 1;
            assert!(steps < 200_000, "{n} drones: the closed loop did not decay");
        }
        let want = x0.dot(&(&d.p * &x0));
        assert!(
            (cost - want).abs() <= 1e-9 * want,
            "{n} drones: simulated cost {cost} against x0'Px0 {want}"
        );
        println!(
            "{n} drones ({nx} states): residual {:.1e}, rho {rho:.6}, cost {cost:.6e} vs {want:.6e} \
             in {steps} steps, {} iterations",
            d.residual, d.iterations
        );
    }
}

/// The structured set-up (from N = 40) on fig5 at N = 60, from states that make the soft
/// ball bound active: the plan, which the structured path solves with the Hessian's factor
/// when it is asked for, is the minimizer `v = -H^-1 (f + G' lambda)` that nalgebra's dense
/// Cholesky of the condensed `H` gives for the same multipliers (`Mpc::last_solution`), to
/// 1e-9 relative; the step's input (formed from the factor's trailing block) is the plan's
/// first; the solver keeps the dual Hessian as its distinct block of sign pairs (a quarter
/// of the dense `(6N)^2`); and neither the step nor the plan allocates.
#[test]
fn structured_plan_is_the_dense_minimizer_and_allocates_nothing() {
    use colift::control::{dlqr, Controller, InputBounds, Mpc, MpcSettings};
    use colift::model::{paper_linear, Quantity};
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let layout = StateLayout::new(2);
    let n = 60;
    let mut s = MpcSettings::study(layout, 1.0);
    s.horizon = n;
    let k = dlqr(
        &sys,
        &DMatrix::from_diagonal(&DVector::from_vec(s.q.clone())),
        &DMatrix::from_diagonal(&DVector::from_vec(s.r.clone())),
    )
    .unwrap()
    .k;
    let mut mpc = Mpc::new("mpc", &sys, &InputBounds::study(2), s).unwrap();
    let (nx, nu) = (10, 2);
    let m = 6 * n;
    let dense_d = m * m * 8;
    // The distinct block is a quarter of the dense D; the factor's workspace and the work
    // vectors come on top, and a dense D alone would be all of `dense_d`.
    let bytes = mpc.solver_bytes();
    assert!(
        (dense_d / 4..dense_d / 2).contains(&bytes),
        "solver {bytes} bytes against a dense D of {dense_d}"
    );
    let (ball, ball_rate) = (
        layout.position(Quantity::BallPosition),
        layout.rate(Quantity::BallPosition),
    );
    let mut active = 0;
    for (b, v, z) in [(0.3, 0.0, 0.5), (0.8, 0.6, -0.3), (-0.9, -0.8, 1.0)] {
        let mut x = vec![0.0; nx];
        x[ball] = b;
        x[ball_rate] = v;
        x[layout.position(Quantity::Altitude(0))] = z;
        x[layout.position(Quantity::Altitude(1))] = -0.5 * z;
        let x_ref = vec![0.0; nx];
        let mut u = [0.0; 2];
        let (mut inputs, mut states) = (vec![], vec![]);
        let allocations = crate::alloc::count(|| {
            mpc.step(&x, &x_ref, &mut u);
            let plan = mpc.plan().expect("solved");
            std::hint::black_box(plan.inputs[0]);
        });
        assert_eq!(allocations, 0, "the step and the plan allocated");
        let plan = mpc.plan().unwrap();
        inputs.extend_from_slice(plan.inputs);
        states.extend_from_slice(plan.states);
        for j in 0..nu {
            assert!(
                (inputs[j] - u[j]).abs() <= 1e-9 * u[j].abs().max(1.0),
                "U_0 {u:?} against the plan's {:?}",
                &inputs[..nu]
            );
        }
        // v_k = U_k + K (X_k - X_ref), X_0 = x.
        let v: Vec<f64> = (0..n)
            .flat_map(|step| {
                let xk = DVector::from_column_slice(if step == 0 {
                    &x
                } else {
                    &states[(step - 1) * nx..step * nx]
                });
                let kx = &k * (xk - DVector::from_column_slice(&x_ref));
                (0..nu)
                    .map(|j| inputs[step * nu + j] + kx[j])
                    .collect::<Vec<_>>()
            })
            .collect();
        let (z, lambda) = mpc.last_solution(&x, &x_ref);
        active += usize::from(lambda.iter().any(|&l| l != 0.0));
        let scale = z.amax().max(1.0);
        let diff = (0..n * nu).fold(0.0f64, |d, i| d.max((v[i] - z[i]).abs()));
        println!(
            "N = {n}, ball {b}: plan against the dense minimizer {:.1e}",
            diff / scale
        );
        assert!(
            diff <= 1e-9 * scale,
            "plan {diff:e} off the dense minimizer"
        );
    }
    assert!(active >= 1, "no state made the ball bound active");
}

/// The fig5 MPC at horizon `n` with the dual Hessian kept as `storage`.
fn fig5_with(n: usize, storage: colift::control::DualStorage) -> colift::control::Mpc {
    use colift::control::{InputBounds, MpcSettings};
    use colift::model::paper_linear;
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
    s.horizon = n;
    s.builder(&sys, &InputBounds::study(2))
        .dual_hessian(storage)
        .build("mpc")
        .unwrap()
}

/// The implicit dual Hessian (columns formed from the plan's factor when a row enters, 4
/// cached so that columns are dropped and formed again) in the fig5 closed loop at N = 100
/// and 200 on the linear plant, from the ball at 0.9 m moving out at 0.8 m/s (the soft
/// ball bound active on the first steps): every step's `U_0` within 1e-8 N of the stored
/// block's (the same states fed to both), the implicit solution's KKT residuals below 1e-9,
/// and no step allocates (the columns go to slots allocated at set-up).
#[test]
fn implicit_dual_hessian_steps_as_the_stored_and_allocates_nothing() {
    use colift::control::{Controller, DualStorage};
    use colift::model::{paper_linear, Quantity};
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let layout = StateLayout::new(2);
    for n in [100, 200] {
        let mut stored = fig5_with(n, DualStorage::Stored);
        let mut implicit = fig5_with(n, DualStorage::Implicit { slots: 4 });
        let mut x = DVector::zeros(10);
        x[layout.position(Quantity::BallPosition)] = 0.9;
        x[layout.rate(Quantity::BallPosition)] = 0.8;
        x[layout.position(Quantity::Altitude(0))] = 0.5;
        x[layout.position(Quantity::Altitude(1))] = -0.5;
        let r = vec![0.0; 10];
        let (mut us, mut ui) = ([0.0; 2], [0.0; 2]);
        let (mut du, mut kkt, mut active): (f64, f64, usize) = (0.0, 0.0, 0);
        for _ in 0..20 {
            stored.step(x.as_slice(), &r, &mut us);
            let allocations = crate::alloc::count(|| {
                implicit.step(x.as_slice(), &r, &mut ui);
            });
            assert_eq!(allocations, 0, "N = {n}: the implicit step allocated");
            du = du.max((us[0] - ui[0]).abs().max((us[1] - ui[1]).abs()));
            let (z, l) = implicit.last_solution(x.as_slice(), &r);
            active += usize::from(l.iter().any(|&v| v != 0.0));
            kkt = kkt.max(implicit.qp(x.as_slice(), &r).kkt(&z, &l).max());
            x = &sys.a * &x + &sys.b * DVector::from_column_slice(&us);
        }
        println!(
            "N = {n}: |U_0 implicit - stored| {du:.1e} N, KKT {kkt:.1e}, {active} steps active"
        );
        assert!(
            active >= 3,
            "N = {n}: the ball bound was active on {active} steps"
        );
        assert!(du <= 1e-8, "N = {n}: U_0 {du:e} N off the stored path's");
        assert!(kkt <= 1e-9, "N = {n}: KKT {kkt:e}");
    }
}

/// The implicit dual Hessian's memory grows linearly in the horizon: at N = 50, 100, 200
/// and 400 (fig5, 32 cached columns) it is below `900 N` bytes (`(32 + 3) 3N` doubles of
/// cached columns, work and a combination's buffers, the `3N` diagonal and the slot indices:
/// about `870 N`), and
/// from N = 200 on below a fifteenth of the distinct block `(3N)^2 * 8` that the stored
/// path keeps (2.88 MB at N = 200); the default stays the stored block.
#[test]
fn implicit_dual_hessian_memory_grows_linearly() {
    use colift::control::DualStorage;
    assert_eq!(DualStorage::default(), DualStorage::Stored);
    let implicit = DualStorage::IMPLICIT;
    for n in [50, 100, 200, 400] {
        let m = fig5_with(n, implicit);
        let (bytes, block) = (m.dual_hessian_bytes(), (3 * n) * (3 * n) * 8);
        println!(
            "N = {n}: implicit D {bytes} B ({:.0} N), solver {} B, stored block {block} B",
            bytes as f64 / n as f64,
            m.solver_bytes()
        );
        assert!(bytes <= 900 * n, "N = {n}: {bytes} B");
        assert!(n < 200 || 15 * bytes < block, "N = {n}: {bytes} of {block}");
    }
}
