#!/usr/bin/env bash
# DAQP beside colift on the 250 fig5 QPs (N = 12, soft ball bound).
#   bash benches/daqp/run.sh [PASSES]
# Fetches DAQP's source distribution with pip (never stored in this repository), builds its
# C sources with a small harness (harness.c), exports the QPs with colift's QpFile JSON
# (cargo bench --bench steps -- export) and prints DAQP's per-step times and its distance
# to colift's U_0. Skips with a message (exit 0) when pip, a C compiler or the sources
# cannot be had.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
passes=${1:-200}
work=${DAQP_WORK:-$root/target/daqp}
mkdir -p "$work"
skip() { echo "daqp comparison skipped: $*"; exit 0; }
command -v python3 >/dev/null || skip "python3 not found"
cc=${CC:-cc}
command -v "$cc" >/dev/null || skip "no C compiler ($cc)"
if [ ! -d "$work/src" ]; then
  python3 -m pip --version >/dev/null 2>&1 || skip "pip not found"
  rm -rf "$work/dl" && mkdir -p "$work/dl"
  python3 -m pip download daqp --no-binary daqp --no-deps -d "$work/dl" >"$work/pip.log" 2>&1 \
    || skip "pip could not download DAQP's source distribution (see $work/pip.log)"
  tarball=$(ls "$work"/dl/daqp-*.tar.gz 2>/dev/null | head -1)
  [ -n "$tarball" ] || skip "no source distribution in $work/dl"
  rm -rf "$work/x" && mkdir -p "$work/x" && tar xzf "$tarball" -C "$work/x"
  csrc=$(ls -d "$work"/x/daqp-*/csrc 2>/dev/null | head -1)
  [ -n "$csrc" ] || skip "the source distribution has no csrc/"
  mv "$csrc" "$work/src"
  basename "$tarball" >"$work/src/VERSION"
fi
echo "DAQP: $(cat "$work/src/VERSION")"
"$cc" -O3 -march=native -DPROFILING -I"$work/src/include" "$here/harness.c" "$work"/src/src/*.c \
  -lm -o "$work/harness" || skip "DAQP did not build"
(cd "$root" && cargo bench --bench steps -- export "$work/qps" >/dev/null)
python3 "$here/convert.py" "$work/qps" "$work/qps.bin" 2
# The soft rows' L1 weight per row (daqp_set_soft_weights, original scale) and DAQP's
# reciprocal quadratic weight rho (s^2 / (2 rho)): U_0 moves as 1/rho (measured: 2e-4 N at
# rho = 1e2, 2e-6 at 1e4, 2e-8 at 1e6), and at 1e8 and above DAQP's dual loses its accuracy
# (1.4 N at 1e8, 30 N at 1e12), so 1e5 and 1e6 pose colift's exact L1 problem to 1e-6.
"$work/harness" "$work/qps.bin" "$passes" 1e-6 1e5
"$work/harness" "$work/qps.bin" "$passes" 1e-10 1e5
"$work/harness" "$work/qps.bin" "$passes" 1e-10 1e6
echo "colift on the same steps (the whole Controller::step):"
(cd "$root" && cargo bench --bench steps -- times "$passes" >"$work/colift-times.txt") && head -3 "$work/colift-times.txt"
