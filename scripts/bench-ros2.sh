#!/usr/bin/env bash
# What the ROS 2 mirror costs: lockstep `arena run` with and without --ros2, interleaved
# (with, without, with, …) so that a drift of the machine's speed hits both alike. Prints each
# round's ticks/s (summary.json's steady_ticks_per_sec: after the first tick, so agent start-up
# is left out), the medians, and the median of the per-round ratios with / without.
#
#   scripts/bench-ros2.sh [ROUNDS] [TICKS]      # default 7 rounds of 20 000 ticks
#   FLAGS="--foxglove 127.0.0.1:0" scripts/bench-ros2.sh   # another mirror (default FLAGS=--ros2)
#
# Needs the release binaries (cargo build --release --workspace) and jq. Runs in a temporary
# directory it removes; everything on loopback.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
arena="${CARGO_TARGET_DIR:-$root/target}/release/arena"
rounds="${1:-7}"
ticks="${2:-20000}"
read -r -a flags <<<"${FLAGS:---ros2}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

one() { # $1: out dir, rest: extra flags; prints ticks/s
    local out="$1"
    shift
    "$arena" run --ticks "$ticks" --policy straight --seed 1 --quiet --out "$out" "$@" >/dev/null
    jq -r .steady_ticks_per_sec "$out/summary.json"
}

median() { sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }

echo "round  with  without  ratio   (ticks/s, $ticks ticks, --policy straight, 2 robots, with: ${flags[*]}, no client)"
with=() without=() ratios=()
for i in $(seq 1 "$rounds"); do
    a="$(one "$tmp/with-$i" "${flags[@]}")"
    rm -rf "$tmp/with-$i"
    b="$(one "$tmp/without-$i")"
    rm -rf "$tmp/without-$i"
    r="$(awk -v a="$a" -v b="$b" 'BEGIN { printf "%.3f", a / b }')"
    printf '%5d  %4.0f  %7.0f  %s\n' "$i" "$a" "$b" "$r"
    with+=("$a") without+=("$b") ratios+=("$r")
done
mw="$(printf '%s\n' "${with[@]}" | median)"
mo="$(printf '%s\n' "${without[@]}" | median)"
mr="$(printf '%s\n' "${ratios[@]}" | median)"
printf 'median %4.0f  %7.0f  %s   (cost %.1f %%)\n' "$mw" "$mo" "$mr" \
    "$(awk -v r="$mr" 'BEGIN { print (1 - r) * 100 }')"
