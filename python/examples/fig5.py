"""The study's Fig. 5 from Python: colift's runs, an LQR designed with python-control beside
colift's, and colift's MPC as a component of a loop written here.

    python examples/fig5.py [--out fig5.png]

1. ``colift.simulate("fig5", plant="discrete")``: the MPC and the saturated LQR on the
   study's model sampled at 0.2 s, with the study's disturbances (ball set to 0.5 m at
   15 s, z1 to 1.2 m at 20 s and 2.7 m at 28 s, references 3.5 m at 30 s, 2 m at 40 s).
2. The same LQR designed with python-control (``control.dlqr`` on colift's ``c2d`` of the
   study's model) and run in a plain numpy loop with the same events: it matches colift's
   run to round-off.
3. colift's MPC stepped from the same numpy loop (``mpc.step(x, x_ref, out)``): it
   matches colift's MPC run.
4. A figure shaped like the study's: ball position with +-L, altitudes with references,
   lifts with their bounds.
"""

from __future__ import annotations

import argparse

import numpy as np

import colift

try:
    import control
except ImportError:  # pragma: no cover
    control = None


def events_at(t: float):
    """fig5's events at sample time t: (kind, state name, value)."""
    table = {
        15.0: [("set", "x", 0.5)],
        20.0: [("set", "z1", 1.2)],
        28.0: [("set", "z1", 2.7)],
        30.0: [("reference", "z1", 3.5), ("reference", "z2", 3.5)],
        40.0: [("reference", "z1", 2.0), ("reference", "z2", 2.0)],
    }
    return table.get(round(t, 9), [])


def own_loop(sysd, controller, names, duration=50.0):
    """x+ = A x + B u from the study's start, the input from controller(x, x_ref)."""
    idx = {n: i for i, n in enumerate(names)}
    x = np.zeros(10)
    x[idx["z1"]], x[idx["z2"]] = 4.5, 3.5
    r = np.zeros(10)
    r[idx["z1"]] = r[idx["z2"]] = 2.0
    steps = int(round(duration / sysd.ts))
    xs, us = np.zeros((steps, 10)), np.zeros((steps, 2))
    A, B = sysd.A, sysd.B
    for k in range(steps):
        for kind, name, value in events_at(k * sysd.ts):
            (x if kind == "set" else r)[idx[name]] = value
        u = controller(x, r)
        xs[k], us[k] = x, u
        x = A @ x + B @ u
    return xs, us


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="fig5.png", help="PNG file to write")
    a = ap.parse_args()

    # 1. colift's runs.
    sim = colift.simulate("fig5", plant="discrete")
    names = sim.state_names
    mpc_run, lqr_run = sim["mpc"], sim["lqr-sat"]
    for run in sim:
        falls = ", ".join(f"{c.t:.2f}" for c in run.crossings) or "none"
        print(f"{run.label:>8}: ball leaves the beam at t = {falls} s; peak |x| = {run.peak_ball.value:.2f} m")

    # 2. The LQR with python-control beside colift's.
    sysd = colift.c2d(colift.paper_linear(), sim.ts)
    Q, R = np.eye(10), 0.004 * np.eye(2)
    K_colift, S_colift, E_colift = colift.dlqr(sysd, Q, R)
    if control is not None:
        K_ctrl, S_ctrl, E_ctrl = control.dlqr(sysd.A, sysd.B, Q, R)
        print(f"LQR gain, colift vs python-control: max relative difference "
              f"{np.abs(K_colift - K_ctrl).max() / np.abs(K_ctrl).max():.1e}")
    else:
        print("python-control is not installed: the numpy loop uses colift's gain")
        K_ctrl = K_colift
    lo, hi = np.array([-35.0, -35.0]), np.array([30.0, 30.0])
    xs_lqr, us_lqr = own_loop(sysd, lambda x, r: np.clip(-K_ctrl @ (x - r), lo, hi), names)
    d_lqr = np.abs(xs_lqr - lqr_run.x).max()
    print(f"saturated LQR, numpy loop with python-control's gain vs colift's run: max |dx| = {d_lqr:.1e}")

    # 3. colift's MPC as a component of the numpy loop.
    mpc = colift.Mpc.study(ts=sim.ts)
    out = np.zeros(2)
    xs_mpc, us_mpc = own_loop(sysd, lambda x, r: mpc.step(x, r, out)[0].copy(), names)
    d_mpc = np.abs(xs_mpc - mpc_run.x).max()
    print(f"MPC, numpy loop vs colift's run: max |dx| = {d_mpc:.1e}")

    # 4. The figure.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    L = sim.half_length
    fig, axes = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    t = mpc_run.t
    ix, iz1, iz2 = names.index("x"), names.index("z1"), names.index("z2")
    ax = axes[0]
    ax.plot(t, mpc_run.x[:, ix], label="MPC (colift)")
    ax.plot(t, lqr_run.x[:, ix], label="LQR sat. (colift)")
    ax.plot(t, xs_lqr[:, ix], "k:", lw=1, label="LQR sat. (python-control gain, numpy loop)")
    for s in (L, -L):
        ax.axhline(s, color="r", ls="--", lw=0.8)
    ax.set_ylabel("ball x [m]")
    ax.set_ylim(-3 * L, 3 * L)
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[1]
    for i, lab in ((iz1, "z1"), (iz2, "z2")):
        ax.plot(t, mpc_run.x[:, i], label=f"{lab} MPC")
        ax.plot(t, lqr_run.x[:, i], label=f"{lab} LQR sat.")
    ax.plot(t, mpc_run.x_ref[:, iz1], "k--", lw=0.8, label="reference")
    ax.set_ylabel("altitude [m]")
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    ax = axes[2]
    for j, lab in enumerate(sim.input_names):
        ax.step(t, mpc_run.u[:, j], where="post", label=f"{lab} MPC")
        ax.step(t, lqr_run.u[:, j], where="post", label=f"{lab} LQR sat.")
    for s in (30.0, -35.0):
        ax.axhline(s, color="r", ls="--", lw=0.8)
    ax.set_ylabel("lift deviation [N]")
    ax.set_xlabel("t [s]")
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    for ax in axes:
        for te in (15.0, 20.0, 28.0, 30.0, 40.0):
            ax.axvline(te, color="grey", lw=0.5, alpha=0.6)
    fig.suptitle("Fig. 5 (study's model, discrete plant): MPC and saturated LQR, from colift in Python")
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
