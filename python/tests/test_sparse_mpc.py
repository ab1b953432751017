"""The sparse MPC (Riccati interior point) from Python: built by the dense MPC's builder,
its first input equals the dense MPC's on every fig5 state, typed status, dense-only
settings refused by name."""

from __future__ import annotations

import numpy as np
import pytest

import colift

STATUSES = {"solved", "max_iterations", "infeasible", "numerical_error", "bad_input"}


@pytest.fixture(scope="module")
def fig5_mpc_run():
    return colift.simulate("fig5")["mpc"]


def study_builder(horizon: int = 12) -> colift.MpcBuilder:
    sys = colift.c2d(colift.paper_linear(), 0.2)
    return (
        colift.MpcBuilder(sys, horizon)
        .weights(np.eye(10), 0.004 * np.eye(2))
        .input_bounds([-35.0, -35.0], [30.0, 30.0])
        .state_bound(5, -1.0, 1.0, l1=100.0)
    )


def test_first_input_equals_the_dense_mpc_on_fig5_states(fig5_mpc_run):
    """The 250 states of the fig5 MPC run, in run order (the warm starts as in the run):
    the sparse and the dense MPC solve the same problem, so their first inputs agree to
    1e-8 N (the interior point's tolerance is 1e-12 on relative residuals)."""
    run = fig5_mpc_run
    dense = colift.Mpc.study()
    sparse = colift.SparseMpc.study()
    worst = 0.0
    for j in range(len(run.t)):
        ud, di = dense.step(run.x[j], run.x_ref[j])
        us, si = sparse.step(run.x[j], run.x_ref[j])
        assert di.status == "solved" and si.status == "solved", (j, si)
        worst = max(worst, float(np.max(np.abs(ud - us))))
        assert np.max(np.abs(ud - us)) <= 1e-8, (j, ud, us)
        assert abs(di.predicted_violation - si.predicted_violation) <= 1e-7, j
    print(f"fig5, N = 12: worst |u_sparse - u_dense| = {worst:.2e} N")
    status, iterations, mu, residual = sparse.ipm_info()
    assert status == "solved" and iterations > 0 and residual <= 1e-9


def test_the_builder_gives_the_study_sparse_mpc_and_a_longer_horizon(fig5_mpc_run):
    run = fig5_mpc_run
    built = study_builder().build_sparse("mine")
    study = colift.SparseMpc.study()
    assert (built.label, built.horizon, built.n_states, built.n_inputs) == ("mine", 12, 10, 2)
    out = np.zeros(2)
    for j in range(30):
        a, _ = built.step(run.x[j], run.x_ref[j], out)
        b, _ = study.step(run.x[j], run.x_ref[j])
        assert a is out and np.array_equal(a, b), j
    inputs, states = built.plan()
    assert inputs.shape == (12, 2) and states.shape == (12, 10)
    # N = 50: the dense MPC's answer to 1e-8, as the Rust test
    # `sparse::fig5_qps_agree_with_dense_and_clarabel` holds it (the interior point's polish
    # on its active set; before it, fig5 state 3 stopped 2e-8 N away).
    dense = study_builder(50).build()
    sparse = study_builder(50).build_sparse()
    for j in range(0, 60, 3):
        ud, _ = dense.step(run.x[j], run.x_ref[j])
        us, info = sparse.step(run.x[j], run.x_ref[j])
        assert info.status == "solved"
        assert np.max(np.abs(ud - us)) <= 1e-8, (j, ud, us)


def test_status_is_typed_and_an_infeasible_hard_bound_says_so():
    sys = colift.c2d(colift.paper_linear(), 0.2)
    mpc = (
        colift.MpcBuilder(sys, 12)
        .weights(np.eye(10), 0.004 * np.eye(2))
        .input_bounds([-35.0, -35.0], [30.0, 30.0])
        .state_bound(5, -0.05, 0.05)  # hard, and the ball starts far outside and fast
        .build_sparse()
    )
    x = np.zeros(10)
    x[5], x[0] = 0.9, 2.0
    u, info = mpc.step(x, np.zeros(10))
    assert info.status in STATUSES
    assert info.status != "solved" and not info.solved
    assert np.all(u >= -35.0 - 1e-12) and np.all(u <= 30.0 + 1e-12)


def test_dense_only_settings_and_bad_input_raise_the_documented_error():
    sys = colift.c2d(colift.paper_linear(), 0.2)
    with pytest.raises(colift.ColiftValueError) as e:
        study_builder().rate_weight(np.eye(2)).build_sparse()
    assert e.value.key == "rate_weight" and "weights" in e.value.allowed
    with pytest.raises(colift.ColiftValueError) as e:
        study_builder().rate_bound(0, -1.0, 1.0).build_sparse()
    assert e.value.key == "rate_bound"
    with pytest.raises(colift.ColiftValueError) as e:
        study_builder().terminal(np.eye(10)).build_sparse()
    assert e.value.key == "terminal"
    q = np.eye(10)
    q[0, 1] = q[1, 0] = 0.1
    with pytest.raises(colift.ColiftValueError) as e:
        colift.MpcBuilder(sys, 12).weights(q, np.eye(2)).build_sparse()
    assert e.value.key == "Q"
    mpc = colift.SparseMpc.study()
    with pytest.raises(colift.ColiftValueError) as e:
        mpc.step(np.zeros(9), np.zeros(10))
    assert e.value.key == "x"
    x = np.zeros(10)
    x[3] = np.nan
    with pytest.raises(colift.ColiftValueError) as e:
        mpc.step(x, np.zeros(10))
    assert e.value.key == "x" and e.value.allowed == "finite numbers"


def test_output_reference_through_the_target():
    """With outputs `y = (x, z1, z2)`, tracking `y_ref` equals tracking the state target
    the dense MPC computes for it."""
    sys = colift.c2d(colift.paper_linear(), 0.2)
    C = np.zeros((2, 10))
    C[0, 6] = C[1, 7] = 1.0
    D = np.zeros((2, 2))
    dense = study_builder().outputs(C, D).build()
    sparse = study_builder().outputs(C, D).build_sparse()
    x = np.zeros(10)
    x[6], x[7] = 3.0, 2.5
    ud, _ = dense.step_with(x, u_prev=np.zeros(2), y_ref=[2.0, 2.0])
    us, info = sparse.step_with(x, y_ref=[2.0, 2.0])
    assert info.solved and np.max(np.abs(ud - us)) <= 1e-8
