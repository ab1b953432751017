"""Bad input raises the documented exceptions: ColiftValueError (a ValueError) with
.key/.value/.allowed, for bad shapes, dtypes, NaN, parameters and scenario keys."""

from __future__ import annotations

import numpy as np
import pytest

import colift
from colift import ColiftNumericalError, ColiftValueError

A2 = np.array([[1.0, 0.1], [0.0, 1.0]])
B2 = np.array([[0.005], [0.1]])


def test_hierarchy():
    assert issubclass(ColiftValueError, ValueError)
    assert issubclass(ColiftValueError, colift.ColiftError)
    assert issubclass(ColiftNumericalError, ArithmeticError)


@pytest.mark.parametrize(
    "call, key",
    [
        (lambda: colift.ContinuousSystem(np.ones((2, 3)), np.ones((2, 1))), "A"),
        (lambda: colift.ContinuousSystem(np.ones((2, 2)), np.ones((3, 1))), "B"),
        (lambda: colift.ContinuousSystem(np.ones((2, 2)), np.ones((2, 1)), np.ones((1, 3))), "C"),
        (lambda: colift.ContinuousSystem(np.ones((2, 2)), np.ones((2, 1)), np.ones((1, 2)), np.ones((2, 1))), "D"),
        (lambda: colift.ContinuousSystem(np.ones((2, 2, 2)), np.ones((2, 1))), "A"),
        (lambda: colift.dlqr(A2, B2, np.eye(3), np.eye(1)), "Q"),
        (lambda: colift.dlqr(A2, B2, np.eye(2), np.eye(2)), "R"),
        (lambda: colift.dare(A2, B2, np.eye(2), np.eye(1), S=np.ones((1, 2))), "S"),
    ],
)
def test_bad_shapes(call, key):
    with pytest.raises(ColiftValueError) as e:
        call()
    assert e.value.key == key
    assert "shape" in str(e.value) or "dimensions" in str(e.value)
    assert e.value.allowed


def test_bad_shape_carries_value_and_allowed():
    with pytest.raises(ColiftValueError) as e:
        colift.ContinuousSystem(A2, np.ones((3, 1)))
    assert e.value.value == (3, 1) and e.value.allowed == "shape (2, any)"


@pytest.mark.parametrize("bad", [np.array([[1 + 1j, 0], [0, 1]]), np.array([["a", "b"], ["c", "d"]]), [[object(), 1], [1, 1]]])
def test_bad_dtypes(bad):
    with pytest.raises(ColiftValueError) as e:
        colift.ContinuousSystem(bad, np.ones((2, 1)))
    assert e.value.key == "A"


def test_other_dtypes_and_layouts_are_converted():
    ref = colift.c2d(colift.ContinuousSystem(A2, B2), 0.1)
    half = np.array([[0.5, 0.25], [0.0, 1.0]], dtype=np.float32)  # exact in float32
    assert np.array_equal(colift.ContinuousSystem(half, B2).A, half.astype(np.float64))
    strided = np.asfortranarray(A2)
    assert np.array_equal(colift.c2d(colift.ContinuousSystem(strided, B2), 0.1).A, ref.A)
    ints = colift.ContinuousSystem(np.array([[0, 1], [0, 0]]), np.array([[0], [1]]))
    assert ints.A.dtype == np.float64 and ints.A[0, 1] == 1.0
    lists = colift.ContinuousSystem([[0, 1], [0, 0]], [[0], [1]])
    assert np.array_equal(lists.A, ints.A)


@pytest.mark.parametrize("v", [np.nan, np.inf, -np.inf])
def test_nan_refused(v):
    A = A2.copy()
    A[1, 0] = v
    with pytest.raises(ColiftValueError) as e:
        colift.ContinuousSystem(A, B2)
    assert e.value.key == "A" and "finite" in e.value.allowed
    with pytest.raises(ColiftValueError) as e:
        colift.dlqr(A2, B2, np.diag([1.0, v]), np.eye(1))
    assert e.value.key == "Q"


def test_mpc_step_checks_its_arrays():
    mpc = colift.Mpc.study()
    x, r = np.zeros(10), np.zeros(10)
    with pytest.raises(ColiftValueError) as e:
        mpc.step(np.zeros(9), r)
    assert e.value.key == "x" and e.value.allowed == "shape (10,)"
    with pytest.raises(ColiftValueError) as e:
        mpc.step(x, np.zeros((10, 1)))
    assert e.value.key == "x_ref"
    bad = x.copy()
    bad[3] = np.nan
    with pytest.raises(ColiftValueError) as e:
        mpc.step(bad, r)
    assert e.value.key == "x" and "finite" in str(e.value)
    with pytest.raises(ColiftValueError) as e:
        mpc.step(x, r, np.zeros(2, dtype=np.float32))
    assert e.value.key == "out"
    with pytest.raises(ColiftValueError) as e:
        mpc.step(x, r, np.zeros(3))
    assert e.value.key == "out"
    ro = np.zeros(2)
    ro.flags.writeable = False
    with pytest.raises(ColiftValueError) as e:
        mpc.step(x, r, ro)
    assert e.value.key == "out"
    with pytest.raises(ColiftValueError) as e:
        mpc.step(x, r, np.zeros(4)[::2])
    assert e.value.key == "out"


def test_params_validation():
    with pytest.raises(ColiftValueError) as e:
        colift.Params(m_ball=-1.0)
    assert (e.value.key, e.value.value) == ("m_ball", -1.0)
    assert "kg" in e.value.allowed
    with pytest.raises(ColiftValueError) as e:
        colift.Params(m_drones=[10.0])
    assert e.value.key == "m_drones"
    with pytest.raises(ColiftValueError) as e:
        colift.Params().replace(gravity=np.nan)
    assert e.value.key == "gravity"
    with pytest.raises(ColiftValueError) as e:
        colift.Params().replace(mass=1.0)
    assert e.value.key == "mass" and "m_ball" in e.value.allowed


def test_builder_errors():
    sys = colift.DiscreteSystem(A2, B2, 0.1)
    with pytest.raises(ColiftValueError) as e:
        colift.MpcBuilder(sys, 0)
    assert (e.value.key, e.value.value, e.value.allowed) == ("horizon", 0, "1 to 500")
    with pytest.raises(ColiftValueError) as e:
        colift.MpcBuilder(sys, 10).weights(-np.eye(2), np.eye(1)).build()
    assert e.value.key == "q" or e.value.key == "Q"
    with pytest.raises(ColiftValueError) as e:
        colift.MpcBuilder(sys, 10).state_bound(5, -1, 1)
    assert e.value.key == "index"
    with pytest.raises(ColiftValueError) as e:
        colift.MpcBuilder(sys, 10).state_bound(0, 1, -1).build()
    assert e.value.key.startswith("state_bounds")
    with pytest.raises(ColiftValueError) as e:
        colift.MpcBuilder(sys, 10).state_bound(0, -1, 1, l1=-5.0)
    assert e.value.key == "l1"
    with pytest.raises(ColiftValueError) as e:
        colift.MpcBuilder(sys, 10).terminal("lqr")
    assert e.value.key == "terminal"


def test_riccati_without_stabilizing_solution():
    # An unstable mode B cannot reach.
    A = np.diag([2.0, 0.5])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ColiftValueError, match="stabilizable"):
        colift.dlqr(A, B, np.eye(2), np.eye(1))


def test_bad_scenario_keys(tmp_path):
    with pytest.raises(ColiftValueError) as e:
        colift.simulate({"name": "t", "duration": 1.0, "runs": [{"label": "m", "controller": {"type": "mpc", "horizon": 0}}]})
    assert e.value.key == "runs[0].controller.horizon"
    assert e.value.value == 0 and e.value.allowed == "1 to 500"
    assert "<dict>" in str(e.value)
    text = (
        'name = "t"\nduration = 1.0\n\n[params]\nm_ball = -0.1\nm_beam = 4.0\nhalf_length = 1.0\n'
        'm_drones = [10.0, 10.0]\ncable = 1.0\ndamping = 0.5\ngravity = 9.81\n\n'
        '[[runs]]\nlabel = "l"\ncontroller = { type = "lqr" }\n'
    )
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ColiftValueError) as e:
        colift.simulate(path)
    assert e.value.key == "params.m_ball" and e.value.value == -0.1
    assert f"{path}:5:" in str(e.value)  # file:line:column, as the CLI prints
    with pytest.raises(ColiftValueError) as e:
        colift.simulate(text.replace("m_ball", "m_bal"))
    assert "m_bal" in str(e.value)
    with pytest.raises(ColiftValueError) as e:
        colift.simulate("fig5", plant="linear")
    assert e.value.key == "plant" and "exact" in e.value.allowed
    with pytest.raises(ColiftValueError) as e:
        colift.simulate("fig5", ts=-1.0)
    assert e.value.key == "ts"
    with pytest.raises(FileNotFoundError):
        colift.simulate("fig6")
    with pytest.raises(TypeError):
        colift.simulate(42)
    with pytest.raises(ColiftValueError) as e:
        colift.simulate({"name": "t", "duration": 1.0, "runs": [{"label": "m", "controller": {"type": "lqr"}}], "ts": object()})
    assert e.value.key == "ts"


def test_work_limit_and_allow_large():
    big = {"name": "big", "duration": 1e6, "runs": [{"label": "l", "controller": {"type": "lqr"}}]}
    with pytest.raises(ColiftValueError) as e:
        colift.simulate(big)
    assert e.value.key == "duration"
