"""Offset-free MPC from Python on the disturbance model's linear plant simulated in numpy:
under a constant load force, ball force and lift biases the plain MPC settles with an
offset and the offset-free MPC (four measurements only) removes it; its target satisfies
the steady-state equations with the estimated disturbance."""

from __future__ import annotations

import numpy as np
import pytest

import colift

TS = 0.2
# The measured rows: the camera, both altitudes and cable angle 1 (4 rows, 4 disturbances).
SENSORS = [("ball_camera", 0.01), ("altitude1", 0.01), ("altitude2", 0.01), ("cable_angle1", 0.005)]
# d = [load_force_x, ball_force_x, bias1, bias2], N: constant.
D_TRUE = np.array([3.0, 0.02, 2.0, -1.5])


@pytest.fixture(scope="module")
def dm():
    return colift.DisturbanceModel.load_and_bias(colift.Model(), TS)


def q_x():
    return np.diag([1e-4] * 5 + [1e-6] * 5)


def q_d():
    # The disturbances' random walk sized to them (the Rust test's choice).
    return np.diag([100.0, 1e-3, 1.0, 1.0])


def reference():
    r = np.zeros(10)
    r[6] = r[7] = 0.5
    return r


def offsets(x):
    """The controlled outputs' errors: the ball's position and the mean altitude's."""
    return abs(x[5]), abs(0.5 * (x[6] + x[7]) - 0.5)


def test_disturbance_model_shapes_and_names(dm):
    assert dm.names == ["load_force_x", "ball_force_x", "bias1", "bias2"]
    assert dm.A.shape == (10, 10) and dm.B.shape == (10, 2) and dm.B_d.shape == (10, 4)
    # The biases enter as the lifts do.
    assert np.array_equal(dm.B_d[:, 2:], dm.B)
    aug = dm.augmented()
    A, B, _, _ = aug.matrices()
    assert A.shape == (14, 14) and np.array_equal(A[10:, 10:], np.eye(4)) and np.array_equal(A[:10, 10:], dm.B_d)
    assert dm.augmented_names[-4:] == ["d_load_force_x", "d_ball_force_x", "d_bias1", "d_bias2"]


def test_offset_free_mpc_removes_the_offset_of_a_constant_disturbance(dm):
    A, B, Bd = dm.A, dm.B, dm.B_d
    sensors = colift.SensorSet(2, SENSORS)
    C = sensors.C
    r = reference()
    steps = 400  # 80 s
    # The plain MPC on the full state: settles with an offset.
    plain = colift.Mpc.builder(dm.plant, 12).weights(np.eye(10), 0.004 * np.eye(2)).input_bounds(
        [-35.0, -35.0], [30.0, 30.0]
    ).state_bound(5, -1.0, 1.0, l1=100.0).build()
    x = np.zeros(10)
    for _ in range(steps):
        u, _ = plain.step(x, r)
        x = A @ x + B @ u + Bd @ D_TRUE
    pb, pz = offsets(x)
    assert pb > 1e-3 or pz > 1e-3, (pb, pz)
    # The offset-free MPC on the four measurements.
    ofm = colift.OffsetFreeMpc(dm, sensors, q_x(), q_d())
    x = np.zeros(10)
    out = np.zeros(2)
    for k in range(steps):
        y = C @ x
        u, info = ofm.step(y, r, out)
        assert u is out and info.status == "solved", (k, info)
        assert np.all(u >= -35.0) and np.all(u <= 30.0)
        x = A @ x + B @ u + Bd @ D_TRUE
    ob, oz = offsets(x)
    print(f"plain MPC offsets {pb:.2e} m, {pz:.2e} m; offset-free {ob:.2e} m, {oz:.2e} m; d_hat {info.d_hat}")
    assert ob < 1e-6 and oz < 1e-6, (ob, oz)
    # The target with the estimated disturbance: a steady state reaching the reference.
    xs, us, dh = info.x_s, info.u_s, info.d_hat
    assert np.max(np.abs(A @ xs + B @ us + Bd @ dh - xs)) < 1e-9
    assert abs(xs[5]) < 1e-9 and abs(0.5 * (xs[6] + xs[7]) - 0.5) < 1e-9
    # At the end the plant sits at that target and the input is its input.
    assert np.max(np.abs(x - xs)) < 1e-5 and np.max(np.abs(u - us)) < 1e-5
    # The estimate explains the measurements and the true steady state.
    assert np.max(np.abs(C @ info.x_hat - C @ x)) < 1e-6
    assert np.max(np.abs(Bd @ (dh - D_TRUE))) < 1e-6
    assert np.array_equal(ofm.d_hat, dh)


def test_the_input_is_clipped_to_the_lift_bounds(dm):
    sensors = colift.SensorSet(2, SENSORS)
    wide = colift.OffsetFreeMpc(dm, sensors, q_x(), q_d())
    narrow = colift.OffsetFreeMpc(dm, sensors, q_x(), q_d(), lower=[-3.0, -3.0], upper=[2.0, 2.0])
    y = np.zeros(4)
    uw, _ = wide.step(y, reference())
    un, _ = narrow.step(y, reference())
    assert np.all(uw > 2.0), uw
    assert np.array_equal(un, [2.0, 2.0])


def test_bad_input_raises_the_documented_errors(dm):
    sensors = colift.SensorSet(2, SENSORS)
    with pytest.raises(colift.ColiftValueError) as e:
        colift.OffsetFreeMpc(dm, sensors, np.eye(9), q_d())
    assert e.value.key == "Q_x"
    with pytest.raises(colift.ColiftValueError) as e:
        colift.OffsetFreeMpc(dm, colift.SensorSet(2, SENSORS[1:3]), q_x(), q_d())
    assert "4 disturbances" in str(e.value)
    ofm = colift.OffsetFreeMpc(dm, sensors, q_x(), q_d())
    with pytest.raises(colift.ColiftValueError) as e:
        ofm.step(np.zeros(10), reference())
    assert e.value.key == "y" and e.value.allowed == "shape (4,)"
    with pytest.raises(colift.ColiftValueError) as e:
        ofm.step([0.0, np.nan, 0.0, 0.0], reference())
    assert e.value.key == "y"
