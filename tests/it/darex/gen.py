"""Generates tests/it/darex/darex.json: the DAREX collection (Abels and Benner, "DAREX - a
collection of benchmark examples for discrete-time algebraic Riccati equations", SLICOT
routine BB02AD), default parameters, with the closed-form solutions BB02AD gives and the
solution of scipy.linalg.solve_discrete_are as an independent reference.

Data: the numbers of BB02AD.f (SLICOT/SLICOT-Reference, src/BB02AD.f) and its data files
benchmark_data/BB021{05,06,07,08,10,11,13}.dat, transcribed; matrices are stored row-major.
Run offline (python3 gen.py DATADIR > darex.json); scipy's version is recorded in the file.
"""
import json, sys
import numpy as np
import scipy
from scipy.linalg import solve_discrete_are

DATA = sys.argv[1]


def tokens(nr):
    with open(f"{DATA}/BB021{nr:02d}.dat") as f:
        return [float(t.replace("D", "E")) for t in f.read().split()]


def take(tok, rows, cols):
    out = np.array(tok[: rows * cols]).reshape(rows, cols)
    del tok[: rows * cols]
    return out


def z(*shape):
    return np.zeros(shape)


ex = []


def add(nr, note, a, b, q, r, s=None, x=None):
    ex.append(dict(id=nr, note=note, a=a, b=b, q=q, r=r, s=s, x=x))


# 1.1 Van Dooren 1981, Ex. II: singular R
a = np.array([[2.0, -1], [1, 0]]); b = np.array([[1.0], [0]]); c = np.array([[0.0, 1]])
add("1.1", "Van Dooren 1981, Ex. II: singular R", a, b, c.T @ c, z(1, 1), x=np.eye(2))
# 1.2 Ionescu/Weiss 1992: singular R, nonzero S
a = np.array([[0.0, 1], [0, -1]]); b = np.array([[1.0, 0], [2, 1]])
r = np.array([[9.0, 3], [3, 1]]); q = np.array([[-4.0, -4], [-4, 7]]) / 11
s = np.array([[3.0, 1], [-1, 7]])
add("1.2", "Ionescu/Weiss 1992: singular R, nonzero S", a, b, q, r, s=s)
# 1.3 Jonckheere 1981
a = np.array([[0.0, 1], [0, 0]]); b = np.array([[0.0], [1]])
q = np.array([[1.0, 2], [2, 4]])
add("1.3", "Jonckheere 1981: (A,B) controllable, no solution X <= 0", a, b, q, np.eye(1),
    x=np.array([[1, 2], [2, 2 + np.sqrt(5)]]))
# 1.4 Sun 1998: R singular, Q indefinite
a = z(3, 3); a[0, 1] = 0.1; a[1, 2] = 0.01
b = z(3, 2); b[0, 0] = 1; b[2, 1] = 1
r = np.diag([0.0, 1]); q = np.diag([1e5, 1e3, -10])
add("1.4", "Sun 1998: R singular, Q indefinite", a, b, q, r, x=np.diag([1e5, 1e3, 0]))
# 1.5 - 1.8 from data files
t = tokens(5); a = take(t, 4, 4); b = take(t, 4, 2)
q = z(4, 4); q[0, 0] = 1.87; q[3, 0] = q[0, 3] = -0.244; q[1, 1] = 0.744
q[2, 1] = q[1, 2] = 0.205; q[2, 2] = 0.589; q[3, 3] = 1.048
add("1.5", "Ackerson/Fu 1970: satellite control", a, b, q, np.eye(2))
t = tokens(6); a = take(t, 4, 4); b = take(t, 4, 2)
add("1.6", "Litkouhi 1983: slow and fast modes", a, b, 0.01 * np.eye(4), np.eye(2))
t = tokens(7); a = take(t, 4, 4); b = take(t, 4, 4)
c = np.triu(np.ones((4, 4))); c[0, 2] = 2; c[0, 3] = 4; c[1, 3] = 2
q0 = np.array([[2.0, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 2, 0], [0, 0, 0, 0]])
add("1.7", "Lu/Lin 1993, Ex. 4.3", a, b, c.T @ q0 @ c, np.eye(4))
t = tokens(8); a = take(t, 5, 5); b = take(t, 5, 2)
add("1.8", "Gajic/Shen 1993, Sec. 2.7.4: chemical plant", a, b, np.eye(5), np.eye(2))
# 1.9 Davison/Wang 1974: nonzero S
a = z(6, 6); a[0, 1] = a[1, 2] = a[3, 4] = a[4, 5] = 1
b = z(6, 2); b[2, 0] = 1; b[5, 1] = 1
c = z(2, 6); c[0, 0] = c[0, 1] = c[1, 3] = 1; c[1, 4] = -1
s = z(6, 2); s[0, 0] = s[1, 0] = s[3, 0] = 1; s[4, 0] = -1
add("1.9", "Davison/Wang 1974: nonzero S", a, b, c.T @ c, np.diag([3.0, 1]), s=s)
# 1.10 Patnaik et al. 1980: tubular ammonia reactor
t = tokens(10); a = take(t, 9, 9); b = take(t, 9, 3)
c = z(2, 9); c[0, 0] = 1; c[1, 4] = 1
add("1.10", "Patnaik et al. 1980: tubular ammonia reactor", a, b, c.T @ (50 * np.eye(2)) @ c,
    np.eye(3))
# 1.11 Sima 1996, Sec. 1.2.2: paper machine with error integrators
t = tokens(11); a = take(t, 11, 11); b = take(t, 11, 2); a[9, 9] = 1; a[10, 10] = 1
c = z(4, 11); c[0, 5] = 15; c[1, 6] = 7; c[1, 7] = -5.357; c[1, 8] = -3.943
c[2, 9] = 1; c[3, 10] = 1
q0 = np.diag([0.5, 5, 0.5, 5])
add("1.11", "Sima 1996, Sec. 1.2.2: paper machine, error integrators", a, b, c.T @ q0 @ c,
    np.diag([400.0, 700]))
# 1.12 Sima 1996, Ex. 2.6: paper machine with disturbances
a = z(13, 13)
for i in range(10):
    a[i, i + 1] = 1
a[5, 6] = 0; a[7, 8] = 0; a[11, 11] = 1; a[12, 12] = 1; a[11, 0] = -3.318
a[12, 0] = -1.5484; a[5, 5] = 0.7788; a[7, 6] = -0.4724; a[12, 6] = 0.3981
a[7, 7] = 1.3746; a[12, 7] = 0.5113; a[12, 8] = 5.7865; a[10, 10] = 0.8071
b = z(13, 2); b[5, 0] = 1; b[7, 1] = 1
c = z(4, 13); c[0, 0] = 3.318; c[1, 0] = 1.5484; c[1, 6] = -0.3981; c[1, 7] = -0.5113
c[1, 8] = -5.7865; c[2, 11] = 1; c[3, 12] = 1
add("1.12", "Sima 1996, Ex. 2.6: paper machine with disturbances", a, b, c.T @ q0 @ c,
    np.diag([400.0, 700]))
# 1.13 Katayama et al. 1985: power plant
t = tokens(13)
a = z(26, 26); b = z(26, 6); c = z(12, 26)
a[:20, :20] = take(t, 20, 20); b[:20, :] = take(t, 20, 6); c[:6, :20] = take(t, 6, 20)
for i in range(6):
    a[20 + i, 20 + i] = 1; c[6 + i, 20 + i] = 1
q0 = z(12, 12)
for i in range(6, 12):
    q0[i, i] = t.pop(0)
r = np.diag([t.pop(0) for _ in range(6)])
assert not t, "1.13: data left over"
a[20:, :20] = -c[:6, :20]
add("1.13", "Katayama et al. 1985: power plant", a, b, c.T @ q0 @ c, r)
# 2.1 Laub 1979, Ex. 2, R = 1e6
eps = 1e6
a = np.array([[4.0, 3], [-4.5, -3.5]]); b = np.array([[1.0], [-1]]); q = np.array([[9.0, 6], [6, 4]])
add("2.1", "Laub 1979, Ex. 2: uncontrollable-unobservable data (R = 1e6)", a, b, q,
    np.array([[eps]]), x=(1 + np.sqrt(1 + 4 * eps)) / 2 * q)
# 2.2 Laub 1979, Ex. 3, eps = 1e6
a = np.diag([0.9512, 0.9048]); b = np.array([[4.877, 4.877], [-1.1895, 3.569]])
add("2.2", "Laub 1979, Ex. 3: ill-conditioned R (eps = 1e6)", a, b, np.diag([0.005, 0.02]),
    np.diag([1 / (3 * eps), 3 * eps]))
# 2.3 badly scaled, eps = 1e6
a = np.array([[0.0, eps], [0, 0]]); b = np.array([[0.0], [1]])
add("2.3", "increasingly badly scaled system (eps = 1e6)", a, b, np.eye(2), np.eye(1),
    x=np.diag([1, 1 + eps * eps]))
# 2.4 Petkov et al. 1989, eps = 1e6
v = np.eye(3) - 2 / 3 * np.ones((3, 3))
a = v @ np.diag([0.0, 1, 3]) @ v
add("2.4", "Petkov et al. 1989: bad scaling (eps = 1e6)", a, np.eye(3), eps * v.T @ v,
    eps * np.eye(3),
    x=v @ np.diag([eps, eps * (1 + np.sqrt(5)) / 2, eps * (9 + np.sqrt(85)) / 2]) @ v)
# 2.5 Pappas et al. 1980, tau = 1e8, D = K = 1, r = 0.25
tau, dd, kk, rr = 1e8, 1.0, 1.0, 0.25
temp = dd / tau; beta = kk * temp; alpha = 1 - temp
a = z(4, 4); a[0, 0] = alpha
for i in range(3):
    a[i + 1, i] = 1
b = z(4, 1); b[0, 0] = beta
c = z(1, 4); c[0, 3] = 1
x = np.eye(4); b2 = beta * beta; t2 = rr * (alpha + 1) * (alpha - 1) + b2
x[0, 0] = (t2 + np.sqrt(t2 * t2 + 4 * b2 * rr)) / 2 / b2
add("2.5", "Pappas et al. 1980: process control of a paper machine (tau = 1e8)", a, b, c.T @ c,
    np.array([[rr]]), x=x)
# 4.1 Pappas et al. 1980, Ex. 3, n = 100, r = 1
n = 100
a = np.eye(n, k=1); b = z(n, 1); b[n - 1, 0] = 1
add("4.1", "Pappas et al. 1980, Ex. 3 (n = 100)", a, b, np.eye(n), np.eye(1),
    x=np.diag(np.arange(1.0, n + 1)))

out = []
for e in ex:
    try:
        ref = solve_discrete_are(e["a"], e["b"], e["q"], e["r"], s=e["s"])
        ref = ref.tolist() if np.all(np.isfinite(ref)) else None
        why = None
    except Exception as err:  # noqa: BLE001 - scipy's refusal is recorded as data
        ref, why = None, str(err)
    d = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in e.items()}
    d["scipy"] = ref
    d["scipy_error"] = why
    out.append(d)
json.dump({"generator": "tests/it/darex/gen.py", "scipy": scipy.__version__,
           "examples": out}, sys.stdout, indent=None)
