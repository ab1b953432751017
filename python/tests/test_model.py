"""Params, the study's linear model and the multibody model's linearization."""

from __future__ import annotations

import numpy as np
import pytest

import colift


def test_params_defaults_are_the_study():
    p = colift.Params()
    assert p == colift.Params.study()
    assert (p.m_ball, p.m_beam, p.half_length, p.m_drones, p.cable, p.damping, p.gravity) == (
        0.1, 4.0, 1.0, [10.0, 10.0], 1.0, 0.5, 9.81,
    )
    q = p.replace(m_ball=0.2)
    assert q.m_ball == 0.2 and p.m_ball == 0.1 and q != p
    assert q.to_dict()["m_ball"] == 0.2
    # Hover lift: m_d g + (m_b + m_B) g / n.
    assert p.hover_lift(0) == pytest.approx(10 * 9.81 + 4.1 * 9.81 / 2, rel=1e-15)


def test_paper_variant_at_rest_is_the_study_model():
    paper = colift.paper_linear()
    A, B, C, D = colift.Model(variant="paper").linearize()
    assert np.abs(A - paper.A).max() < 1e-9 * np.abs(paper.A).max()
    assert np.abs(B - paper.B).max() < 1e-9 * np.abs(paper.B).max()
    assert np.array_equal(C, np.eye(10)) and np.array_equal(D, np.zeros((10, 2)))
    assert colift.state_names() == colift.Model().state_names
    assert colift.state_names()[:6] == ["x_dot", "z1_dot", "z2_dot", "phi1_dot", "phi2_dot", "x"]
    assert colift.input_names(3) == ["F1", "F2", "F3"]


def test_linearize_matches_central_differences():
    """At a moving operating point, A and B are the Jacobians of derivative()."""
    m = colift.Model(variant="exact")
    rng = np.random.default_rng(3)
    x0 = np.zeros(m.n_states)
    x0[5] = 0.3  # ball off-centre
    x0[:5] = 0.05 * rng.normal(size=5)
    x0 = m.derivative(x0, np.zeros(2)) * 0 + x0
    u0 = np.array([1.5, -2.0])
    A, B, _, _ = m.linearize(x0, u0)
    h = 1e-6
    for i in range(m.n_states):
        e = np.zeros(m.n_states)
        e[i] = h
        fd = (m.derivative(x0 + e, u0) - m.derivative(x0 - e, u0)) / (2 * h)
        assert np.allclose(A[:, i], fd, rtol=1e-5, atol=1e-6), i
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (m.derivative(x0, u0 + e) - m.derivative(x0, u0 - e)) / (2 * h)
        assert np.allclose(B[:, j], fd, rtol=1e-5, atol=1e-6), j


def test_exact_design_model_and_three_drones():
    m = colift.Model(colift.Params(m_drones=[10.0, 10.0, 10.0]), variant="exact")
    sys = m.design_model()
    assert sys.n_states == m.n_states and sys.n_inputs == 3
    # The exact chain's constraint-breaking motions are uncontrollable but decay: stabilizable.
    K, S, E = colift.dlqr(colift.c2d(sys, 0.2), np.eye(sys.n_states), 0.004 * np.eye(3))
    assert np.abs(E).max() < 1


def test_model_argument_errors():
    with pytest.raises(colift.ColiftValueError) as e:
        colift.Model(variant="physical")
    assert e.value.key == "variant"
    with pytest.raises(colift.ColiftValueError) as e:
        colift.Model().linearize(np.zeros(9))
    assert e.value.key == "x0"
