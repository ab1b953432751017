"""colift's exported QpFile JSON (one per step, rows G z <= upper) to the flat file the
DAQP harness reads: n, m, steps, nu; H, G (row-major), row weights (inf: hard); then per
step f, upper and colift's z_0 (nu entries)."""
import glob, json, os, struct, sys

src, out, nu = sys.argv[1], sys.argv[2], int(sys.argv[3])
files = sorted(glob.glob(os.path.join(src, "*.json")))
first = json.load(open(files[0]))
n, m = len(first["h"]), len(first["g"])
inf = float("inf")
weights = [s["l1"] if s["type"] == "soft" else inf for s in first["softness"]]
vals = [n, m, len(files), nu]
vals += [v for row in first["h"] for v in row]
vals += [v for row in first["g"] for v in row]
vals += weights
for path in files:
    q = json.load(open(path))
    assert q["h"] == first["h"] and q["g"] == first["g"], path
    assert all(v is None for v in q["lower"]), path
    vals += q["f"] + [inf if v is None else v for v in q["upper"]] + q["solution"][:nu]
open(out, "wb").write(struct.pack(f"<{len(vals)}d", *vals))
print(f"{len(files)} QPs, n = {n}, m = {m}, soft rows {sum(w != inf for w in weights)}")
