"""The extended Kalman filter on the exact plant and the distributed consensus filter.

EKF: from a wrong initial estimate on the exact plant (colift's integrator as the truth,
load cells read through `Model.cable_tensions`) it converges as the Rust test
`tests/it/ekf.rs` shows; its covariance step is `Pi (F P F' + Q_w) Pi` with
`F = expm(A ts)` from `Model.linearize`'s `A` (scipy) and `Pi` the projector onto the
mechanism's tangent space (checked on the constraints themselves).
Consensus: many rounds give the centralized time-varying filter; no rounds give each
drone's own Kalman filter (numpy).
Randomness: numpy's generator, seeded."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import colift

TS = 0.2
SENSORS = [("altitude1", 0.01), ("altitude2", 0.01), ("cable_angle1", 0.005), ("ball_camera", 0.01)]
CELLS = {1: 0.5, 2: 0.5}


def q_w():
    return np.diag([1e-4] * 5 + [1e-6] * 5)


def truth_rows(model, x, u):
    """Noise-free measurements in the filter's row order: z1, z2, phi1, x, T1, T2."""
    t = model.cable_tensions(x, u)
    return np.array([x[6], x[7], x[8], x[5], t[0], t[1]])


def test_ekf_converges_from_a_wrong_initial_estimate_on_the_exact_plant():
    """The Rust test's set-up: the truth 0.3 m of ball, 0.2 m and -0.1 m of altitude away
    from the estimate (rest), an LQR on the true state, noise of 1 cm, 5 mrad and 0.5 N.
    From 4 s to 20 s every position error is below 3 cm (rad/100) and every rate error
    below 6 cm/s (the Rust test measured 1.9e-2 and 3.5e-2)."""
    model = colift.Model()
    plant = colift.Plant(model, TS)
    d = colift.c2d(model.design_model(), TS)
    q = np.ones(10)
    q[5] = 10.0
    K = colift.dlqr(d, np.diag(q), 0.004 * np.eye(2)).K
    x0 = np.zeros(10)
    x0[5], x0[6], x0[7] = 0.3, 0.2, -0.1
    x = plant.prepare(x0)
    ekf = colift.ExtendedKalman(
        model, TS, colift.SensorSet(2, SENSORS), q_w(), np.zeros(10), 0.25 * np.eye(10), load_cells=CELLS
    )
    assert ekf.row_names == ["altitude1", "altitude2", "cable_angle1", "ball_camera", "tension1", "tension2"]
    sigma = np.array([0.01, 0.01, 0.005, 0.01, 0.5, 0.5])
    rng = np.random.default_rng(20261213)
    u = np.zeros(2)
    assert np.max(np.abs(x - ekf.estimate)) >= 0.3 - 1e-9
    worst_pos = worst_rate = 0.0
    nis = []
    for k in range(100):
        y = truth_rows(model, x, u) + sigma * rng.standard_normal(6)
        info = ekf.measurement_update(y)
        assert info.rows_used == 6 and info.rows_rejected == 0
        if k >= 20:
            e = np.abs(x - ekf.estimate)
            worst_rate = max(worst_rate, float(e[:5].max()))
            worst_pos = max(worst_pos, float(e[5:].max()))
            nis.append(info.nis)
        u = -K @ x
        x = plant.advance(x, u)
        ekf.time_update(u)
    print(f"EKF: worst position error {worst_pos:.2e}, rate error {worst_rate:.2e}, mean NIS {np.mean(nis):.2f} (6 rows)")
    assert worst_pos < 3e-2 and worst_rate < 6e-2, (worst_pos, worst_rate)
    # The estimate stays on the mechanism.
    c, v = model.constraint_residual(ekf.estimate)
    assert c < 1e-9 and v < 1e-9


def test_ekf_covariance_step_is_the_linearized_one():
    model = colift.Model()
    x0 = np.zeros(10)
    x0[5], x0[6], x0[7], x0[0], x0[1] = 0.3, 0.2, -0.1, 0.1, -0.2
    P0 = np.diag(np.linspace(0.05, 0.3, 10))
    ekf = colift.ExtendedKalman(model, TS, colift.SensorSet(2, SENSORS), q_w(), x0, P0, load_cells=CELLS)
    # A posterior to start from (not the initial diagonal).
    ekf.set_input([1.0, -0.5])
    ekf.measurement_update(ekf.predicted_measurements() + np.array([0.02, -0.01, 0.003, 0.01, 0.3, -0.2]))
    x, P = ekf.estimate, ekf.covariance
    u = np.array([1.5, -0.7])
    ekf.time_update(u)
    A = model.linearize(x, u)[0]
    F = scipy.linalg.expm(A * TS)
    Pn = F @ P @ F.T + q_w()
    got = ekf.covariance
    # The tangent space: the eigenvectors of the result with eigenvalues above round-off;
    # two directions (the closed chain's position and velocity constraint) are removed.
    w, V = np.linalg.eigh(got)
    keep = w > 1e-12 * w.max()
    assert keep.sum() == 8, w
    N = V[:, keep]
    Pi = N @ N.T
    want = Pi @ Pn @ Pi
    assert np.max(np.abs(got - want)) <= 1e-9 * np.max(np.abs(want)), np.max(np.abs(got - want))
    # And it is the mechanism's tangent space: moving the estimate along a kept direction
    # breaks the constraints only to second order, along a removed one to first order.
    xh = ekf.estimate
    eps = 1e-5
    for j in range(10):
        c, v = model.constraint_residual(xh + eps * V[:, j])
        if keep[j]:
            assert c < 1e-8 and v < 1e-8, (j, c, v)
        else:
            assert max(c, v) > 1e-7, (j, c, v)
    # Without the projection the result would differ (the test can fail).
    assert np.max(np.abs(Pn - got)) > 1e-6


def team_system(m):
    p = colift.Params(m_drones=[10.0] * m)
    return colift.c2d(colift.Model(p).design_model(), TS)


def measurements(sys, sensors, steps, rng):
    """A trajectory of the linear model with process noise and its noisy measurements."""
    A, B, _, _ = sys.matrices()
    n, m = B.shape
    C, sig = sensors.C, sensors.sigmas
    x = np.zeros(n)
    x[5] = 0.3
    us, ys = [], []
    for _ in range(steps):
        u = 0.5 * rng.standard_normal(m)
        ys.append(C @ x + sig * rng.standard_normal(len(sig)))
        us.append(u)
        x = A @ x + B @ u + 1e-3 * rng.standard_normal(n)
    return us, ys


def test_consensus_with_many_rounds_is_the_centralized_filter():
    m = 3
    sys = team_system(m)
    sensors = colift.SensorSet.full(m, camera_on=2)
    n = sys.n_states
    Q = 1e-4 * np.eye(n)
    edges = [(1, 2), (2, 3)]
    central = colift.TimeVaryingKalman(sys, sensors, Q)
    many = colift.ConsensusKalman(sys, sensors, edges, 60, Q)
    few = colift.ConsensusKalman(sys, sensors, edges, 1, Q)
    us, ys = measurements(sys, sensors, 30, np.random.default_rng(4))
    far = 0.0
    for u, y in zip(us, ys):
        central.update(y)
        many.measurement_update(y)
        few.measurement_update(y)
        for d in range(1, m + 1):
            scale = 1.0 + np.max(np.abs(central.x))
            assert np.max(np.abs(many.estimate(d) - central.x)) <= 1e-7 * scale
            assert np.max(np.abs(many.covariance(d) - central.P)) <= 1e-7 * np.max(np.abs(central.P))
            far = max(far, float(np.max(np.abs(few.estimate(d) - central.x))))
        central.predict(u)
        many.time_update(u)
        few.time_update(u)
    assert far > 1e-4, far  # one round is not enough (the test can fail)
    assert many.estimates.shape == (m, n)
    # Messages: every node to each neighbour every round; 8 bytes a number.
    sent = 30 * 60 * 2 * len(edges)
    assert many.messages == sent and many.message_len == 2 * n + n * (n + 1)
    assert many.bytes == 8 * many.message_len * sent


def test_consensus_with_no_rounds_is_each_drones_own_kalman_filter():
    m = 2
    sys = colift.c2d(colift.paper_linear(), TS)
    sensors = colift.SensorSet.full(m, camera_on=1)
    A, B, _, _ = sys.matrices()
    n = sys.n_states
    Q = 1e-4 * np.eye(n)
    P0 = 0.5 * np.eye(n)
    x0 = np.zeros(n)
    node = colift.ConsensusKalman(sys, sensors, [(1, 2)], 0, Q, x0, P0)
    # Each drone's own rows and its Kalman filter in numpy (standard form).
    own = []
    for d in (1, 2):
        names = sensors.local(d).names
        rows = [sensors.names.index(s) for s in names]
        own.append((rows, sensors.C[rows], np.diag(sensors.sigmas[rows] ** 2), x0.copy(), P0.copy()))
    us, ys = measurements(sys, sensors, 25, np.random.default_rng(9))
    for u, y in zip(us, ys):
        node.measurement_update(y)
        for d in (1, 2):
            rows, H, R, x, P = own[d - 1]
            S = H @ P @ H.T + R
            Kg = P @ H.T @ np.linalg.inv(S)
            x = x + Kg @ (y[rows] - H @ x)
            P = (np.eye(n) - Kg @ H) @ P
            assert np.max(np.abs(node.estimate(d) - x)) <= 1e-8 * (1.0 + np.max(np.abs(x))), d
            assert np.max(np.abs(node.covariance(d) - P)) <= 1e-8 * np.max(np.abs(P)), d
            x, P = A @ x + B @ u, A @ P @ A.T + Q
            own[d - 1] = (rows, H, R, x, P)
        node.time_update(u)
    assert node.messages == 0 and node.bytes == 0
    # The two nodes see different rows: their estimates differ.
    assert np.max(np.abs(node.estimate(1) - node.estimate(2))) > 1e-6


def test_filters_refuse_bad_input():
    model = colift.Model()
    with pytest.raises(colift.ColiftValueError) as e:
        colift.ExtendedKalman(model, TS, colift.SensorSet(2, [("ball_camera", 0.01)]), q_w(), load_cells=CELLS)
    assert e.value.key == "sensors"  # undetectable: the team's altitude
    with pytest.raises(colift.ColiftValueError) as e:
        colift.ExtendedKalman(model, TS, colift.SensorSet(2, SENSORS), q_w(), load_cells={3: 0.5})
    assert e.value.key == "sensors" and "tension3" in str(e.value)
    with pytest.raises(colift.ColiftValueError) as e:
        colift.ExtendedKalman(model, 0.0, colift.SensorSet(2, SENSORS), q_w())
    assert e.value.key == "ts"
    ekf = colift.ExtendedKalman(model, TS, colift.SensorSet(2, SENSORS), q_w(), load_cells=CELLS)
    with pytest.raises(colift.ColiftValueError) as e:
        ekf.measurement_update(np.zeros(5))
    assert e.value.key == "y"
    with pytest.raises(colift.ColiftValueError) as e:
        ekf.measurement_update(np.zeros(6), valid=[1, 0, 1, 1, 1, 1])
    assert e.value.key == "valid"
    info = ekf.measurement_update([0.0, 0.0, np.nan, 0.0, 49.0, 49.0], valid=[True, True, True, False, True, True])
    assert info.rows_used == 4 and info.rows_rejected == 1
    with pytest.raises(colift.ColiftValueError) as e:
        ekf.time_update([np.inf, 0.0])
    assert e.value.key == "u"
    sys = colift.c2d(colift.paper_linear(), TS)
    with pytest.raises(colift.ColiftValueError):
        colift.ConsensusKalman(sys, colift.SensorSet.full(2), [(1, 3)], 2, 1e-4 * np.eye(10))
    ck = colift.ConsensusKalman(sys, colift.SensorSet.full(2), [(1, 2)], 2, 1e-4 * np.eye(10))
    with pytest.raises(colift.ColiftValueError) as e:
        ck.estimate(3)
    assert e.value.key == "drone"
