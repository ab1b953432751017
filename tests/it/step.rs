//! The step's storage and arithmetic: the paired storage of the dual Hessian (a quarter of
//! the dense `D`), and the LQR step's fixed-size paths against the plain sums bit for bit.

use colift::control::{Controller, InputBounds, Mpc, MpcSettings, StepStatus};
use colift::lti::c2d;
use colift::model::{paper_linear, Params, StateLayout};

fn mpc(horizon: usize) -> Mpc {
    let sys = c2d(&paper_linear(&Params::study()).unwrap(), 0.2).unwrap();
    let mut s = MpcSettings::study(StateLayout::new(2), 1.0);
    s.horizon = horizon;
    Mpc::new("mpc", &sys, &InputBounds::study(2), s).unwrap()
}

/// The fig5 dual Hessian's rows come in sign pairs, so the solver keeps its distinct block:
/// at N = 50 (300 rows) the whole solver's storage is below what the dense `D` alone took
/// (`300^2` doubles), and the factor's workspace is sized by the rank (100), not by `m`.
#[test]
fn the_dual_hessian_is_stored_as_its_distinct_block() {
    let m = 6 * 50;
    let bytes = mpc(50).solver_bytes();
    let dense = m * m * std::mem::size_of::<f64>();
    let want = dense / 4 + 100 * 100 * 8 + 64 * m * 8;
    assert!(
        bytes < want,
        "{bytes} bytes against {want} (dense D alone: {dense})"
    );
}

/// The LQR step (arrays for 6, 10, 14 and 18 states, slices otherwise) gives bit for bit
/// `u_i = -sum_j K_ij (x_j - r_j)` summed as `Iterator::sum` does, for every team size
/// and a size without an array path; a non-finite state or reference is `BadInput` with
/// `u = 0`.
#[test]
fn the_lqr_step_is_the_plain_sum_bit_for_bit() {
    use colift::control::LqrController;
    let mut rng = crate::support::Rng(17);
    for (n, m) in [(6, 1), (10, 2), (14, 3), (18, 4), (7, 2), (10, 3)] {
        let k = nalgebra::DMatrix::from_fn(m, n, |_, _| rng.range(-30.0, 30.0));
        let mut c = LqrController::new("lqr", &k, None);
        for _ in 0..20 {
            let x: Vec<f64> = (0..n).map(|_| rng.range(-5.0, 5.0)).collect();
            let r: Vec<f64> = (0..n).map(|_| rng.range(-5.0, 5.0)).collect();
            let mut u = vec![0.0; m];
            let info = c.step(&x, &r, &mut u);
            assert_eq!(info.status, StepStatus::Solved);
            for i in 0..m {
                let want = -(0..n).map(|j| k[(i, j)] * (x[j] - r[j])).sum::<f64>();
                assert_eq!(u[i].to_bits(), want.to_bits(), "n {n}, row {i}");
            }
        }
        let mut x = vec![0.0; n];
        x[n - 1] = f64::NAN;
        let mut u = vec![1.0; m];
        assert_eq!(
            c.step(&x, &vec![0.0; n], &mut u).status,
            StepStatus::BadInput
        );
        assert!(u.iter().all(|&v| v == 0.0));
        // An infinite reference in the first state (the four-at-a-time finiteness test's
        // first lane) is `BadInput` too.
        let mut r = vec![0.0; n];
        r[0] = f64::NEG_INFINITY;
        let mut u = vec![1.0; m];
        assert_eq!(
            c.step(&vec![0.0; n], &r, &mut u).status,
            StepStatus::BadInput
        );
        assert!(u.iter().all(|&v| v == 0.0));
    }
}
