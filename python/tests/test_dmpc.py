"""The distributed MPC from Python: on two drones Jacobi and ADMM converge to the
centralized MPC's first input; messages and bytes counted per exchange; with every message
lost each drone applies its local law (the team LQR's row on the states it reads,
recomputed here with scipy) and the stats say so."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import colift

TS = 0.2
M = 2
N = 12


@pytest.fixture(scope="module")
def sys():
    # The exact model's linearization held over 0.2 s (as the Rust tests' team model).
    return colift.c2d(colift.Model().design_model(), TS)


def random_state(rng):
    """Around hover at 2 m, the reference at 2 m (the Rust test's distribution)."""
    names = colift.state_names(M)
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


def centralized(sys, quadratic=1000.0):
    """The centralized dense MPC of the same problem: the study's weights, lifts in
    [-35, 30] N, the ball bound soft with the DMPC's smooth penalty."""
    return (
        colift.MpcBuilder(sys, N)
        .weights(np.eye(10), 0.004 * np.eye(2))
        .input_bounds([-35.0, -35.0], [30.0, 30.0])
        .state_bound(5, -1.0, 1.0, l1=1e-12, quadratic=quadratic)
        .build("central")
    )


def cold_errors(central, dmpc, seed, samples):
    """`(max |U_0 - U_0*|, info)` of `dmpc` against the centralized MPC on `samples` seeded
    random states, both reset (cold) before each."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(samples):
        x, r = random_state(rng)
        central.reset()
        uc, ci = central.step(x, r)
        assert ci.solved
        dmpc.reset()
        ud, info = dmpc.step(x, r)
        out.append((float(np.max(np.abs(uc - ud))), info))
    return out


@pytest.mark.parametrize("scheme", ["jacobi", "admm"])
def test_first_inputs_converge_to_the_centralized_mpc(sys, scheme):
    central = centralized(sys)
    # Jacobi with the fixed step 1/M: on two drones its exact line search (the default)
    # stops about 1.4e-6 N away (its slope at 0 loses its digits near the optimum; the
    # accelerated search below does not: README, distributed MPC), the fixed step reaches
    # round-off.
    weight = 0.5 if scheme == "jacobi" else None
    dmpc = colift.Dmpc(
        sys, scheme, iterations=20_000, tolerance=1e-12, warm_start=False, jacobi_weight=weight
    )
    assert (dmpc.scheme, dmpc.n_drones, dmpc.horizon) == (scheme, 2, N)
    worst = 0.0
    for sample, (err, info) in enumerate(cold_errors(central, dmpc, 20261213, 6)):
        worst = max(worst, err)
        assert err < 1e-6, (scheme, sample, info)
        # (1e-12 is below what the rounds reach: they stop at the limit, and say so.)
        assert info.fallbacks == [] and info.status in ("solved", "max_iterations")
        assert info.converged == (info.status == "solved")
        # One exchange per round plus the first: 2 (M - 1) messages each, 8 bytes a number
        # of the channel prediction (the default for Jacobi since session 10, for ADMM since
        # session 11: 2 q N + 1 numbers, q = 8; with the line search also its two
        # scalars) plus a 16-byte header.
        assert info.messages == 2 * (M - 1) * (info.rounds + 1)
        assert dmpc.prediction == "channel"
        # (ADMM's residual balancing, on by default, one summed number.)
        numbers = 2 * 8 * N + 1
        numbers += 2 if scheme == "jacobi" and weight is None else 0
        numbers += 1 if scheme == "admm" else 0
        assert info.bytes == info.messages * (8 * numbers + 16)
        assert info.dropped == 0
    print(f"{scheme}, M = 2: worst |U_0 - U_0*| = {worst:.2e} N")


@pytest.mark.parametrize(
    "kw",
    [
        dict(scheme="jacobi", jacobi_acceleration=True),
        dict(scheme="admm", rho_balance=10.0, relaxation=1.6),
        dict(scheme="jacobi", jacobi_momentum=True),
        dict(scheme="admm", admm_acceleration=True, rho=0.3, rho_ball=100.0),
    ],
)
def test_accelerated_jacobi_and_balanced_admm_reach_the_centralized_mpc(sys, kw):
    """The session-8 and session-9 settings through the binding (accelerated Jacobi,
    balanced ADMM, conjugate directions, accelerated ADMM with its ball rows weighted): on
    two drones each reaches the centralized first inputs to 1e-6 N within 2,000 rounds from
    a cold start."""
    central = centralized(sys)
    dmpc = colift.Dmpc(sys, iterations=2_000, tolerance=1e-12, warm_start=False, **kw)
    for sample, (err, info) in enumerate(cold_errors(central, dmpc, 20261214, 4)):
        assert err < 1e-6, (kw, sample, info)
        assert info.fallbacks == []


def test_noncooperative_is_not_the_team_optimum(sys):
    """The Nash iteration (each drone its own cost) is a different controller: on a state
    with the ball off centre and the inputs inside their bounds, it converges (measured:
    668 rounds) to a first input 1.6e-2 N away from the centralized one."""
    central = centralized(sys)
    nash = colift.Dmpc(sys, "noncooperative", iterations=2000, tolerance=1e-12, warm_start=False)
    x, r = np.zeros(10), np.zeros(10)
    x[5], x[6], x[7] = 0.5, 2.1, 1.9
    r[6] = r[7] = 2.0
    uc, _ = central.step(x, r)
    un, info = nash.step(x, r)
    assert info.converged and info.status == "solved" and info.fallbacks == []
    assert np.all(np.abs(uc) < 30.0) and np.max(np.abs(uc - un)) > 1e-3, (uc, un)


def local_laws_by_scipy(sys, x, r):
    """Drone i's fallback: row i of the team LQR gain (Q = I, R = 0.004 I; scipy's DARE),
    on its own states and the load's, clipped to [-35, 30] N."""
    A, B, _, _ = sys.matrices()
    Q, R = np.eye(10), 0.004 * np.eye(2)
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    names = colift.state_names(M)
    u = np.zeros(M)
    for i in (1, 2):
        reads = [names.index(s) for s in (f"z{i}_dot", f"phi{i}_dot", f"z{i}", f"phi{i}", "x_dot", "x")]
        u[i - 1] = np.clip(-sum(K[i - 1, c] * (x[c] - r[c]) for c in reads), -35.0, 30.0)
    return u


@pytest.mark.parametrize("scheme", ["jacobi", "admm"])
def test_with_every_message_lost_each_drone_applies_its_local_law(sys, scheme):
    dmpc = colift.Dmpc(sys, scheme, drop=1.0, seed=5)
    rng = np.random.default_rng(11)
    for k in range(5):
        x, r = random_state(rng)
        u, info = dmpc.step(x, r)
        assert info.fallbacks == [1, 2], info
        assert info.dropped == info.messages > 0
        assert np.allclose(u, local_laws_by_scipy(sys, x, r), rtol=1e-9, atol=1e-9), (k, u)
        assert np.array_equal(u, dmpc.local_laws(x, r))
    stats = dmpc.stats
    assert stats.samples == 5 and stats.fallback == [5, 5]
    assert stats.dropped == stats.messages
    assert "local law applied: drone 1 in 5, drone 2 in 5 of 5 samples" in stats.outcome
    # A reset forgets the counts.
    dmpc.reset()
    assert dmpc.stats.samples == 0 and dmpc.stats.outcome is None


def test_threads_give_the_synchronous_inputs(sys):
    a = colift.Dmpc(sys, "admm", iterations=30)
    b = colift.Dmpc(sys, "admm", iterations=30, mode="threads")
    rng = np.random.default_rng(2)
    for _ in range(4):
        x, r = random_state(rng)
        ua, ia = a.step(x, r)
        ub, ib = b.step(x, r)
        assert np.array_equal(ua, ub) and ia.messages == ib.messages


def test_bad_settings_name_the_key(sys):
    cases = [
        (dict(scheme="gossip"), "scheme"),
        (dict(mode="async"), "mode"),
        (dict(drop=1.5), "network.drop"),
        (dict(latency=99), "network.latency"),
        (dict(q=np.ones(9)), "q"),
        (dict(r=[0.004, -1.0]), "r"),
        (dict(iterations=0), "iterations"),
        (dict(rho=0.0), "rho"),
        (dict(rho_balance=0.5), "rho_balance"),
        (dict(rho_ball=0.0), "rho_ball"),
        (dict(lower=[0.0, 0.0], upper=[0.0, 1.0]), "lower"),
    ]
    for kw, key in cases:
        with pytest.raises(colift.ColiftValueError) as e:
            colift.Dmpc(sys, **kw)
        assert e.value.key == key, (kw, e.value)
        assert e.value.allowed
    d = colift.Dmpc(sys)
    with pytest.raises(colift.ColiftValueError) as e:
        d.step(np.full(10, np.nan), np.zeros(10))
    assert e.value.key == "x"
