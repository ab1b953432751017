"""The estimators against python-control (dlqe, obsv) and scipy, and against a plain numpy
Kalman filter; the sensor sets' C and R; the documented errors."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import colift

control = pytest.importorskip("control")
scipy_linalg = pytest.importorskip("scipy.linalg")

RTOL = 1e-9


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.fixture(scope="module")
def sys5():
    return colift.c2d(colift.paper_linear(), 0.2)


def random_system(rng, n=10, m=2):
    """A random discrete system of a two-drone team's size, spectral radius 0.6-1.1."""
    a = rng.standard_normal((n, n))
    a *= rng.uniform(0.6, 1.1) / max(abs(np.linalg.eigvals(a)))
    b = rng.standard_normal((n, m))
    return colift.DiscreteSystem(a, b, 0.2)


def test_sensor_set_c_and_r():
    s = colift.SensorSet(2, {"altitude2": 0.02, "ball_camera": 0.01, "cable_angle1": 0.005, "climb_rate1": 0.1})
    names = colift.state_names(2)
    assert s.names == ["altitude2", "ball_camera", "cable_angle1", "climb_rate1"]
    C = s.C
    assert C.shape == (4, 10)
    read = [names[int(np.argmax(row))] for row in C]
    assert read == ["z2", "x", "phi1", "z1_dot"]
    assert C.sum() == 4
    np.testing.assert_array_equal(s.R, np.diag(np.array([0.02, 0.01, 0.005, 0.1]) ** 2))
    assert len(s) == 4 and s.n_drones == 2 and s.n_states == 10 and s.camera_carrier is None
    full = colift.SensorSet.full(2, camera_on=1)
    assert full.names == ["altitude1", "climb_rate1", "cable_angle1", "altitude2", "climb_rate2", "cable_angle2", "ball_camera"]
    assert full.local(1).names == ["altitude1", "climb_rate1", "cable_angle1", "ball_camera"]
    assert full.local(2).names == ["altitude2", "climb_rate2", "cable_angle2"]
    assert full.subset([6, 0]).names == ["ball_camera", "altitude1"]
    # Pairs and dicts are the same set.
    assert colift.SensorSet(2, [("altitude2", 0.02), ("ball_camera", 0.01)]) == colift.SensorSet(
        2, {"altitude2": 0.02, "ball_camera": 0.01}
    )


@pytest.mark.parametrize(
    "args, key",
    [
        ((2, {"altitude3": 0.1}), "sensors"),
        ((2, {"barometer1": 0.1}), "sensors[0]"),
        ((2, {"altitude1": 0.0}), "sigma"),
        ((2, {"altitude1": float("nan")}), "sigma"),
        ((2, [("altitude1", 0.1), ("altitude1", 0.2)]), "sensors"),
        ((0, {}), "n_drones"),
        ((2, [("altitude1",)]), "sensors[0]"),
    ],
)
def test_sensor_set_errors(args, key):
    with pytest.raises(colift.ColiftValueError) as e:
        colift.SensorSet(*args)
    assert e.value.key == key


def null_space(o, tol=1e-9):
    u, s, vt = np.linalg.svd(o)
    rank = int(np.sum(s > tol * s[0]))
    return rank, vt[rank:].T


def test_observability_against_python_control(sys5):
    A = sys5.A
    full = colift.SensorSet.full(2)
    n = A.shape[0]
    seen = 0
    for k in (1, 2, 3):
        for idx in itertools.combinations(range(len(full)), k):
            s = full.subset(list(idx))
            r = colift.observability(sys5, s)
            o = control.obsv(A, s.C)
            rank, null = null_space(o)
            assert r.team.rank == rank, s.names
            assert len(r.team.directions) == n - rank
            assert r.observable == (rank == n)
            for d in r.team.directions:
                v = d.vector
                assert abs(np.linalg.norm(v) - 1) < 1e-12
                # In the unobservable subspace: O v = 0 (relative to |O|).
                assert np.linalg.norm(o @ v) <= 1e-8 * np.linalg.norm(o, 2)
                assert set(d.states()) <= set(colift.state_names(2))
            # The directions span the null space of O.
            if n - rank:
                basis = np.column_stack([d.vector for d in r.team.directions])
                assert np.linalg.matrix_rank(np.column_stack([basis, null]), tol=1e-8) == n - rank
            assert r.team.detectable == all(abs(z) < 1 - 1e-6 for z in r.team.modes)
            seen += 1
    assert seen == 7 + 21 + 35


def test_gramian_against_numpy(sys5):
    A = sys5.A
    s = colift.SensorSet.full(2, altitude=0.02, climb_rate=0.05, cable_angle=0.01, camera=0.005)
    H = 17
    r = colift.observability(sys5, s, horizon=H)
    C, Rinv = s.C, np.linalg.inv(s.R)
    W = np.zeros_like(A)
    Ak = np.eye(A.shape[0])
    for _ in range(H):
        W += Ak.T @ C.T @ Rinv @ C @ Ak
        Ak = A @ Ak
    lam = np.linalg.eigvalsh(W)
    assert r.gramian.horizon == H
    assert rel(r.gramian.max_eigenvalue, lam[-1]) < RTOL
    assert rel(r.gramian.min_eigenvalue, lam[0]) < 1e-7
    assert rel(r.gramian.condition, lam[-1] / lam[0]) < 1e-7
    w = r.gramian.weakest.vector
    assert rel(W @ w, lam[0] * w) < 1e-6
    assert [p.drone for p in r.per_drone] == [1, 2]


def test_camera_alone_is_not_detectable(sys5):
    cam = colift.SensorSet(2, {"ball_camera": 0.01})
    r = colift.observability(sys5, cam)
    assert not r.observable and not r.detectable
    with pytest.raises(colift.ColiftValueError, match="not detectable") as e:
        colift.SteadyStateKalman(sys5, cam, 1e-4 * np.eye(10))
    assert e.value.key == "sensors"


def test_minimal_sensor_sets_are_minimal(sys5):
    full = colift.SensorSet.full(2)
    sets = colift.minimal_sensor_sets(sys5, full, "observable")
    assert sets
    A = sys5.A
    n = A.shape[0]
    for s in sets:
        assert np.linalg.matrix_rank(control.obsv(A, s.C)) == n
        for drop in range(len(s)):
            rest = s.subset([i for i in range(len(s)) if i != drop])
            if len(rest):
                assert np.linalg.matrix_rank(control.obsv(A, rest.C)) < n, (s.names, drop)
    sizes = [len(s) for s in sets]
    assert sizes == sorted(sizes)
    with pytest.raises(colift.ColiftValueError) as e:
        colift.minimal_sensor_sets(sys5, full, "seen")
    assert e.value.key == "need"


def systems_and_sensors():
    rng = np.random.default_rng(20261213)
    out = []
    full = colift.SensorSet.full(2, altitude=0.02, climb_rate=0.05, cable_angle=0.01, camera=0.005)
    for _ in range(12):
        sys = random_system(rng)
        k = int(rng.integers(4, 8))
        idx = sorted(rng.choice(7, size=k, replace=False).tolist())
        g = rng.standard_normal((10, 10))
        out.append((sys, full.subset(idx), g @ g.T * 1e-3 + 1e-6 * np.eye(10)))
    return out


def test_steady_state_kalman_equals_dlqe_and_scipy(sys5):
    cases = [(sys5, colift.SensorSet.full(2), 1e-4 * np.eye(10))] + systems_and_sensors()
    checked = 0
    for sys, s, Qw in cases:
        A, C, R = sys.A, s.C, s.R
        try:
            kf = colift.SteadyStateKalman(sys, s, Qw)
        except colift.ColiftValueError:
            # An undetectable random pair: python-control must fail on it as well.
            with pytest.raises(Exception):
                control.dlqe(A, np.eye(10), C, Qw, R)
            continue
        L_pc, P_pc, _ = control.dlqe(A, np.eye(10), C, Qw, R)
        assert rel(kf.P, P_pc) < RTOL
        # python-control's gain is the predictor's, A L.
        assert rel(A @ kf.L, L_pc) < RTOL
        P_sp = scipy_linalg.solve_discrete_are(A.T, C.T, Qw, R)
        assert rel(kf.P, P_sp) < RTOL
        S = C @ kf.P @ C.T + R
        assert rel(kf.innovation_covariance_inverse, np.linalg.inv(S)) < RTOL
        assert rel(kf.posterior_covariance, kf.P - kf.L @ C @ kf.P) < RTOL
        assert kf.riccati_residual < 1e-9
        checked += 1
    assert checked >= 8


def test_steady_state_kalman_steps_like_numpy(sys5):
    rng = np.random.default_rng(3)
    s = colift.SensorSet.full(2)
    kf = colift.SteadyStateKalman(sys5, s, 1e-4 * np.eye(10), x0=np.full(10, 0.1))
    A, B, C, L = sys5.A, sys5.B, s.C, kf.L
    Sinv = kf.innovation_covariance_inverse
    x = np.full(10, 0.1)
    for _ in range(20):
        u = rng.standard_normal(2)
        y = rng.standard_normal(len(s))
        kf.predict(u)
        x = A @ x + B @ u
        info = kf.update(y)
        nu = y - C @ x
        x = x + L @ nu
        assert info.rows_used == len(s) and info.rows_rejected == 0
        assert abs(info.nis - nu @ Sinv @ nu) <= 1e-9 * max(1.0, info.nis)
        np.testing.assert_allclose(kf.x, x, rtol=1e-12, atol=1e-12)
    # A NaN measurement is rejected whole and leaves the estimate.
    before = kf.x
    y = np.zeros(len(s))
    y[2] = np.nan
    info = kf.update(y)
    assert (info.rows_used, info.rows_rejected) == (0, len(s))
    np.testing.assert_array_equal(kf.x, before)


def test_time_varying_kalman_equals_a_numpy_filter(sys5):
    rng = np.random.default_rng(11)
    s = colift.SensorSet.full(2, altitude=0.02, climb_rate=0.05, cable_angle=0.01, camera=0.005)
    A, B, C, R = sys5.A, sys5.B, s.C, s.R
    Qw = 1e-4 * np.eye(10)
    x = rng.standard_normal(10) * 0.1
    P = np.diag(rng.uniform(0.01, 0.2, 10))
    kf = colift.TimeVaryingKalman(sys5, s, Qw, x0=x, P0=P)
    for k in range(40):
        u = rng.standard_normal(2)
        kf.predict(u)
        x = A @ x + B @ u
        P = A @ P @ A.T + Qw
        np.testing.assert_allclose(kf.P, P, rtol=1e-10, atol=1e-14)
        valid = rng.random(len(s)) < 0.6
        y = C @ x + rng.standard_normal(len(s)) * 0.05
        info = kf.update(y, valid)
        # The batch update on the valid rows (Joseph-free textbook form).
        Cv, Rv = C[valid], R[np.ix_(valid, valid)]
        if valid.any():
            S = Cv @ P @ Cv.T + Rv
            K = P @ Cv.T @ np.linalg.inv(S)
            nu = y[valid] - Cv @ x
            x = x + K @ nu
            P = P - K @ Cv @ P
            assert abs(info.nis - nu @ np.linalg.solve(S, nu)) <= 1e-8 * max(1.0, info.nis)
        assert info.rows_used == int(valid.sum())
        np.testing.assert_allclose(kf.x, x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(kf.P, P, rtol=1e-8, atol=1e-14)
    # With every row, P converges to the steady-state filter's.
    ss = colift.SteadyStateKalman(sys5, s, Qw)
    for _ in range(400):
        kf.predict(np.zeros(2))
        kf.update(np.zeros(len(s)))
    kf.predict(np.zeros(2))
    assert rel(kf.P, ss.P) < 1e-8
    kf.update(np.zeros(len(s)))
    assert rel(kf.last_gain(), ss.L) < 1e-8
    # A valid NaN row is skipped and counted.
    y = np.zeros(len(s))
    y[0] = np.nan
    info = kf.update(y)
    assert (info.rows_used, info.rows_rejected) == (len(s) - 1, 1)


@pytest.mark.parametrize(
    "make, key",
    [
        (lambda sys, s: colift.SteadyStateKalman(sys, s, np.eye(9)), "Q_w"),
        (lambda sys, s: colift.SteadyStateKalman(sys, s, -np.eye(10)), "Q_w"),
        (lambda sys, s: colift.SteadyStateKalman(sys, s, np.triu(np.ones((10, 10)))), "Q_w"),
        (lambda sys, s: colift.SteadyStateKalman(sys, s, np.eye(10), x0=np.zeros(3)), "x0"),
        (lambda sys, s: colift.SteadyStateKalman(sys, s, np.full((10, 10), np.nan)), "Q_w"),
        (lambda sys, s: colift.TimeVaryingKalman(sys, s, np.eye(10), P0=np.triu(np.ones((10, 10)))), "P0"),
        (lambda sys, s: colift.TimeVaryingKalman(sys, s, np.eye(10), P0=np.eye(4)), "P0"),
        (lambda sys, s: colift.SteadyStateKalman(sys, colift.SensorSet.full(1), np.eye(10)), "sensors"),
        (lambda sys, s: colift.SteadyStateKalman(sys, s, np.eye(10)).predict([1.0]), "u"),
        (lambda sys, s: colift.SteadyStateKalman(sys, s, np.eye(10)).predict([1.0, np.nan]), "u"),
        (lambda sys, s: colift.SteadyStateKalman(sys, s, np.eye(10)).update(np.zeros(3)), "y"),
        (lambda sys, s: colift.TimeVaryingKalman(sys, s, np.eye(10)).update(np.zeros(7), [True] * 6), "valid"),
        (lambda sys, s: colift.TimeVaryingKalman(sys, s, np.eye(10)).update(np.zeros(7), np.ones(7)), "valid"),
        (lambda sys, s: colift.observability(sys, s, horizon=0), "horizon"),
    ],
)
def test_filter_errors(sys5, make, key):
    s = colift.SensorSet.full(2)
    with pytest.raises(colift.ColiftValueError) as e:
        make(sys5, s)
    assert e.value.key == key, str(e.value)
