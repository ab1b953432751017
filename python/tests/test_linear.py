"""c2d, dare and dlqr against python-control and scipy on seeded random systems, to 1e-9
relative (Frobenius norm of the difference over the norm of the reference)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import colift

control = pytest.importorskip("control")

RTOL = 1e-9
SEEDS = range(40)


def rel(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def random_system(seed: int, discrete_scale: float = 1.0):
    """A random (A, B, Q, R, S-free) problem: n 1..8 states, m 1..3 inputs, A scaled so
    some modes are unstable, Q = M M' + 0.1 I, R = N N' + 0.5 I (well posed)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    m = int(rng.integers(1, min(n, 3) + 1))
    A = rng.normal(size=(n, n)) * discrete_scale / np.sqrt(n)
    B = rng.normal(size=(n, m))
    M = rng.normal(size=(n, n))
    N = rng.normal(size=(m, m))
    Q = M @ M.T + 0.1 * np.eye(n)
    R = N @ N.T + 0.5 * np.eye(m)
    return A, B, Q, R


def sorted_poles(p):
    p = np.asarray(p)
    return p[np.lexsort((p.imag, p.real))]


@pytest.mark.parametrize("seed", SEEDS)
def test_c2d_matches_control_and_scipy(seed):
    rng = np.random.default_rng(1000 + seed)
    n, m = int(rng.integers(1, 9)), int(rng.integers(1, 4))
    p = int(rng.integers(1, 4))
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(p, n))
    D = rng.normal(size=(p, m))
    ts = float(rng.uniform(0.01, 0.5))
    ours = colift.c2d(colift.ContinuousSystem(A, B, C, D), ts)
    theirs = control.c2d(control.ss(A, B, C, D), ts, method="zoh")
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((A, B, C, D), ts, method="zoh")
    assert ours.ts == ts
    for got, want_ctrl, want_scipy in (
        (ours.A, theirs.A, ad),
        (ours.B, theirs.B, bd),
        (ours.C, theirs.C, cd),
        (ours.D, theirs.D, dd),
    ):
        assert rel(got, want_ctrl) <= RTOL
        assert rel(got, want_scipy) <= RTOL


@pytest.mark.parametrize("seed", SEEDS)
def test_dare_matches_scipy_and_control(seed):
    A, B, Q, R = random_system(seed, discrete_scale=1.3)
    X, L, G = colift.dare(A, B, Q, R)
    want = scipy.linalg.solve_discrete_are(A, B, Q, R)
    assert rel(X, want) <= RTOL
    Xc, Lc, Gc = control.dare(A, B, Q, R)
    assert rel(X, Xc) <= RTOL
    assert rel(G, Gc) <= RTOL
    assert rel(sorted_poles(L), sorted_poles(Lc)) <= RTOL
    # The gain from its definition, and a stable closed loop.
    K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
    assert rel(G, K) <= RTOL
    assert np.max(np.abs(np.linalg.eigvals(A - B @ G))) < 1


@pytest.mark.parametrize("seed", SEEDS[:20])
def test_dare_with_cross_term(seed):
    A, B, _, _ = random_system(2000 + seed, discrete_scale=1.2)
    n, m = B.shape
    rng = np.random.default_rng(3000 + seed)
    # [[Q, S], [S', R]] positive definite by construction.
    W = rng.normal(size=(n + m, n + m))
    J = W @ W.T + 0.1 * np.eye(n + m)
    Q, S, R = J[:n, :n], J[:n, n:], J[n:, n:] + 0.5 * np.eye(m)
    res = colift.dare(A, B, Q, R, S=S)
    want = scipy.linalg.solve_discrete_are(A, B, Q, R, s=S)
    assert rel(res.X, want) <= RTOL
    Xc, _, Gc = control.dare(A, B, Q, R, S)
    assert rel(res.X, Xc) <= RTOL
    assert rel(res.G, Gc) <= RTOL


@pytest.mark.parametrize("seed", SEEDS)
def test_dlqr_matches_control(seed):
    A, B, Q, R = random_system(4000 + seed, discrete_scale=1.3)
    K, S, E = colift.dlqr(A, B, Q, R)
    Kc, Sc, Ec = control.dlqr(A, B, Q, R)
    assert rel(K, Kc) <= RTOL
    assert rel(S, Sc) <= RTOL
    assert rel(sorted_poles(E), sorted_poles(Ec)) <= RTOL
    # The system form gives the same design.
    res = colift.dlqr(colift.DiscreteSystem(A, B, 0.1), Q, R)
    assert np.array_equal(res.K, K)
    assert res.residual < 1e-12


def test_study_lqr_matches_control():
    """The study's design: its model at Ts = 0.2 s, Q = I, R = 0.004 I."""
    sys = colift.c2d(colift.paper_linear(), 0.2)
    K, S, E = colift.dlqr(sys, np.eye(10), 0.004 * np.eye(2))
    Kc, Sc, _ = control.dlqr(control.ss(sys.A, sys.B, sys.C, sys.D, 0.2), np.eye(10), 0.004 * np.eye(2))
    assert rel(K, Kc) <= RTOL
    assert rel(S, Sc) <= RTOL
    assert np.max(np.abs(E)) < 1


def test_named_results():
    A, B, Q, R = random_system(7)
    d = colift.dare(A, B, Q, R)
    assert d.P is not None and np.array_equal(d.P, d.X) and np.array_equal(d.K, d.G)
    assert len(d) == 3 and np.array_equal(d[0], d.X) and np.array_equal(d[-1], d.G)
    assert d.spectral_radius < 1 and d.residual < 1e-12
    lq = colift.dlqr(A, B, Q, R)
    assert np.array_equal(lq.P, lq.S) and np.array_equal(lq[0], lq.K)


def test_ctrb_obsv():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 2))
    C = rng.normal(size=(1, 4))
    assert rel(colift.ctrb(A, B), control.ctrb(A, B)) <= RTOL
    assert rel(colift.obsv(A, C), control.obsv(A, C)) <= RTOL
