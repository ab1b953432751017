"""What calling a colift controller's step from Python costs over the Rust step itself.

Controllers (``--controllers``, default all): ``mpc`` (the study's dense MPC), ``sparse``
(the same problem on the Riccati interior point), ``offset-free`` (the offset-free MPC
on the disturbance model, fed the camera, both altitudes and cable angle 1), ``dmpc``
(the distributed MPC, ADMM, 10 rounds a sample, two drones). The states are those of the
fig5 MPC run (250 steps, in run order, so the warm start behaves as in the run; the
offset-free MPC gets their measurements ``C x``). Three loops over them, each from a
reset controller:

* ``rust``: ``time_steps`` -- the Rust step in a Rust loop (no binding; under callgrind
  only that loop, ``rust_steps``, is counted);
* ``python``: ``u, info = c.step(x, x_ref)`` (a new output array per step);
* ``python-out``: ``u, info = c.step(x, x_ref, out)`` (a preallocated output array).

Timing (default): the loops alternate ``--repeat`` times; per step, the median and the
minimum over the repetitions, and the overhead = python - rust from the medians and from
the minima. Times on a shared machine are noisy; ``--instructions`` counts instructions
instead (valgrind's callgrind, deterministic): each loop runs under callgrind with 1 and
with 1 + ``--reps`` passes, and the difference per step is the loop's cost.

    python bench/step_overhead.py [--controllers mpc,sparse,offset-free,dmpc]
        [--repeat 200] [--instructions [--reps 5]] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

import colift

LOOPS = ("rust", "python", "python-out")
CONTROLLERS = ("mpc", "sparse", "offset-free", "dmpc")
# The offset-free MPC's measurements (as in python/tests/test_offset_free.py).
SENSORS = [("ball_camera", 0.01), ("altitude1", 0.01), ("altitude2", 0.01), ("cable_angle1", 0.005)]


def fig5_states():
    run = colift.simulate("fig5")["mpc"]
    return np.ascontiguousarray(run.x), np.ascontiguousarray(run.x_ref), run


def make(name: str, X: np.ndarray):
    """The controller and the rows of its first argument (states, or measurements)."""
    if name == "mpc":
        return colift.Mpc.study(), X
    if name == "sparse":
        return colift.SparseMpc.study(), X
    if name == "offset-free":
        dm = colift.DisturbanceModel.load_and_bias()
        sensors = colift.SensorSet(2, SENSORS)
        q_x = np.diag([1e-4] * 5 + [1e-6] * 5)
        q_d = np.diag([100.0, 1e-3, 1.0, 1.0])
        return colift.OffsetFreeMpc(dm, sensors, q_x, q_d), np.ascontiguousarray(X @ sensors.C.T)
    if name == "dmpc":
        return colift.Dmpc(colift.c2d(colift.paper_linear(), 0.2), "admm"), X
    raise SystemExit(f"unknown controller {name!r}: one of {', '.join(CONTROLLERS)}")


def loop_python(c, xs, rs):
    c.reset()
    step = c.step
    t0 = time.perf_counter_ns()
    for x, r in zip(xs, rs):
        step(x, r)
    return time.perf_counter_ns() - t0


def loop_python_out(c, xs, rs, out):
    c.reset()
    step = c.step
    t0 = time.perf_counter_ns()
    for x, r in zip(xs, rs):
        step(x, r, out)
    return time.perf_counter_ns() - t0


def timing(name: str, repeat: int) -> dict:
    X, R, run = fig5_states()
    c, A = make(name, X)
    xs, rs = list(A), list(R)  # row views: contiguous float64, read in place
    out = np.zeros(2)
    k = len(xs)
    if name == "mpc":
        # The Python loop's steps give the same inputs as the run's (a check, not a timing).
        c.reset()
        for j in range(k):
            u, _ = c.step(xs[j], rs[j])
            assert np.array_equal(u, run.u[j]), f"step {j}: {u} != {run.u[j]}"
    res = {m: [] for m in LOOPS}
    for _ in range(repeat):
        res["rust"].append(c.time_steps(A, R) / k)
        res["python"].append(loop_python(c, xs, rs) / k)
        res["python-out"].append(loop_python_out(c, xs, rs, out) / k)
    summary = {m: {"median_ns": float(np.median(v)), "min_ns": float(np.min(v))} for m, v in res.items()}
    for m in ("python", "python-out"):
        d = np.array(res[m]) - np.array(res["rust"])
        summary[m]["overhead_median_ns"] = float(np.median(d))
        summary[m]["overhead_min_ns"] = summary[m]["min_ns"] - summary["rust"]["min_ns"]
    summary["steps"] = k
    summary["repeat"] = repeat
    return summary


def run_mode(name: str, mode: str, passes: int) -> None:
    """One loop of one controller, ``passes`` times (what runs under callgrind)."""
    X, R, _ = fig5_states()
    c, A = make(name, X)
    xs, rs = list(A), list(R)
    out = np.zeros(2)
    for _ in range(passes):
        if mode == "rust":
            c.time_steps(A, R)
        elif mode == "python":
            loop_python(c, xs, rs)
        else:
            loop_python_out(c, xs, rs, out)


def callgrind_total(name: str, mode: str, passes: int) -> int:
    with tempfile.TemporaryDirectory() as d:
        outfile = os.path.join(d, "cg.out")
        # The Rust loop is counted alone (its function); a Python loop is counted whole
        # (interpreter, binding and step), the set-up cancelling in the difference.
        select = ["--toggle-collect=*rust_steps*"] if mode == "rust" else []
        cmd = [
            "valgrind", "--tool=callgrind", f"--callgrind-out-file={outfile}", *select,
            sys.executable, os.path.abspath(__file__), "--controllers", name, "--mode", mode, "--passes", str(passes),
        ]
        # One BLAS thread: idle worker threads would add instructions that vary run to run.
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        p = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if p.returncode != 0:
            raise RuntimeError(p.stderr[-2000:])
        m = re.search(r"Collected : (\d+)", p.stderr)
        if not m:
            raise RuntimeError("no instruction count in valgrind's output")
        return int(m.group(1))


def instructions(name: str, reps: int) -> dict:
    k = len(fig5_states()[0])
    out = {}
    for mode in LOOPS:
        one = callgrind_total(name, mode, 1)
        many = callgrind_total(name, mode, 1 + reps)
        out[mode] = {"instructions_per_step": (many - one) / (reps * k)}
    for mode in ("python", "python-out"):
        out[mode]["overhead_instructions_per_step"] = (
            out[mode]["instructions_per_step"] - out["rust"]["instructions_per_step"]
        )
    out["steps"] = k
    out["reps"] = reps
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--repeat", type=int, default=200)
    ap.add_argument("--instructions", action="store_true", help="count instructions with callgrind")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--json", help="write the figures to this file")
    ap.add_argument("--mode", help=argparse.SUPPRESS)
    ap.add_argument("--passes", type=int, default=1, help=argparse.SUPPRESS)
    a = ap.parse_args()
    names = [n for n in a.controllers.split(",") if n]
    if a.mode:
        run_mode(names[0], a.mode, a.passes)
        return
    if a.instructions and shutil.which("valgrind") is None:
        sys.exit("--instructions needs valgrind")
    result = {}
    for name in names:
        t = timing(name, a.repeat)
        result[name] = {"timing": t}
        print(f"{name}: fig5, {t['steps']} steps x {t['repeat']} repetitions (ns per step)")
        print(f"{'loop':<12}{'median':>10}{'min':>10}{'overhead med':>14}{'overhead min':>14}")
        for m in LOOPS:
            r = t[m]
            print(
                f"{m:<12}{r['median_ns']:>10.0f}{r['min_ns']:>10.0f}"
                f"{r.get('overhead_median_ns', float('nan')):>14.0f}{r.get('overhead_min_ns', float('nan')):>14.0f}"
            )
        if a.instructions:
            ins = instructions(name, a.reps)
            result[name]["instructions"] = ins
            print(f"instructions per step (callgrind, {ins['reps']} passes)")
            for m in LOOPS:
                r = ins[m]
                extra = r.get("overhead_instructions_per_step")
                print(f"{m:<12}{r['instructions_per_step']:>10.0f}" + ("" if extra is None else f"   overhead {extra:.0f}"))
        print()
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
