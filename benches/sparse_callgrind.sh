#!/usr/bin/env bash
# Instructions per MPC step (callgrind), dense against sparse, on the configurations of
# `cargo bench --bench sparse -- table` (the same closed-loop states, in run order): the
# median and p99 over each run's steps. Counts do not depend on the machine's load.
#   bash benches/sparse_callgrind.sh [CARGO PROFILE ARGS, e.g. --profile test]
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "sparse_callgrind.sh: valgrind not found, skipped"; exit 0; }
bin=$(cargo bench --bench sparse --no-run "$@" --message-format=json 2>/dev/null \
  | python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "sparse" and m.get("executable"):
        print(m["executable"])')
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for f in dense sparse; do
  sym="sparse::callgrind_${f}_step"
  valgrind --tool=callgrind --collect-atstart=no --toggle-collect="$sym" --dump-after="$sym" \
    --callgrind-out-file="$out/$f.%p" "$bin" callgrind 2>/dev/null >"$out/$f.configs"
done
python3 - "$out" <<'PY'
import glob, os, re, sys
out = sys.argv[1]
configs = [tuple(map(int, l.split())) for l in open(os.path.join(out, "dense.configs")) if l.strip()]
counts = {}
for name in ["dense", "sparse"]:
    c = []
    for path in glob.glob(os.path.join(out, name + ".*")):
        if path.endswith(".configs"):
            continue
        text = open(path, errors="replace").read()
        m = re.search(r"^(?:summary|totals): (\d+)", text, re.M)
        pm = re.search(r"^part: (\d+)", text, re.M)
        if m and pm and "dump-after" in text[:3000]:
            c.append((int(pm.group(1)), int(m.group(1))))
    c.sort()
    counts[name] = [v for _, v in c]
print("| drones | horizon | dense median | dense p99 | sparse median | sparse p99 | sparse median / N |")
print("|---:|---:|---:|---:|---:|---:|---:|")
pos = {"dense": 0, "sparse": 0}
for team, horizon, steps in configs:
    row = []
    for name in ["dense", "sparse"]:
        v = sorted(counts[name][pos[name]:pos[name] + steps])
        pos[name] += steps
        q = lambda p: v[round((len(v) - 1) * p)] if v else 0
        row += [q(0.5), q(0.99)]
    print(f"| {team} | {horizon} | {row[0]:,} | {row[1]:,} | {row[2]:,} | {row[3]:,} | {row[2] // horizon:,} |")
PY
