//! The DAREX collection (Abels and Benner; SLICOT routine BB02AD), every example at its
//! default parameters: solved to the accuracy stated beside it (against BB02AD's closed form
//! where it gives one, else by the residual, the closed-loop spectral radius and scipy's
//! solution) or refused with the typed error stated beside it.
//!
//! The data are in `darex/darex.json`, written by `darex/gen.py` from the numbers of
//! BB02AD.f and its data files (SLICOT-Reference), with scipy's `solve_discrete_are` answer.

use colift::control::{dare_cross, DareProblem, LqrError};
use colift::lti::DiscreteSs;
use nalgebra::DMatrix;
use serde::Deserialize;

#[derive(Deserialize)]
struct Collection {
    examples: Vec<Example>,
}

#[derive(Deserialize)]
struct Example {
    id: String,
    note: String,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    q: Vec<Vec<f64>>,
    r: Vec<Vec<f64>>,
    s: Option<Vec<Vec<f64>>>,
    x: Option<Vec<Vec<f64>>>,
    scipy: Option<Vec<Vec<f64>>>,
}

fn mat(rows: &[Vec<f64>]) -> DMatrix<f64> {
    let (m, n) = (rows.len(), rows.first().map_or(0, Vec::len));
    DMatrix::from_fn(m, n, |i, j| rows[i][j])
}

fn collection() -> Vec<Example> {
    serde_json::from_str::<Collection>(include_str!("darex/darex.json"))
        .unwrap()
        .examples
}

fn rel(p: &DMatrix<f64>, x: &DMatrix<f64>) -> f64 {
    (p - x).norm() / x.norm().max(f64::MIN_POSITIVE)
}

/// `||F(X)|| / (||Q|| + ||A'XA|| + ||(A'XB + S) K||)` for any `X` (independent of colift's).
fn residual(e: &Example, x: &DMatrix<f64>) -> f64 {
    let (a, b, q, r) = (mat(&e.a), mat(&e.b), mat(&e.q), mat(&e.r));
    let s =
        e.s.as_deref()
            .map_or(DMatrix::zeros(b.nrows(), b.ncols()), mat);
    let g = &r + b.transpose() * x * &b;
    let bxa = b.transpose() * x * &a + s.transpose();
    let k = g.lu().solve(&bxa).unwrap();
    let apa = a.transpose() * x * &a;
    let corr = bxa.transpose() * &k;
    (&apa - x - &corr + &q).norm() / (q.norm() + apa.norm() + corr.norm())
}

/// What each example must give.
enum Expect {
    /// Solved: relative error against BB02AD's closed form (where it gives one) and against
    /// scipy, both in the Frobenius norm; the residual is at most [`RESIDUAL`] everywhere.
    Solve { closed: Option<f64>, scipy: f64 },
    /// Refused: the only solutions leave `R + B'XB` indefinite (checked on scipy's).
    IndefiniteGain,
}

/// Relative residual reached on every solved example (measured at most 1.1e-13, on 1.13).
const RESIDUAL: f64 = 1e-12;

/// The documented accuracy of each example, about ten times what colift reaches (measured
/// with `cargo test --test it darex:: -- --nocapture`, which prints the table). Where
/// colift is closer to the closed form than scipy is (2.1, 2.5), the scipy bound is looser.
fn expect(id: &str) -> Expect {
    use Expect::*;
    match id {
        "1.1" | "1.3" | "2.3" | "2.4" | "4.1" => Solve {
            closed: Some(1e-14),
            scipy: 1e-11,
        },
        "1.2" | "1.4" => IndefiniteGain,
        "1.7" | "1.13" => Solve {
            closed: None,
            scipy: 1e-10,
        },
        "2.1" => Solve {
            closed: Some(1e-11),
            scipy: 1e-8,
        },
        "2.5" => Solve {
            closed: Some(1e-8),
            scipy: 1e-6,
        },
        _ => Solve {
            closed: None,
            scipy: 1e-12,
        },
    }
}

#[test]
fn darex_collection() {
    let all = collection();
    assert_eq!(all.len(), 19, "13 + 5 + 1 examples of BB02AD");
    println!("id    result        residual   1-rho      vs closed  vs scipy   note");
    for e in all {
        let sys = DiscreteSs::new(mat(&e.a), mat(&e.b), 1.0).unwrap();
        let (q, r) = (mat(&e.q), mat(&e.r));
        let s = e.s.as_deref().map(mat);
        let res = dare_cross(DareProblem {
            sys: &sys,
            q: &q,
            r: &r,
            s: s.as_ref(),
        });
        let scipy = mat(e.scipy.as_deref().expect("scipy solved every example"));
        match (expect(&e.id), res) {
            (Expect::Solve { closed, scipy: tol }, Ok(d)) => {
                let vs_closed = e.x.as_deref().map(|x| rel(&d.p, &mat(x)));
                let vs_scipy = rel(&d.p, &scipy);
                println!(
                    "{:5} solved        {:9.2e}  {:9.2e}  {:>9}  {:9.2e}  {}",
                    e.id,
                    d.residual,
                    1.0 - d.spectral_radius,
                    vs_closed.map_or("-".into(), |v| format!("{v:.2e}")),
                    vs_scipy,
                    e.note
                );
                assert!(
                    d.residual <= RESIDUAL,
                    "{}: residual {:e}",
                    e.id,
                    d.residual
                );
                assert!(
                    residual(&e, &d.p) <= RESIDUAL,
                    "{}: independent residual",
                    e.id
                );
                assert!(d.spectral_radius < 1.0, "{}", e.id);
                assert!(vs_scipy <= tol, "{}: {vs_scipy:e} from scipy", e.id);
                if let Some(tol) = closed {
                    let v = vs_closed.expect("a closed form");
                    assert!(v <= tol, "{}: {v:e} from the closed form", e.id);
                }
            }
            (Expect::IndefiniteGain, Err(err)) => {
                println!("{:5} {err:?}   {}", e.id, e.note);
                assert_eq!(err, LqrError::SingularGain, "{}", e.id);
                // scipy's answer solves the equation but is not admissible: R + B'XB < 0.
                assert!(residual(&e, &scipy) <= 1e-12, "{}", e.id);
                let b = mat(&e.b);
                let g = &r + b.transpose() * &scipy * &b;
                assert!(g.symmetric_eigenvalues().min() < 0.0, "{}", e.id);
            }
            (_, res) => panic!("{}: unexpected {:?}", e.id, res.map(|d| d.residual)),
        }
    }
}

/// BB02AD states X = diag(1e5, 1e3, 0) for example 1.4; with its data that X leaves the
/// residual 9.9 in entry (3, 3): the solution is diag(1e5, 1e3, -9.9) (scipy agrees), whose
/// R + B'XB = diag(1e5, -8.9) is indefinite, so colift refuses the example.
#[test]
fn darex_1_4_stated_solution_does_not_solve_the_equation() {
    let e = collection().into_iter().find(|e| e.id == "1.4").unwrap();
    let x = mat(e.x.as_deref().unwrap());
    assert!(residual(&e, &x) > 1e-6);
    let mut fixed = x.clone();
    fixed[(2, 2)] = -9.9;
    assert!(residual(&e, &fixed) <= 1e-15);
}
