#!/usr/bin/env bash
# Tick cost against the number of robots: lockstep `arena run --policy straight` (every agent a
# real process) with 2, 4, 8, 16 and 32 robots in a 5 m arena (2.5 m cannot spawn 32), each
# timed at SHORT and LONG ticks so that start-up cancels out: cost per tick = (t_long - t_short)
# / (LONG - SHORT). ROUNDS interleaved rounds; prints the median per robot count, per robot-tick
# and against 2 robots (linear scaling: the last column equals robots / 2).
# PER_PROCESS=N: N robots per agent process (`arena run --agents-per-process N`; default 1, a
# process per robot); PER_PROCESS="1 16" times both in each round, interleaved.
#   [ARENA=/path/to/arena] [PER_PROCESS=1] scripts/bench-scale.sh [ROUNDS] [LONG] [SHORT]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${1:-3}"; long="${2:-2000}"; short="${3:-200}"
arena="${ARENA:-target/release/arena}"  # ARENA=/path/to/arena: another build (its arena-agent beside it)
tmp="$(mktemp -d)"; trap 'rm -rf "$tmp"' EXIT
per_process="${PER_PROCESS:-1}"
time_run() { # robots ticks per-process -> seconds
    local start end
    start=$(date +%s.%N)
    "$arena" run --quiet --no-mcap --policy straight --robots "$1" --ticks "$2" --seed 1 \
        --agents-per-process "$3" \
        --set sim.arena_side_m=5.0 --out "$tmp/r$1-$2" >"$tmp/log" 2>&1 || { cat "$tmp/log"; exit 1; }
    end=$(date +%s.%N)
    rm -rf "$tmp/r$1-$2"
    echo "$end - $start" | bc -l
}
declare -A costs
for round in $(seq "$rounds"); do
    for p in $per_process; do
        for n in 2 4 8 16 32; do
            a=$(time_run "$n" "$short" "$p"); b=$(time_run "$n" "$long" "$p")
            costs[$p,$n]+="$(echo "($b - $a) * 1000 / ($long - $short)" | bc -l) "
        done
    done
    echo "round $round done" >&2
done
median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
for p in $per_process; do
    echo "robots per agent process: $p"
    base=$(echo "${costs[$p,2]}" | median)
    printf "%7s %12s %18s %10s %16s\n" robots "ms/tick" "ms/(robot·tick)" "vs 2" "per robot vs 2"
    for n in 2 4 8 16 32; do
        m=$(echo "${costs[$p,$n]}" | median)
        printf "%7d %12.3f %18.3f %10.2f %16.2f\n" "$n" "$m" "$(echo "$m / $n" | bc -l)" \
            "$(echo "$m / $base" | bc -l)" "$(echo "($m / $n) / ($base / 2)" | bc -l)"
    done
done
