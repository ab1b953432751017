#!/usr/bin/env bash
# Instructions per drone per sample of the distributed MPC (callgrind): `colift team-bench`
# runs one scheme on team-M for a few samples with only the DMPC's step counted (the
# bench's recording wrapper around `Dmpc::step`: every drone's local work and the exchange,
# synchronous mode), then the count is divided by M and by the samples. Instruction counts
# do not depend on the machine's load. Prints, per team size, the per-drone count per
# sample and per round, and the functions where the instructions go (inclusive, per drone
# per sample).
#   bash benches/team_callgrind.sh [TEAMS] [HORIZON] [SCHEME] [ITERATIONS] [SECONDS] [PREDICTION]
#   (defaults: 8,64  12  jacobi  10  3  auto: the ball displaced at 2 s, so the last samples
#   run to the iteration limit; PREDICTION auto, dense or channel, team-bench's
#   --predictions; COLIFT_BIN: the binary, default target/release/colift)
#
#   bash benches/team_callgrind.sh step [TEAMS] [ITERATIONS] [PREDICTION] [SAMPLES]
#   (defaults 4,8,16,32,64  3  auto  5): `Dmpc::step` alone on the linear team model (the
#   probe `distributed::probe_step_work` of the test binary, every sample exactly ITERATIONS
#   rounds, no exact plant), instructions per drone per sample and per exchange; PREDICTION
#   auto, dense or channel; IT_BIN as below.
#
#   bash benches/team_callgrind.sh channel [TEAMS] [REPS]
#   (defaults 4,8,16,32,64 and 50): one round of drone 1's prediction products through the
#   dense `TeamPrediction` and through the channel (`ChannelPrediction`), N = 12, counted
#   apart (the probe `channel::probe_channel_work` of the test binary, its `dense_round`
#   and `channel_round`; IT_BIN: the test binary, default the newest target/debug/deps/it-*).
set -euo pipefail
cd "$(dirname "$0")/.."
command -v valgrind >/dev/null || { echo "team_callgrind.sh: valgrind not found, skipped"; exit 0; }
if [ "${1:-}" = channel ]; then
  teams=${2:-4,8,16,32,64}; reps=${3:-50}
  it=${IT_BIN:-$(ls -t target/debug/deps/it-* 2>/dev/null | grep -v '\.d$' | head -1)}
  [ -x "$it" ] || { echo "team_callgrind.sh: no test binary (cargo test --test it --no-run)"; exit 1; }
  out=$(mktemp -d)
  trap 'rm -rf "$out"' EXIT
  echo "| drones | dense instructions per round | channel instructions per round | dense / channel |"
  echo "|---:|---:|---:|---:|"
  for m in ${teams//,/ }; do
    for f in dense_round channel_round; do
      CHANNEL_PROBE_M=$m CHANNEL_PROBE_REPS=$reps valgrind --tool=callgrind --collect-atstart=no \
        --toggle-collect="*channel::$f" --callgrind-out-file="$out/cg.$m.$f" "$it" \
        channel::probe_channel_work --ignored --exact --test-threads=1 >/dev/null 2>"$out/log.$m.$f" \
        || { cat "$out/log.$m.$f"; exit 1; }
    done
    python3 - "$out" "$m" "$reps" <<'PY'
import os, re, sys
out, m, reps = sys.argv[1], sys.argv[2], int(sys.argv[3])
def total(f):
    text = open(os.path.join(out, f"cg.{m}.{f}")).read()
    return int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))
calls = 7 * reps
d, c = total("dense_round") / calls, total("channel_round") / calls
print(f"| {m} | {d:,.0f} | {c:,.0f} | {d / c:.1f} |")
PY
  done
  exit 0
fi
if [ "${1:-}" = step ]; then
  teams=${2:-4,8,16,32,64}; iters=${3:-3}; pred=${4:-auto}; samples=${5:-5}
  it=${IT_BIN:-$(ls -t target/debug/deps/it-* 2>/dev/null | grep -v '\.d$' | head -1)}
  [ -x "$it" ] || { echo "team_callgrind.sh: no test binary (cargo test --test it --no-run)"; exit 1; }
  out=$(mktemp -d)
  trap 'rm -rf "$out"' EXIT
  for m in ${teams//,/ }; do
    DMPC_STEP_M=$m DMPC_STEP_ITERS=$iters DMPC_STEP_PRED=$pred DMPC_STEP_SAMPLES=$samples \
      valgrind --tool=callgrind --collect-atstart=no \
      --toggle-collect='*Dmpc as colift::control::Controller>::step' \
      --callgrind-out-file="$out/cg.$m" "$it" distributed::probe_step_work --ignored --exact \
      --test-threads=1 --nocapture >"$out/stdout.$m" 2>"$out/log.$m" || { cat "$out/log.$m"; exit 1; }
    python3 - "$out" "$m" "$iters" "$pred" "$samples" <<'PY'
import os, re, sys
out, m, iters, pred, samples = sys.argv[1:]
text = open(os.path.join(out, f"cg.{m}")).read()
total = int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))
line = [l[l.index("M = "):] for l in open(os.path.join(out, f"stdout.{m}")) if "M = " in l][0].strip()
per = total / int(m) / int(samples)
print(f"| {m} | {pred} | {iters} | {per:,.0f} | {per / (int(iters) + 1):,.0f} | {line} |")
PY
  done
  exit 0
fi
bin=${COLIFT_BIN:-target/release/colift}
teams=${1:-8,64}; horizon=${2:-12}; scheme=${3:-jacobi}; iters=${4:-10}; secs=${5:-3}; pred=${6:-auto}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
sym='*team_bench::Recorded as colift::control::Controller>::step'
for m in ${teams//,/ }; do
  valgrind --tool=callgrind --collect-atstart=no --toggle-collect="$sym" \
    --callgrind-out-file="$out/cg.$m" "$bin" team-bench --teams "$m" --horizons "$horizon" \
    --schemes "$scheme" --iterations "$iters" --duration "$secs" --predictions "$pred" --out "$out/tb.$m" \
    >/dev/null 2>"$out/log.$m" || { cat "$out/log.$m"; exit 1; }
  callgrind_annotate --inclusive=yes --threshold=99.5 "$out/cg.$m" 2>/dev/null >"$out/ann.$m" || true
  python3 - "$out" "$m" "$horizon" "$scheme" "$iters" "$secs" <<'PY'
import csv, math, os, re, sys
out, m, horizon, scheme, iters, secs = sys.argv[1:]
m = int(m)
text = open(os.path.join(out, f"cg.{m}")).read()
total = int(re.search(r"^(?:summary|totals): (\d+)", text, re.M).group(1))
rows = list(csv.DictReader(open(os.path.join(out, f"tb.{m}", "team-bench.csv"))))
row = [r for r in rows if r["controller"] in (scheme, scheme + "-channel")][0]
scheme = row["controller"]
samples = math.ceil(float(secs) / 0.2 - 1e-9)
rounds = float(row["mean_rounds"])
per = total / m / samples
print(f"{scheme} {iters}, M = {m}, N = {horizon}, {samples} samples: {per:,.0f} instructions per drone per sample, {per / (rounds + 1):,.0f} per drone per exchange ({rounds:.1f} rounds + 1 per sample)")
shown = 0
for line in open(os.path.join(out, f"ann.{m}")):
    mm = re.match(r"\s*([\d,]+)\s+\(\s*([\d.]+)%\)\s+(?:[^\s:]+\.(?:rs|c|h|S)|\?\?\?):(.*)$", line)
    if not mm or "Recorded" in line or float(mm.group(2)) >= 99.95:
        continue
    ir = int(mm.group(1).replace(",", ""))
    name = mm.group(3).strip()
    name = re.sub(r"\s*\[.*\]$", "", name)
    name = name.replace("colift::control::distributed::", "")
    print(f"   {ir / m / samples:>14,.0f}  {float(mm.group(2)):5.1f} %  {name[:120]}")
    shown += 1
    if shown >= 16:
        break
PY
done
