"""The distributed MPC's prediction from Python: on the exact two-drone model the Jacobi
agents run on the channel prediction by default (messages of ``2 * 8 * N + 1`` numbers
plus the line search's two scalars), give the dense prediction's first inputs to 1e-8,
and a prediction that does not apply is an error naming the key."""

from __future__ import annotations

import numpy as np
import pytest

import colift

TS = 0.2
N = 12


@pytest.fixture(scope="module")
def sys():
    # The exact model's linearization held over 0.2 s (as in test_dmpc.py).
    return colift.c2d(colift.Model().design_model(), TS)


def random_state(rng):
    """Around hover at 2 m, the reference at 2 m (test_dmpc.py's distribution)."""
    names = colift.state_names(2)
    x, r = np.zeros(10), np.zeros(10)
    u = lambda a: a * (2.0 * rng.uniform() - 1.0)  # noqa: E731
    x[names.index("x")] = u(0.9)
    x[names.index("x_dot")] = u(0.5)
    for i in (1, 2):
        x[names.index(f"z{i}")] = 2.0 + u(1.5)
        x[names.index(f"z{i}_dot")] = u(0.5)
        x[names.index(f"phi{i}")] = u(0.05)
        r[names.index(f"z{i}")] = 2.0
    return x, r


def test_auto_takes_the_channel_for_jacobi_and_admm(sys):
    assert colift.Dmpc(sys).prediction == "channel"
    assert colift.Dmpc(sys, jacobi_momentum=True).prediction == "channel"
    assert colift.Dmpc(sys, prediction="dense").prediction == "dense"
    # ADMM on the channel since session 11 (not the accelerated one).
    assert colift.Dmpc(sys, "admm").prediction == "channel"
    assert colift.Dmpc(sys, "admm", prediction="channel").prediction == "channel"
    assert colift.Dmpc(sys, "admm", admm_acceleration=True).prediction == "dense"
    assert colift.Dmpc(sys, "noncooperative").prediction == "dense"


def test_the_channel_gives_the_dense_first_inputs(sys):
    rng = np.random.default_rng(14)
    for _ in range(5):
        x, r = random_state(rng)
        uc, ic = colift.Dmpc(sys, iterations=20, tolerance=1e-300).step(x, r)
        ud, idn = colift.Dmpc(sys, iterations=20, tolerance=1e-300, prediction="dense").step(x, r)
        assert np.max(np.abs(uc - ud)) <= 1e-8 * max(1.0, np.max(np.abs(ud))), (uc, ud)
        assert ic.messages == idn.messages == 2 * 21
        # 8 bytes per number and a 16-byte header per message.
        assert ic.bytes == ic.messages * (8 * (2 * 8 * N + 1 + 2) + 16)
        assert idn.bytes == idn.messages * (8 * (10 * N + 2) + 16)


def test_a_prediction_that_does_not_apply_names_the_key(sys):
    for kw in [
        dict(prediction="sparse"),
        dict(scheme="admm", admm_acceleration=True, prediction="channel"),
        dict(scheme="noncooperative", prediction="channel"),
    ]:
        with pytest.raises(colift.ColiftValueError) as e:
            colift.Dmpc(sys, **kw)
        assert e.value.key == "prediction", (kw, e.value)
        assert e.value.allowed
