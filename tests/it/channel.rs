//! The team prediction through its channel (`ChannelPrediction`): the structure of the team
//! models (block diagonal plus a channel of 8 whatever the team size), the per-drone
//! products against the dense `TeamPrediction`, the refusal of a model without the
//! structure, and a probe of the work per drone against the team size.

use colift::control::distributed::{ChannelError, ChannelPrediction, TeamPrediction};
use colift::lti::{c2d, DiscreteSs};
use colift::model::{Ball, Multibody, Params, Quantity, StateLayout, Variant, CONSTRAINT_DECAY};
use colift::random::Stream;
use colift::scenario::team::TeamSpec;
use colift::Real;
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Instant;

/// The design model of the built-in `team-M` (the exact model's linearization, 0.2 s).
fn team(m: usize) -> DiscreteSs {
    let sc = TeamSpec::new(m).scenario().unwrap();
    sc.design(sc.ts).unwrap().discrete
}

/// The exact (or study's) model of `masses.len()` drones of those masses on the `team-M`
/// load, 0.2 s.
fn model(masses: &[Real], variant: Variant) -> DiscreteSs {
    let p = Params {
        m_drones: masses.to_vec(),
        ..TeamSpec::new(masses.len()).params()
    };
    let lin = Multibody::new(&p, variant, Ball::Sliding)
        .unwrap()
        .linearize()
        .unwrap();
    c2d(&lin.full, 0.2).unwrap()
}

/// Singular values of `a`, largest first.
fn singular_values(a: &DMatrix<Real>) -> Vec<Real> {
    let mut s: Vec<Real> = a
        .clone()
        .svd(false, false)
        .singular_values
        .iter()
        .copied()
        .collect();
    s.sort_by(|x, y| y.total_cmp(x));
    s
}

/// The constraint-decay block `Lambda = exp(Ts [[-2w, -w^2], [1, 0]]) (x) I` in the study's
/// state order `[q', q]`, computed on its own (not by the channel's fit).
fn decay_block(n: usize, ts: Real) -> DMatrix<Real> {
    let w = CONSTRAINT_DECAY;
    let (e, t) = ((-w * ts).exp(), ts);
    // exp of the critically damped pair: [[1 - w t, -w^2 t], [t, 1 + w t]] e^(-w t).
    let blk = [
        [(1.0 - w * t) * e, -w * w * t * e],
        [t * e, (1.0 + w * t) * e],
    ];
    let nq = n / 2;
    let mut l = DMatrix::zeros(n, n);
    for c in 0..nq {
        for (r2, row) in blk.iter().enumerate() {
            for (c2, &v) in row.iter().enumerate() {
                l[(r2 * nq + c, c2 * nq + c)] = v;
            }
        }
    }
    l
}

/// The team models have `A = Lambda + V D V'` with `Lambda` the constraint decay (the same
/// 2x2 block on every coordinate) and `A - Lambda`, `B` of rank 8 whatever the team size and
/// the drones' masses; the channel's own fit finds rank 8 with residuals at round-off.
#[test]
fn team_models_are_own_blocks_plus_a_channel_of_eight() {
    let cases: Vec<(String, DiscreteSs)> = vec![
        ("team-4".into(), team(4)),
        ("team-16".into(), team(16)),
        (
            "5 drones of 8 to 12 kg".into(),
            model(&[8.0, 9.0, 10.0, 11.0, 12.0], Variant::Exact),
        ),
    ];
    for (name, sys) in &cases {
        let n = sys.a.nrows();
        // Independent of the fit: the decay block and the SVD of what remains.
        let rest = &sys.a - decay_block(n, sys.ts);
        let s = singular_values(&rest);
        assert!(
            s[7] > 1e-4 * s[0] && s[8] < 1e-13 * s[0],
            "{name}: A - Lambda: sigma_8 / sigma_1 = {:.2e}, sigma_9 / sigma_1 = {:.2e}",
            s[7] / s[0],
            s[8] / s[0]
        );
        let sb = singular_values(&sys.b);
        let rank_b = sb.iter().filter(|&&v| v > 1e-13 * sb[0]).count();
        assert!(rank_b <= 8, "{name}: rank B = {rank_b}");
        // The channel's fit.
        let ch = ChannelPrediction::new(sys, 12, &vec![1.0; n]).unwrap();
        let f = ch.fit;
        assert_eq!(f.rank, 8, "{name}: {f:?}");
        assert!(
            f.a_residual < 1e-12 && f.b_residual < 1e-12 && f.commutation < 1e-12,
            "{name}: {f:?}"
        );
        assert!(
            f.smallest_kept > 1e-6 && f.invariance < 1e-12,
            "{name}: {f:?}"
        );
        // V spans A - Lambda's columns (the fit's V against the independent Lambda).
        let outside = &rest - &ch.v * (ch.v.transpose() * &rest);
        assert!(
            outside.amax() < 1e-12 * sys.a.amax(),
            "{name}: A - Lambda outside V: {:.2e}",
            outside.amax()
        );
    }
}

fn normals(st: &mut Stream, len: usize, scale: Real) -> Vec<Real> {
    (0..len).map(|_| scale * st.normal()).collect()
}

fn rel(a: &[Real], b: &[Real]) -> Real {
    let scale = b
        .iter()
        .fold(0.0 as Real, |s, v| s.max(v.abs()))
        .max(1e-300);
    a.iter()
        .zip(b)
        .fold(0.0 as Real, |s, (x, y)| s.max((x - y).abs()))
        / scale
}

/// Every per-drone product through the channel equals the dense prediction's to 1e-10
/// relative: the drone's own rows of `E` and the ball's, `Gamma_i' Q E`, `E' Q E`,
/// `Gamma_i' Q Gamma_i` and the ball rows of `Gamma_i`, on seeded random states,
/// references, plans and weights (stream `channel-test`) at 3, 4 and 16 drones.
#[test]
fn channel_products_equal_the_dense_prediction() {
    let nh = 12;
    for (trial, m) in [3usize, 4, 16].into_iter().enumerate() {
        let sys = team(m);
        let n = sys.a.nrows();
        let mut st = Stream::new(7, trial as u64, "channel-test");
        let q: Vec<Real> = (0..n).map(|_| 0.5 + st.uniform()).collect();
        let dense = TeamPrediction::new(&sys, nh);
        let ch = ChannelPrediction::new(&sys, nh, &q).unwrap();
        let r = ch.q;
        let x0 = normals(&mut st, n, 1.0);
        let x_ref = normals(&mut st, n, 1.0);
        let plans: Vec<Vec<Real>> = (0..m).map(|_| normals(&mut st, nh, 10.0)).collect();
        // Dense: E = Phi x0 - 1 (x) x_ref + sum_i Gamma_i U_i.
        let px = &dense.phi * nalgebra::DVector::from_column_slice(&x0);
        let mut e: Vec<Real> = (0..n * nh).map(|t| px[t] - x_ref[t % n]).collect();
        let mut tmp = vec![0.0; n * nh];
        for (i, u) in plans.iter().enumerate() {
            dense.apply(i, u, &mut tmp);
            for (a, b) in e.iter_mut().zip(&tmp) {
                *a += b;
            }
        }
        let qe: Vec<Real> = e.iter().enumerate().map(|(t, v)| q[t % n] * v).collect();
        let eqe: Real = e.iter().zip(&qe).map(|(a, b)| a * b).sum();
        // Channel: W and h summed over the drones, the load shared 1/M.
        let pick = |idx: &[usize], v: &[Real]| idx.iter().map(|&s| v[s]).collect::<Vec<Real>>();
        let load = pick(ch.load_states(), &x0);
        let load_ref = pick(ch.load_states(), &x_ref);
        let share: Vec<Real> = load.iter().map(|v| v / m as Real).collect();
        let (mut w, mut h) = (vec![0.0; r * nh], vec![0.0; r * nh]);
        let (mut c, mut hc) = (vec![0.0; r * nh], vec![0.0; r * nh]);
        let mut c0 = 0.0;
        for (i, u) in plans.iter().enumerate() {
            let own = pick(ch.own_states(i), &x0);
            let own_ref = pick(ch.own_states(i), &x_ref);
            ch.contribution(i, &own, &share, u, &mut c);
            c0 += ch.own_offset(i, &own, &own_ref, &mut hc);
            for t in 0..r * nh {
                w[t] += c[t];
                h[t] += hc[t];
            }
        }
        c0 += ch.load_offset(&load, &load_ref, &mut hc);
        for t in 0..r * nh {
            h[t] += hc[t];
        }
        let mut y = vec![0.0; r * nh];
        ch.weighted(&w, &h, &mut y);
        let ball = StateLayout::new(m).position(Quantity::BallPosition);
        let (mut g_d, mut g_c) = (vec![0.0; nh], vec![0.0; nh]);
        for i in 0..m {
            let idx = ch.own_states(i);
            let mut own_e = vec![0.0; 4 * nh];
            ch.own_error(i, &pick(idx, &x0), &pick(idx, &x_ref), &w, &mut own_e);
            let want: Vec<Real> = (0..nh)
                .flat_map(|k| idx.iter().map(move |&s| k * n + s))
                .map(|t| e[t])
                .collect();
            let err = rel(&own_e, &want);
            assert!(
                err < 1e-10,
                "M = {m}, drone {}: own rows of E off by {err:.2e}",
                i + 1
            );
            dense.apply_transpose(i, &qe, &mut g_d);
            ch.gradient(i, &y, &mut g_c);
            let err = rel(&g_c, &g_d);
            assert!(
                err < 1e-10,
                "M = {m}, drone {}: Gamma' Q E off by {err:.2e}",
                i + 1
            );
            let (gd, gc) = (dense.gram(i, &q), ch.gram(i));
            let err = (&gc - &gd).amax() / gd.amax();
            assert!(
                err < 1e-10,
                "M = {m}, drone {}: gram off by {err:.2e}",
                i + 1
            );
            let (bd, bc) = (dense.rows_of(i, ball), ch.rows_of(i, ball));
            // (Relative to the drone's Markov parameters: the middle drone of three does not
            // move the ball at all, by symmetry.)
            let err = (&bc - &bd).amax() / dense.markov[i].amax();
            assert!(
                err < 1e-10,
                "M = {m}, drone {}: ball rows off by {err:.2e}",
                i + 1
            );
        }
        let mut le = vec![0.0; 2 * nh];
        ch.load_error(&load, &load_ref, &w, &mut le);
        let want: Vec<Real> = (0..nh)
            .flat_map(|k| ch.load_states().iter().map(move |&s| k * n + s))
            .map(|t| e[t])
            .collect();
        let err = rel(&le, &want);
        assert!(err < 1e-10, "M = {m}: ball rows of E off by {err:.2e}");
        let err = (ch.cost(&w, &h, c0) - eqe).abs() / eqe;
        assert!(err < 1e-10, "M = {m}: E'QE off by {err:.2e}");
    }
}

/// A model whose drones are coupled outside the reachable subspace has no exact channel,
/// and `new` says which residual failed; bad arguments are named.
#[test]
fn a_model_without_the_structure_is_refused_and_bad_arguments_named() {
    let layout = StateLayout::new(2);
    let n = layout.n_states();
    let mut a = DMatrix::identity(n, n) * 0.5;
    let (z1, z2) = (
        layout.position(Quantity::Altitude(0)),
        layout.position(Quantity::Altitude(1)),
    );
    a[(z1, z2)] = 0.3;
    let mut b = DMatrix::zeros(n, 2);
    b[(layout.rate(Quantity::CableAngle(0)), 0)] = 1.0;
    b[(layout.rate(Quantity::CableAngle(1)), 1)] = 1.0;
    let sys = DiscreteSs::new(a, b, 0.2).unwrap();
    match ChannelPrediction::new(&sys, 12, &vec![1.0; n]) {
        Err(ChannelError::NotExact {
            rank, what, value, ..
        }) => {
            assert_eq!(rank, 2);
            assert!(what.contains("off-diagonal"), "{what}");
            assert!((value - 0.6).abs() < 1e-12, "{value}");
        }
        other => panic!("not refused: {other:?}"),
    }
    let good = team(3);
    let n3 = good.a.nrows();
    for (horizon, q_len, key) in [(0, n3, "horizon"), (501, n3, "horizon"), (12, n3 - 1, "q")] {
        match ChannelPrediction::new(&good, horizon, &vec![1.0; q_len]) {
            Err(ChannelError::Invalid { key: k, .. }) => assert_eq!(k, key),
            other => panic!("{key}: {other:?}"),
        }
    }
    let mut q = vec![1.0; n3];
    q[3] = Real::NAN;
    assert!(matches!(
        ChannelPrediction::new(&good, 12, &q),
        Err(ChannelError::Invalid { key, .. }) if key == "q"
    ));
}

/// The smallest modulus of the channel's eigenvalues, `eig(V' A V)`.
fn slowest_mode(sys: &DiscreteSs, ch: &ChannelPrediction) -> Real {
    let ar = ch.v.transpose() * &sys.a * &ch.v;
    ar.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(Real::INFINITY, Real::min)
}

/// One round's products of drone `i` through the dense prediction: `e_i = base + Gamma_i
/// U_i`, the team sum's share (one add of the message), `Q E` and `Gamma_i' Q E`.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn dense_round(
    p: &TeamPrediction,
    i: usize,
    u: &[Real],
    base: &[Real],
    q: &[Real],
    e: &mut [Real],
    total: &mut [Real],
    tmp: &mut [Real],
    g: &mut [Real],
) {
    p.apply(i, u, e);
    for ((x, b), t) in e.iter_mut().zip(base).zip(total.iter_mut()) {
        *x += b;
        *t += *x;
    }
    for ((t, x), w) in tmp.iter_mut().zip(total.iter()).zip(q.iter().cycle()) {
        *t = w * x;
    }
    p.apply_transpose(i, tmp, g);
}

/// The same round through the channel: `c_i`, the share of the sum, the drone's own and the
/// ball's rows of `E`, `y` and `Gamma_r,i' y`.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn channel_round(
    p: &ChannelPrediction,
    i: usize,
    own: &[Real],
    load: &[Real],
    own_ref: &[Real],
    u: &[Real],
    h: &[Real],
    c: &mut [Real],
    w: &mut [Real],
    own_e: &mut [Real],
    load_e: &mut [Real],
    y: &mut [Real],
    g: &mut [Real],
) {
    p.contribution(i, own, load, u, c);
    for (t, x) in w.iter_mut().zip(c.iter()) {
        *t += x;
    }
    p.own_error(i, own, own_ref, w, own_e);
    p.load_error(load, &own_ref[..2], w, load_e);
    p.weighted(w, h, y);
    p.gradient(i, y, g);
}

/// Probe (`cargo test --test it channel::probe_channel_work -- --ignored --nocapture`;
/// `CHANNEL_PROBE_M=4,8,16,32,64`, `CHANNEL_PROBE_REPS=2000`): the fit at each team size
/// (also the study's variant and drones of unequal mass), then one round of drone 1's
/// products through `TeamPrediction` and through the channel (N = 12): flops and wall time
/// per round (median of 7 batches; under callgrind, `bash benches/team_callgrind.sh
/// channel`, instructions).
#[test]
#[ignore]
fn probe_channel_work() {
    let ms: Vec<usize> = std::env::var("CHANNEL_PROBE_M")
        .unwrap_or_else(|_| "4,8,16,32,64".into())
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    let reps: usize = std::env::var("CHANNEL_PROBE_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    let nh = 12;
    println!("| model | n | q | smallest kept | largest dropped | refined | invariance | A residual | B residual | commutation | min abs eig A_r | build |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut systems = vec![];
    for &m in &ms {
        let t0 = Instant::now();
        let sys = team(m);
        let ch = ChannelPrediction::new(&sys, nh, &vec![1.0; sys.a.nrows()]).unwrap();
        let f = ch.fit;
        println!(
            "| team-{m} | {} | {} | {:.1e} | {:.1e} | {} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {:.3} | {:.2} s |",
            sys.a.nrows(),
            f.rank,
            f.smallest_kept,
            f.largest_dropped,
            f.refined,
            f.invariance,
            f.a_residual,
            f.b_residual,
            f.commutation,
            slowest_mode(&sys, &ch),
            t0.elapsed().as_secs_f64()
        );
        systems.push((m, sys, ch));
    }
    for (name, masses, variant) in [
        (
            "exact, 6 drones of 7 to 12 kg",
            vec![7.0, 8.0, 9.0, 10.0, 11.0, 12.0],
            Variant::Exact,
        ),
        ("study's variant, 4 drones", vec![10.0; 4], Variant::Paper),
        ("study's variant, 8 drones", vec![10.0; 8], Variant::Paper),
    ] {
        let sys = model(&masses, variant);
        match ChannelPrediction::new(&sys, nh, &vec![1.0; sys.a.nrows()]) {
            Ok(ch) => {
                let f = ch.fit;
                println!(
                    "| {name} | {} | {} | {:.1e} | {:.1e} | {} | {:.1e} | {:.1e} | {:.1e} | {:.1e} |",
                    sys.a.nrows(),
                    f.rank,
                    f.smallest_kept,
                    f.largest_dropped,
                    f.refined,
                    f.invariance,
                    f.a_residual,
                    f.b_residual,
                    f.commutation
                );
            }
            Err(e) => println!("| {name} | {} | {e} |", sys.a.nrows()),
        }
    }
    println!();
    println!("| drones | n | dense flops | channel flops | dense ns | channel ns | dense / channel (ns) |");
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for (m, sys, ch) in &systems {
        let (n, r) = (sys.a.nrows(), ch.q);
        let dense = TeamPrediction::new(sys, nh);
        let q = vec![1.0; n];
        let mut st = Stream::new(3, *m as u64, "channel-probe");
        let u = normals(&mut st, nh, 10.0);
        let base = normals(&mut st, n * nh, 1.0);
        let (mut e, mut total, mut tmp) = (vec![0.0; n * nh], vec![0.0; n * nh], vec![0.0; n * nh]);
        let mut g = vec![0.0; nh];
        let own = normals(&mut st, 4, 1.0);
        let load = normals(&mut st, 2, 1.0);
        let own_ref = normals(&mut st, 4, 1.0);
        let h = normals(&mut st, r * nh, 1.0);
        let (mut c, mut w, mut y) = (vec![0.0; r * nh], vec![0.0; r * nh], vec![0.0; r * nh]);
        let (mut own_e, mut load_e) = (vec![0.0; 4 * nh], vec![0.0; 2 * nh]);
        let time = |f: &mut dyn FnMut()| -> Real {
            let mut batches: Vec<Real> = (0..7)
                .map(|_| {
                    let t = Instant::now();
                    for _ in 0..reps {
                        f();
                    }
                    t.elapsed().as_nanos() as Real / reps as Real
                })
                .collect();
            batches.sort_by(|a, b| a.total_cmp(b));
            batches[3]
        };
        let td = time(&mut || {
            total.fill(0.0);
            dense_round(
                &dense,
                0,
                black_box(&u),
                &base,
                &q,
                &mut e,
                &mut total,
                &mut tmp,
                &mut g,
            );
            black_box(&g);
        });
        let tc = time(&mut || {
            w.fill(0.0);
            channel_round(
                ch,
                0,
                black_box(&own),
                &load,
                &own_ref,
                black_box(&u),
                &h,
                &mut c,
                &mut w,
                &mut own_e,
                &mut load_e,
                &mut y,
                &mut g,
            );
            black_box(&g);
        });
        // Multiply-adds: Gamma U and Gamma' v are N (N + 1) / 2 columns of the length each.
        let tri = nh * (nh + 1) / 2;
        let fd = 2 * n * tri + 3 * n * nh;
        let fc = 2 * r * tri + 6 * r * nh + r * nh + 6 * (4 + r) * nh + r * r * nh;
        println!(
            "| {m} | {n} | {fd} | {fc} | {td:.0} | {tc:.0} | {:.1} |",
            td / tc
        );
    }
}

/// The channel ADMM's stage prox ([`ChannelProx`]): `argmin W'Q_r W + 2 h'W + phi(l + v'W) +
/// sigma/2 (W - a)'P(W - a)` in closed form equals an independent solve of the same problem
/// by the project's QP solver (the ball's row `v'W` soft with `l1` and `rho_b`, bounds `-L - l
/// ..= L - l`) to 1e-7, and satisfies its optimality condition `H W - b + phi'(t) v = 0` off
/// the breakpoints, on 600 seeded random stages (stream `prox-test`) of the `team-4` channel
/// with `rho_ball` 1 and 30, three levels of `sigma`, `l1` from 1e-12 to 20: the upper and
/// lower pieces of the ball penalty, the middle and the breakpoints all occur.
#[test]
fn channel_prox_equals_an_independent_qp_solve_on_both_sides_of_the_breakpoints() {
    use colift::control::distributed::ChannelProx;
    use colift::qp::{QpProblem, QpSettings, QpStatus, RowSoftness};
    let m = 4;
    let sys = team(m);
    let n = sys.a.nrows();
    let ch = ChannelPrediction::new(&sys, 12, &vec![1.0; n]).unwrap();
    let r = ch.q;
    let ball = StateLayout::new(m).position(Quantity::BallPosition);
    let v: Vec<Real> = ch.v.row(ball).iter().copied().collect();
    let vv = nalgebra::DVector::from_column_slice(&v);
    let sigmas = [0.01, 0.25, 4.0];
    let big_l = 1.0;
    let mut seen = [0usize; 4]; // upper, lower, middle, on a breakpoint
    let mut worst: Real = 0.0;
    let mut trial = 0;
    for rho_ball in [1.0, 30.0] {
        for (l1, rb) in [(1e-12, 1000.0), (0.5, 1000.0), (20.0, 10.0)] {
            let prox = ChannelProx::new(&ch.qr, &v, rho_ball, &sigmas, big_l, l1, rb).unwrap();
            let p = DMatrix::from_column_slice(r, r, prox.metric());
            for (level, &sigma) in sigmas.iter().enumerate() {
                for _ in 0..34 {
                    trial += 1;
                    let mut st = Stream::new(5, trial, "prox-test");
                    let a = nalgebra::DVector::from_vec(normals(&mut st, r, 2.0));
                    let h = nalgebra::DVector::from_vec(normals(&mut st, r, 1.0));
                    let l = 4.0 * st.uniform() - 2.0;
                    let mut w = vec![0.0; r];
                    prox.solve(level, a.as_slice(), h.as_slice(), l, &mut w);
                    // The independent solve: 1/2 W'HW + (2h - sigma P a)'W + soft row.
                    let hm = &ch.qr * 2.0 + &p * sigma;
                    let f = &h * 2.0 - &p * &a * sigma;
                    let g = DMatrix::from_row_slice(1, r, &v);
                    let mut qp = QpProblem::new(
                        hm.clone(),
                        f.clone(),
                        g,
                        vec![-big_l - l],
                        vec![big_l - l],
                        vec![RowSoftness::Soft { l1, quadratic: rb }],
                        QpSettings::default(),
                    )
                    .unwrap();
                    let sol = qp.solve();
                    assert_eq!(sol.status(), QpStatus::Solved, "trial {trial}");
                    let z = sol.z()[..r].to_vec();
                    let err = rel(&w, &z).min(
                        w.iter()
                            .zip(&z)
                            .fold(0.0 as Real, |s, (x, y)| s.max((x - y).abs())),
                    );
                    worst = worst.max(err);
                    assert!(err < 1e-7, "trial {trial}: |W - W_qp| {err:e}");
                    let wv = nalgebra::DVector::from_column_slice(&w);
                    let x = l + vv.dot(&wv);
                    let grad = &hm * &wv + &f;
                    let (case, slope) = if x > big_l + 1e-12 {
                        (0, l1 + 2.0 * rb * (x - big_l))
                    } else if x < -big_l - 1e-12 {
                        (1, -l1 - 2.0 * rb * (-x - big_l))
                    } else if x.abs() < big_l - 1e-12 {
                        (2, 0.0)
                    } else {
                        (3, Real::NAN)
                    };
                    seen[case] += 1;
                    if case < 3 {
                        let res = (&grad + &vv * slope).amax() / (1.0 + f.amax());
                        assert!(res < 1e-10, "trial {trial} case {case}: residual {res:e}");
                    }
                }
            }
        }
    }
    eprintln!("prox: worst |W - W_qp| {worst:.1e}; upper, lower, middle, breakpoint: {seen:?}");
    assert!(seen.iter().all(|&c| c > 0), "{seen:?}");
}
