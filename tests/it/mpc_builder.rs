//! The general MPC of `Mpc::builder`: every feature against an independent check — the
//! sparse problem (states and inputs as variables, dynamics as equalities) solved by
//! Clarabel, the LQR, closed forms — and every validation error naming its field.

use crate::support::condensed::{clarabel_settings, csc};
use crate::support::{clarabel_solve, Rng};
use clarabel::solver::{NonnegativeConeT, ZeroConeT};
use colift::control::{
    dare, dlqr, Controller, InputBounds, Mpc, MpcBuilder, MpcError, Reference, Softness,
    StateBound, StepParams, StepStatus, TerminalWeight,
};
use colift::lti::DiscreteSs;
use nalgebra::{DMatrix, DVector};

/// A random system with spectral radius about 1.1 (unstable) and outputs with `D != 0`.
fn random_system(rng: &mut Rng, nx: usize, nu: usize) -> DiscreteSs {
    let a = rng.matrix(nx, nx, 1.0);
    let rho = a
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    DiscreteSs::new(a * (1.1 / rho), rng.matrix(nx, nu, 1.0), 0.1).unwrap()
}

/// One bound of the sparse problem: `lower <= row' w + constant <= upper` over the sparse
/// variables `w`, hard or with a shared slack costing `l1 s + quadratic s^2`.
struct SparseRow {
    row: DVector<f64>,
    constant: f64,
    lower: f64,
    upper: f64,
    softness: Softness,
}

impl SparseRow {
    /// The row of a state, output or rate bound `bound` on `row' w + constant`.
    fn of(row: DVector<f64>, constant: f64, bound: &StateBound) -> Self {
        SparseRow {
            row,
            constant,
            lower: bound.lower,
            upper: bound.upper,
            softness: bound.softness,
        }
    }
}

/// The MPC problem written directly in states and inputs:
/// `w = [X_1..X_N, U_0..U_{N-1}, slacks]`, `X_{k+1} = A X_k + B U_k` as equalities.
struct Sparse<'a> {
    sys: &'a DiscreteSs,
    n: usize,
    q: DMatrix<f64>,
    r: DMatrix<f64>,
    qn: DMatrix<f64>,
    s: Option<DMatrix<f64>>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    input: InputBounds,
    state_bounds: Vec<StateBound>,
    output_bounds: Vec<StateBound>,
    rate_bounds: Vec<StateBound>,
}

impl Sparse<'_> {
    /// The optimal inputs `U_0..U_{N-1}` and states `X_1..X_N` by Clarabel.
    fn solve(&self, x0: &[f64], xr: &[f64], ur: &[f64], uprev: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (a, b) = (&self.sys.a, &self.sys.b);
        let (nx, nu, n) = (a.nrows(), b.ncols(), self.n);
        let xi = |k: usize, i: usize| (k - 1) * nx + i;
        let ui = |k: usize, j: usize| n * nx + k * nu + j;
        let nw0 = n * (nx + nu);
        let x0v = DVector::from_column_slice(x0);
        // Rows before slacks: each bound at each step.
        let mut rows: Vec<SparseRow> = vec![];
        let unit = |idx: usize| {
            let mut v = DVector::zeros(nw0);
            v[idx] = 1.0;
            v
        };
        for k in 0..n {
            for j in 0..nu {
                rows.push(SparseRow {
                    row: unit(ui(k, j)),
                    constant: 0.0,
                    lower: self.input.lower[j],
                    upper: self.input.upper[j],
                    softness: Softness::Hard,
                });
            }
        }
        for bnd in &self.state_bounds {
            for k in 1..=n {
                rows.push(SparseRow::of(unit(xi(k, bnd.index)), 0.0, bnd));
            }
        }
        for bnd in &self.output_bounds {
            let i = bnd.index;
            let first = usize::from(self.d.row(i).iter().all(|&v| v == 0.0));
            for k in first..n {
                let mut row = DVector::zeros(nw0);
                let mut constant = 0.0;
                for l in 0..nx {
                    if k == 0 {
                        constant += self.c[(i, l)] * x0[l];
                    } else {
                        row[xi(k, l)] += self.c[(i, l)];
                    }
                }
                for j in 0..nu {
                    row[ui(k, j)] += self.d[(i, j)];
                }
                rows.push(SparseRow::of(row, constant, bnd));
            }
        }
        for bnd in &self.rate_bounds {
            let j = bnd.index;
            for k in 0..n {
                let mut row = unit(ui(k, j));
                let constant = if k == 0 {
                    -uprev[j]
                } else {
                    row[ui(k - 1, j)] = -1.0;
                    0.0
                };
                rows.push(SparseRow::of(row, constant, bnd));
            }
        }
        let soft: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].softness != Softness::Hard)
            .collect();
        let nw = nw0 + soft.len();
        // Objective 1/2 w'Pw + q'w.
        let mut p = DMatrix::zeros(nw, nw);
        let mut q = DVector::zeros(nw);
        let xrv = DVector::from_column_slice(xr);
        for k in 1..=n {
            let qk = if k == n { &self.qn } else { &self.q };
            p.view_mut((xi(k, 0), xi(k, 0)), (nx, nx))
                .copy_from(&(qk * 2.0));
            q.rows_mut(xi(k, 0), nx).copy_from(&(qk * &xrv * -2.0));
        }
        let urv = DVector::from_column_slice(ur);
        for k in 0..n {
            p.view_mut((ui(k, 0), ui(k, 0)), (nu, nu))
                .copy_from(&(&self.r * 2.0));
            q.rows_mut(ui(k, 0), nu).copy_from(&(&self.r * &urv * -2.0));
        }
        if let Some(s) = &self.s {
            for k in 0..n {
                let (o, s2) = (ui(k, 0), s * 2.0);
                let block = p.view((o, o), (nu, nu)) + &s2;
                p.view_mut((o, o), (nu, nu)).copy_from(&block);
                if k == 0 {
                    let lin = q.rows(o, nu) - &s2 * DVector::from_column_slice(uprev);
                    q.rows_mut(o, nu).copy_from(&lin);
                } else {
                    let po = ui(k - 1, 0);
                    let prev = p.view((po, po), (nu, nu)) + &s2;
                    p.view_mut((po, po), (nu, nu)).copy_from(&prev);
                    let cross = p.view((po, o), (nu, nu)) - &s2;
                    p.view_mut((po, o), (nu, nu)).copy_from(&cross);
                    p.view_mut((o, po), (nu, nu)).copy_from(&cross.transpose());
                }
            }
        }
        // Equalities: X_1 - B U_0 = A x0, X_{k+1} - A X_k - B U_k = 0.
        let neq = n * nx;
        let mut aeq = DMatrix::zeros(neq, nw);
        let mut beq = DVector::zeros(neq);
        for k in 0..n {
            let r0 = k * nx;
            aeq.view_mut((r0, xi(k + 1, 0)), (nx, nx))
                .fill_with_identity();
            aeq.view_mut((r0, ui(k, 0)), (nx, nu)).copy_from(&-b);
            if k == 0 {
                beq.rows_mut(0, nx).copy_from(&(a * &x0v));
            } else {
                aeq.view_mut((r0, xi(k, 0)), (nx, nx)).copy_from(&-a);
            }
        }
        // Inequalities G w <= h.
        let mut g: Vec<DVector<f64>> = vec![];
        let mut h: Vec<f64> = vec![];
        for (i, row) in rows.iter().enumerate() {
            let slack = soft.iter().position(|&s| s == i).map(|t| nw0 + t);
            let mut full = DVector::zeros(nw);
            full.rows_mut(0, nw0).copy_from(&row.row);
            if let Some(t) = slack {
                full[t] = -1.0;
                let (w, rho) = match row.softness {
                    Softness::Soft { l1, quadratic } => (l1, quadratic),
                    Softness::Hard => unreachable!(),
                };
                q[t] = w;
                p[(t, t)] = 2.0 * rho;
                let mut nonneg = DVector::zeros(nw);
                nonneg[t] = -1.0;
                g.push(nonneg);
                h.push(0.0);
            }
            let mut lower = -full.clone();
            if let Some(t) = slack {
                lower[t] = -1.0;
            }
            if row.upper.is_finite() {
                g.push(full);
                h.push(row.upper - row.constant);
            }
            if row.lower.is_finite() {
                g.push(lower);
                h.push(row.constant - row.lower);
            }
        }
        let nin = g.len();
        let mut amat = DMatrix::zeros(neq + nin, nw);
        amat.view_mut((0, 0), (neq, nw)).copy_from(&aeq);
        for (i, gi) in g.iter().enumerate() {
            amat.row_mut(neq + i).copy_from(&gi.transpose());
        }
        let mut bvec = beq.as_slice().to_vec();
        bvec.extend(h);
        let w = clarabel_solve(
            &csc(&p, true),
            q.as_slice(),
            &csc(&amat, false),
            &bvec,
            &[ZeroConeT(neq), NonnegativeConeT(nin)],
            clarabel_settings(Some(1e-11)),
        );
        (w[n * nx..nw0].to_vec(), w[..n * nx].to_vec())
    }
}

fn max_gap(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Output, rate, one-sided state and input bounds (hard, L1, L1 + quadratic), full
/// weights and a rate weight, on random unstable systems: colift's whole plan equals the
/// sparse problem's solution by Clarabel.
#[test]
fn output_and_rate_bounds_match_the_sparse_problem() {
    let mut rng = Rng(2026);
    let (mut worst, mut active_outputs, mut active_rates) = (0.0f64, 0, 0);
    for case in 0..6 {
        let (nx, nu, ny, n) = (4, 2, 2, 8 + case);
        let sys = random_system(&mut rng, nx, nu);
        let (c, d) = (rng.matrix(ny, nx, 1.0), rng.matrix(ny, nu, 0.5));
        let (q, r, s) = (rng.spd(nx, 0.1), rng.spd(nu, 0.05), rng.spd(nu, 0.0) * 0.2);
        let qn = rng.spd(nx, 0.0);
        let soft = |l1, quadratic| Softness::Soft { l1, quadratic };
        let input = InputBounds {
            lower: vec![-2.0, f64::NEG_INFINITY],
            upper: vec![1.5, 2.0],
        };
        let state_bounds = vec![StateBound {
            index: 1,
            lower: -0.4,
            upper: f64::INFINITY,
            softness: soft(20.0, 0.0),
        }];
        let output_bounds = vec![
            StateBound {
                index: 0,
                lower: -0.3,
                upper: 0.3,
                softness: soft(5.0, 2.0),
            },
            StateBound {
                index: 1,
                lower: f64::NEG_INFINITY,
                upper: 0.25,
                softness: soft(8.0, 0.0),
            },
        ];
        let rate_bounds = vec![
            StateBound {
                index: 0,
                lower: -0.6,
                upper: 0.6,
                softness: Softness::Hard,
            },
            StateBound {
                index: 1,
                lower: -0.5,
                upper: 0.4,
                softness: soft(3.0, 1.0),
            },
        ];
        let mut builder = Mpc::builder(&sys, n)
            .weights(q.clone(), r.clone())
            .terminal(TerminalWeight::Given(qn.clone()))
            .rate_weight(s.clone())
            .outputs(c.clone(), d.clone())
            .input_bounds(input.clone());
        for b in &state_bounds {
            builder = builder.state_bound(*b);
        }
        for b in &output_bounds {
            builder = builder.output_bound(*b);
        }
        for b in &rate_bounds {
            builder = builder.rate_bound(*b);
        }
        let mut mpc = builder.build("general").unwrap();
        let sparse = Sparse {
            sys: &sys,
            n,
            q,
            r,
            qn,
            s: Some(s),
            c,
            d,
            input,
            state_bounds,
            output_bounds,
            rate_bounds,
        };
        for trial in 0..8 {
            let x0 = rng.vector(nx, 1.5);
            let xr = rng.vector(nx, 0.5);
            let ur = rng.vector(nu, 0.3);
            let uprev = vec![rng.sym(1.0), rng.sym(1.0)];
            let mut u = [0.0; 2];
            let info = mpc
                .step_with(
                    &StepParams {
                        x: &x0,
                        reference: Reference::State {
                            x: &xr,
                            u: Some(&ur),
                        },
                        u_prev: &uprev,
                    },
                    &mut u,
                )
                .unwrap();
            assert_eq!(info.status, StepStatus::Solved, "case {case} trial {trial}");
            let (want_u, want_x) = sparse.solve(&x0, &xr, &ur, &uprev);
            let plan = mpc.plan().unwrap();
            let gap = max_gap(plan.inputs, &want_u).max(max_gap(plan.states, &want_x));
            assert!(
                gap <= 1e-6,
                "case {case} trial {trial}: plan off by {gap:e}"
            );
            assert!(max_gap(&u, plan.input(0)) <= 1e-9);
            worst = worst.max(gap);
            active_rates += usize::from(
                want_u
                    .chunks(2)
                    .zip(std::iter::once(&uprev[..]).chain(want_u.chunks(2)))
                    .any(|(a, b)| (a[0] - b[0]).abs() >= 0.6 - 1e-6),
            );
            active_outputs += usize::from(info.predicted_violation > 1e-6);
        }
    }
    eprintln!("worst plan gap to Clarabel {worst:e}, {active_rates} with an active hard rate bound, {active_outputs} with a violated soft bound");
    assert!(
        active_rates > 5 && active_outputs > 5,
        "the bounds must be active"
    );
}

/// A given terminal weight equal to the Riccati `P`: the unconstrained MPC is the LQR
/// `U = -K (X - X_ref)` at any horizon.
#[test]
fn given_riccati_weight_gives_the_lqr_at_any_horizon() {
    let mut rng = Rng(5);
    let sys = random_system(&mut rng, 5, 2);
    let (q, r) = (rng.spd(5, 0.2), rng.spd(2, 0.1));
    let p = dare(&sys, &q, &r).unwrap().p;
    let k = dlqr(&sys, &q, &r).unwrap().k;
    for n in [1, 2, 7, 25, 60] {
        let mut mpc = Mpc::builder(&sys, n)
            .weights(q.clone(), r.clone())
            .terminal(TerminalWeight::Given(p.clone()))
            .build("p")
            .unwrap();
        for _ in 0..5 {
            // The LQR law tracks an equilibrium: for this A only the origin.
            let (x, xr) = (rng.vector(5, 2.0), vec![0.0; 5]);
            let mut u = [0.0; 2];
            assert_eq!(mpc.step(&x, &xr, &mut u).status, StepStatus::Solved);
            let e = DVector::from_vec(x.iter().zip(&xr).map(|(a, b)| a - b).collect());
            let want = -&k * e;
            let gap = max_gap(&u, want.as_slice());
            assert!(
                gap <= 1e-8 * want.amax().max(1.0),
                "N = {n}: {u:?} vs {want}"
            );
        }
    }
}

/// An output reference on a system with `D != 0`: the steady-state target is the closed
/// form `U_s = r / G(1)`, `X_s = (I - A)^-1 B U_s` with `G(1) = C (I - A)^-1 B + D`, and
/// the closed loop tracks `r` without offset.
#[test]
fn output_reference_is_tracked_without_offset() {
    let a = DMatrix::from_row_slice(2, 2, &[0.9, 0.2, 0.0, 0.7]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let (c, d) = (
        DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        DMatrix::from_row_slice(1, 1, &[0.5]),
    );
    let sys = DiscreteSs::new(a.clone(), b.clone(), 0.1).unwrap();
    let inv = (DMatrix::identity(2, 2) - &a).try_inverse().unwrap();
    let gain = (&c * &inv * &b + &d)[(0, 0)];
    let r = [1.3];
    let us = r[0] / gain;
    let xs = &inv * &b * us;
    let mut mpc = Mpc::builder(&sys, 15)
        .weights(
            DMatrix::identity(2, 2),
            DMatrix::from_row_slice(1, 1, &[0.1]),
        )
        .outputs(c.clone(), d.clone())
        .input_bounds(InputBounds {
            lower: vec![-5.0],
            upper: vec![5.0],
        })
        .rate_bound(StateBound {
            index: 0,
            lower: -0.3,
            upper: 0.3,
            softness: Softness::Hard,
        })
        .build("track")
        .unwrap();
    let (mut x_t, mut u_t) = ([0.0; 2], [0.0]);
    mpc.steady_state()
        .unwrap()
        .target(&r, &mut x_t, &mut u_t)
        .unwrap();
    assert!((u_t[0] - us).abs() <= 1e-12 && max_gap(&x_t, xs.as_slice()) <= 1e-12);
    let (mut x, mut u_prev) = (DVector::from_vec(vec![-1.0, 0.5]), vec![0.0]);
    let mut y = 0.0;
    for step in 0..200 {
        let mut u = [0.0];
        let info = mpc
            .step_with(
                &StepParams {
                    x: x.as_slice(),
                    reference: Reference::Output(&r),
                    u_prev: &u_prev,
                },
                &mut u,
            )
            .unwrap();
        assert_eq!(info.status, StepStatus::Solved);
        assert!(
            (u[0] - u_prev[0]).abs() <= 0.3 + 1e-9,
            "step {step}: rate bound"
        );
        y = (&c * &x)[0] + d[(0, 0)] * u[0];
        x = &a * &x + &b * u[0];
        u_prev = u.to_vec();
    }
    assert!((y - r[0]).abs() <= 1e-9, "output {y} vs reference {}", r[0]);
    assert!((u_prev[0] - us).abs() <= 1e-9);

    // Two outputs, one input: a reference off the reachable line has no steady state.
    let mut two = Mpc::builder(&sys, 5)
        .outputs(DMatrix::identity(2, 2), DMatrix::zeros(2, 1))
        .build("two")
        .unwrap();
    let mut u = [0.0];
    let e = two
        .step_with(
            &StepParams {
                x: &[0.0, 0.0],
                reference: Reference::Output(&[1.0, 5.0]),
                u_prev: &[0.0],
            },
            &mut u,
        )
        .unwrap_err();
    assert!(
        matches!(e, MpcError::NoTarget { residual, .. } if residual > 1e-3),
        "{e}"
    );
}

/// The double integrator `p' = v, v' = u` held over `Ts = 0.1`: `A = [1 Ts; 0 1]`,
/// `B = [Ts^2/2; Ts]`.
fn double_integrator() -> DiscreteSs {
    DiscreteSs::new(
        DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.0, 1.0]),
        DMatrix::from_row_slice(2, 1, &[0.005, 0.1]),
        0.1,
    )
    .unwrap()
}

/// One-sided bounds act on their finite side only: an input bounded above alone keeps
/// its upper bound over the whole plan and is free below.
#[test]
fn one_sided_bounds_act_on_their_finite_side() {
    let sys = double_integrator();
    let build = |upper: f64| {
        Mpc::builder(&sys, 20)
            .weights(
                DMatrix::identity(2, 2),
                DMatrix::from_row_slice(1, 1, &[0.01]),
            )
            .input_bounds(InputBounds {
                lower: vec![f64::NEG_INFINITY],
                upper: vec![upper],
            })
            .build("one-sided")
            .unwrap()
    };
    let (mut bounded, mut free) = (build(0.3), build(f64::INFINITY));
    let (mut ub, mut uf) = ([0.0], [0.0]);
    // Far below the reference: the free input is large and positive, the bounded one
    // takes its upper bound.
    bounded.step(&[-2.0, 0.0], &[0.0, 0.0], &mut ub);
    free.step(&[-2.0, 0.0], &[0.0, 0.0], &mut uf);
    assert!(uf[0] > 1.0 && (ub[0] - 0.3).abs() <= 1e-9, "{ub:?} {uf:?}");
    // Far above: a large negative input, far below the mirror of the upper bound, while
    // every planned input keeps the upper bound.
    bounded.reset();
    free.reset();
    bounded.step(&[2.0, 0.0], &[0.0, 0.0], &mut ub);
    free.step(&[2.0, 0.0], &[0.0, 0.0], &mut uf);
    assert!(uf[0] < -5.0 && ub[0] < -5.0, "{ub:?} {uf:?}");
    let plan = bounded.plan().unwrap();
    assert!(
        plan.inputs.iter().all(|&v| v <= 0.3 + 1e-9),
        "{:?}",
        plan.inputs
    );
    assert!(free.plan().unwrap().inputs.iter().any(|&v| v > 0.3 + 1e-3));
}

/// The plan follows the model: `X_{k+1} = A X_k + B U_k` from the measured state.
#[test]
fn plan_follows_the_dynamics() {
    let mut rng = Rng(9);
    let sys = random_system(&mut rng, 3, 1);
    let mut mpc = Mpc::builder(&sys, 10)
        .state_bound(StateBound {
            index: 0,
            lower: -0.2,
            upper: 0.2,
            softness: Softness::Soft {
                l1: 10.0,
                quadratic: 0.0,
            },
        })
        .build("plan")
        .unwrap();
    assert!(mpc.plan().is_none(), "no plan before a step");
    let x = [1.0, -0.5, 0.3];
    let mut u = [0.0];
    mpc.step(&x, &[0.0; 3], &mut u);
    let plan = mpc.plan().unwrap();
    let mut xk = DVector::from_column_slice(&x);
    for k in 0..10 {
        xk = &sys.a * &xk + &sys.b * plan.input(k)[0];
        assert!(max_gap(xk.as_slice(), plan.state(k + 1)) <= 1e-12);
    }
}

/// Pre-stabilization that cannot be designed is an error, never plain condensing in
/// silence; asked for explicitly, plain condensing works.
#[test]
fn failed_prestabilization_is_an_error() {
    let sys = DiscreteSs::new(
        DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        0.1,
    )
    .unwrap();
    let e = Mpc::builder(&sys, 5).build("x").unwrap_err();
    assert!(matches!(e, MpcError::Prestabilization(_)), "{e}");
    let mut plain = Mpc::builder(&sys, 5)
        .prestabilize(false)
        .build("x")
        .unwrap();
    let mut u = [0.0];
    assert_eq!(
        plain.step(&[0.1, 1.0], &[0.0, 0.0], &mut u).status,
        StepStatus::Solved
    );
}

fn names(e: MpcError, key: &str, value: &str) {
    let text = e.to_string();
    assert!(
        text.contains(key) && text.contains(value),
        "`{text}` must name `{key}` and `{value}`"
    );
}

#[test]
fn each_validation_error_names_its_field() {
    let sys = double_integrator();
    let b = || Mpc::builder(&sys, 10);
    let bound = |index, lower, upper, softness| StateBound {
        index,
        lower,
        upper,
        softness,
    };
    let soft = |l1| Softness::Soft { l1, quadratic: 0.0 };
    let err = |m: MpcBuilder| m.validate().unwrap_err();
    assert_eq!(err(Mpc::builder(&sys, 0)), MpcError::Horizon(0));
    let r = |v: f64| DMatrix::from_row_slice(1, 1, &[v]);
    for (q, r, key, value) in [
        (DMatrix::identity(3, 3), r(1.0), "q", "2 x 2"),
        (DMatrix::identity(2, 2), r(0.0), "`r`", "0"),
        (
            DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 0.0, 1.0]),
            r(1.0),
            "`q`",
            "not symmetric",
        ),
    ] {
        names(err(b().weights(q, r)), key, value);
    }
    names(
        err(b().terminal(TerminalWeight::Given(DMatrix::from_row_slice(
            2,
            2,
            &[1.0, 0.0, 0.0, -1.0],
        )))),
        "terminal",
        "-1",
    );
    names(
        err(b().rate_weight(DMatrix::from_row_slice(1, 1, &[-2.0]))),
        "rate_weight",
        "-2",
    );
    names(
        err(b().outputs(
            DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
            DMatrix::from_row_slice(1, 2, &[1.0, 1.0]),
        )),
        "outputs.d",
        "(1, 2)",
    );
    names(
        err(b().output_bound(bound(0, -1.0, 1.0, Softness::Hard))),
        "output_bounds[0].index",
        "outputs",
    );
    names(
        err(b().rate_bound(bound(3, -1.0, 1.0, Softness::Hard))),
        "rate_bounds[0].index",
        "3",
    );
    names(
        err(b().state_bound(bound(0, f64::NEG_INFINITY, f64::INFINITY, Softness::Hard))),
        "state_bounds[0]",
        "inf",
    );
    names(
        err(b().rate_bound(bound(0, -1.0, 1.0, soft(-4.0)))),
        "rate_bounds[0].l1",
        "-4",
    );
    names(
        err(b().state_bound(bound(0, 1.0, 0.5, soft(1.0)))),
        "state_bounds[0]",
        "0.5",
    );
    names(
        err(b().input_bounds(InputBounds {
            lower: vec![2.0],
            upper: vec![1.0],
        })),
        "input_bounds[0]",
        "2",
    );
    names(
        err(b().input_reference(vec![0.0, 1.0])),
        "input_reference",
        "1 finite",
    );
    let mut qp = colift::qp::QpSettings::default();
    qp.tolerance = -1.0;
    names(err(b().qp(qp)), "qp.tolerance", "-1");
    let mut qp = colift::qp::QpSettings::default();
    qp.max_iterations = 0;
    names(err(b().qp(qp)), "qp.max_iterations", "0");
    // Step arguments.
    let mut m = b().build("m").unwrap();
    let mut u = [0.0];
    let step = |m: &mut Mpc, x: &[f64], reference, u_prev: &[f64], u: &mut [f64]| {
        m.step_with(
            &StepParams {
                x,
                reference,
                u_prev,
            },
            u,
        )
        .unwrap_err()
    };
    let r = Reference::State {
        x: &[0.0, 0.0],
        u: None,
    };
    names(step(&mut m, &[0.0], r, &[0.0], &mut u), "`x`", "length 1");
    names(
        step(&mut m, &[0.0; 2], r, &[], &mut u),
        "u_prev",
        "length 0",
    );
    names(
        step(&mut m, &[0.0; 2], Reference::Output(&[1.0]), &[0.0], &mut u),
        "reference",
        "without outputs",
    );
}
