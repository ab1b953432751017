#!/usr/bin/env bash
# Instructions per MPC step (callgrind), dense against sparse, on the configurations of
# `cargo bench --bench sparse -- table` (the same closed-loop states, in run order): the
# median and p99 over each run's steps, the cold first step, and the median of a sample
# whose model changed (the controller built for it, then its step). Counts do not depend
# on the machine's load.
#   bash benches/sparse_callgrind.sh [CARGO PROFILE ARGS, e.g. --profile test]
#   SPARSE_BIN=path/to/sparse-bench   a given build (e.g. a copy of the one before a change)
#   SPARSE_CONFIGS=2x12,16x50         other configurations (drones x horizon)
#   SPARSE_RUN=10                     samples per closed-loop run (default 40)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "sparse_callgrind.sh: valgrind not found, skipped"; exit 0; }
bin=${SPARSE_BIN:-}
[ -n "$bin" ] || bin=$(cargo bench --bench sparse --no-run "$@" --message-format=json 2>/dev/null \
  | python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "sparse" and m.get("executable"):
        print(m["executable"])')
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# One valgrind run per measured function (several --toggle-collect in one run left the
# sparse dumps empty), one dump per return.
for f in dense_step sparse_step dense_varying sparse_varying; do
  valgrind --tool=callgrind --collect-atstart=no --toggle-collect="sparse::callgrind_$f" \
    --dump-after="sparse::callgrind_$f" --callgrind-out-file="$out/cg-$f.%p" "$bin" callgrind \
    2>/dev/null >"$out/configs"
done
python3 - "$out" <<'PY'
import glob, os, re, sys
out = sys.argv[1]
configs = [tuple(map(int, l.split())) for l in open(os.path.join(out, "configs")) if l.strip()]
counts = {k: [] for k in ["dense_step", "sparse_step", "dense_varying", "sparse_varying"]}
for path in glob.glob(os.path.join(out, "cg-*")):
    text = open(path, errors="replace").read(4000)
    t = re.search(r"Trigger: --dump-after=sparse::callgrind_(\w+)", text)
    m = re.search(r"^(?:summary|totals): (\d+)", text, re.M)
    pm = re.search(r"^part: (\d+)", text, re.M)
    if t and m and pm and t.group(1) in counts:
        counts[t.group(1)].append((int(pm.group(1)), int(m.group(1))))
for k in counts:
    counts[k] = [v for _, v in sorted(counts[k])]
pos = {k: 0 for k in counts}
def take(k, n):
    v = counts[k][pos[k]:pos[k] + n]
    pos[k] += n
    return v
q = lambda v, p: sorted(v)[round((len(v) - 1) * p)] if v else None
f = lambda x: "-" if x is None else f"{x:,}"
print("| drones | horizon | dense median | dense p99 | dense cold | sparse median | sparse p99 | sparse cold | sparse median / N | changing model: dense | changing model: sparse |")
print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for team, horizon, nd, ns, vd, vs in configs:
    d, s = take("dense_step", nd), take("sparse_step", ns)
    dv, sv = take("dense_varying", vd), take("sparse_varying", vs)
    per = q(s, 0.5) // horizon if s else None
    print(f"| {team} | {horizon} | {f(q(d, .5))} | {f(q(d, .99))} | {f(d[0] if d else None)} | "
          f"{f(q(s, .5))} | {f(q(s, .99))} | {f(s[0] if s else None)} | {f(per)} | {f(q(dv, .5))} | {f(q(sv, .5))} |")
PY
