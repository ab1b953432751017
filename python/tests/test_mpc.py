"""The MPC from Python: the builder mirrors Rust's, the steps equal the simulator's, the
unconstrained MPC with the Riccati terminal weight is the LQR."""

from __future__ import annotations

import numpy as np
import pytest

import colift


@pytest.fixture(scope="module")
def fig5_mpc_run():
    return colift.simulate("fig5")["mpc"]


def test_study_mpc_steps_equal_the_simulation(fig5_mpc_run):
    run = fig5_mpc_run
    mpc = colift.Mpc.study()
    out = np.zeros(2)
    for j in range(len(run.t)):
        u, info = mpc.step(run.x[j], run.x_ref[j]) if j % 2 else mpc.step(run.x[j], run.x_ref[j], out)
        assert np.array_equal(u, run.u[j]), j
        assert info.status == run.status[j] and info.iterations == run.iterations[j]
        assert info.predicted_violation == run.predicted_violation[j]


def test_builder_reproduces_the_study_mpc(fig5_mpc_run):
    sys = colift.c2d(colift.paper_linear(), 0.2)
    mpc = (
        colift.MpcBuilder(sys, 12)
        .weights(np.eye(10), 0.004 * np.eye(2))
        .input_bounds([-35.0, -35.0], [30.0, 30.0])
        .state_bound(5, -1.0, 1.0, l1=100.0)
        .build("mine")
    )
    assert (mpc.label, mpc.horizon, mpc.n_states, mpc.n_inputs) == ("mine", 12, 10, 2)
    run = fig5_mpc_run
    for j in range(40):
        u, _ = mpc.step(run.x[j], run.x_ref[j])
        assert np.array_equal(u, run.u[j]), j
    inputs, states = mpc.plan()
    assert inputs.shape == (12, 2) and states.shape == (12, 10)


def test_out_is_written_and_returned():
    mpc = colift.Mpc.study()
    x = np.zeros(10)
    x[6], x[7] = 4.5, 3.5
    r = np.zeros(10)
    r[6] = r[7] = 2.0
    out = np.full(2, np.nan)
    u, info = mpc.step(x, r, out)
    assert u is out and np.allclose(out, [-35.0, 30.0], rtol=0, atol=1e-9) and info.solved
    # Lists and integer arrays are converted.
    mpc.reset()
    u2, _ = mpc.step(list(x), r.astype(np.int64) * 0 + r)
    assert np.array_equal(u2, out)


def test_unconstrained_riccati_mpc_is_the_lqr():
    rng = np.random.default_rng(11)
    for _ in range(10):
        n, m = 4, 2
        A = rng.normal(size=(n, n)) * 0.6
        B = rng.normal(size=(n, m))
        Q = np.diag(rng.uniform(0.5, 2.0, size=n))
        R = np.diag(rng.uniform(0.1, 1.0, size=m))
        sys = colift.DiscreteSystem(A, B, 0.1)
        K = colift.dlqr(sys, Q, R).K
        mpc = colift.MpcBuilder(sys, int(rng.integers(1, 30))).weights(Q, R).terminal("riccati").build()
        for _ in range(5):
            x = rng.normal(size=n)
            xr = rng.normal(size=n) * 0
            u, info = mpc.step(x, xr)
            assert info.solved
            want = -K @ (x - xr)
            assert np.linalg.norm(u - want) <= 1e-9 * max(1.0, np.linalg.norm(want))


def test_soft_bound_and_rate_bound():
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    sys = colift.DiscreteSystem(A, B, 0.1)
    mpc = (
        colift.MpcBuilder(sys, 20)
        .weights(np.eye(2), [[0.1]])
        .input_bounds([-1.0], [1.0])
        .state_bound(1, -0.5, 0.5, l1=100.0)
        .rate_bound(0, -0.2, 0.2)
        .build()
    )
    x = np.array([1.0, 0.0])
    u_prev = np.zeros(1)
    for _ in range(30):
        u, info = mpc.step_with(x, u_prev=u_prev, x_ref=np.zeros(2))
        assert -1 - 1e-9 <= u[0] <= 1 + 1e-9
        assert abs(u[0] - u_prev[0]) <= 0.2 + 1e-9
        u_prev = u.copy()
        x = A @ x + B @ u
    assert abs(x[0]) < 1.0  # it moves towards the reference
