#!/usr/bin/env bash
# Instructions per step (callgrind) on the 250 fig5 steps: median, p99, worst and the cold
# first step, for colift's MPC (N = 12, soft ball bound, the whole Controller::step) and LQR.
# Instruction counts do not depend on the machine's load, so they compare across runs.
#   bash benches/callgrind.sh            (needs valgrind)
#   STEPS_BIN=path/to/steps bash benches/callgrind.sh   (a given build of the steps bench,
#                                        e.g. a copy of the one before a change)
#   bash benches/callgrind.sh each-cold  (every MPC step solved cold: the controller reset
#                                        before it, the reset not counted; the argument goes
#                                        to the steps bench, which builds before session 9
#                                        ignore)
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "callgrind.sh: valgrind not found, skipped"; exit 0; }
bin=${STEPS_BIN:-}
[ -n "$bin" ] || bin=$(cargo bench --bench steps --no-run --message-format=json 2>/dev/null \
  | python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "steps" and m.get("executable"):
        print(m["executable"])')
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# One profile dump per return of each controller's step.
for f in mpc lqr; do
  case $f in
    mpc) sym='<colift::control::mpc::Mpc as colift::control::Controller>::step' ;;
    lqr) sym='<colift::control::lqr::LqrController as colift::control::Controller>::step' ;;
  esac
  valgrind --tool=callgrind --collect-atstart=no --toggle-collect="$sym" --dump-after="$sym" \
    --callgrind-out-file="$out/$f.%p" "$bin" callgrind "$@" 2>/dev/null >/dev/null
done
python3 - "$out" <<'PY'
import glob, os, re, sys
out = sys.argv[1]
for name, label in [("mpc", "MPC step"), ("lqr", "LQR step")]:
    counts = []
    for path in glob.glob(os.path.join(out, name + ".*")):
        part = re.search(r"\.(\d+)$", path)
        text = open(path).read()
        if "dump-after" not in text[:3000]:
            continue
        m = re.search(r"^(?:summary|totals): (\d+)", text, re.M)
        pm = re.search(r"^part: (\d+)", text, re.M)
        if m and pm:
            counts.append((int(pm.group(1)), int(m.group(1))))
    counts.sort()
    # The last 250: the tool's own pass (the fig5 run that makes the states steps too).
    v = [c for _, c in counts][-250:]
    if not v:
        print(f"{label}: no dumps"); continue
    cold = v[0]
    s = sorted(v)
    q = lambda p: s[round((len(s) - 1) * p)]
    print(f"{label}: {len(v)} steps, instructions median {q(0.5):,}, p99 {q(0.99):,}, worst {s[-1]:,}, cold first {cold:,}, mean {sum(v)//len(v):,}")
PY
