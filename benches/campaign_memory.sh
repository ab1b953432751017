#!/bin/sh
# Peak resident memory of a campaign at 100, 1,000 and 10,000 samples, or the sample
# counts given (`/usr/bin/time -v`, "Maximum resident set size"), on
# benches/campaign-memory.toml (10 s on the paper's linear plant, five drawn parameters,
# two runs).
# Usage: benches/campaign_memory.sh [COLIFT] [JOBS] [SAMPLES...]
#        (default: target/release/colift, 2, 100 1000 10000)
set -eu
colift=${1:-target/release/colift}
jobs=${2:-2}
[ $# -ge 2 ] && shift 2 || shift $#
counts=${*:-100 1000 10000}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "load: $(cut -d' ' -f1-3 /proc/loadavg)"
for n in $counts; do
    /usr/bin/time -v "$colift" montecarlo benches/campaign-memory.toml --samples "$n" \
        --seed 1 --jobs "$jobs" --allow-large --out "$out/n$n" >"$out/log" 2>"$out/time"
    rss=$(sed -n 's/.*Maximum resident set size (kbytes): //p' "$out/time")
    wall=$(sed -n 's/.*Elapsed (wall clock) time (h:mm:ss or m:ss): //p' "$out/time")
    user=$(sed -n 's/.*User time (seconds): //p' "$out/time")
    echo "$n samples: $rss KB maximum RSS, $wall wall, $user s user CPU"
done
