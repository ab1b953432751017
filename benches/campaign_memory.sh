#!/bin/sh
# Peak resident memory of a campaign at 100, 1,000 and 10,000 samples
# (`/usr/bin/time -v`, "Maximum resident set size"), on benches/campaign-memory.toml.
# Usage: benches/campaign_memory.sh [COLIFT] [JOBS]   (default: target/release/colift, 2)
set -eu
colift=${1:-target/release/colift}
jobs=${2:-2}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
for n in 100 1000 10000; do
    /usr/bin/time -v "$colift" montecarlo benches/campaign-memory.toml --samples "$n" \
        --seed 1 --jobs "$jobs" --out "$out/n$n" >"$out/log" 2>"$out/time"
    rss=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$out/time")
    wall=$(sed -n 's/.*Elapsed (wall clock) time (h:mm:ss or m:ss): //p' "$out/time")
    echo "$n samples: $rss KB maximum RSS, $wall wall"
done
