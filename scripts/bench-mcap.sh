#!/usr/bin/env bash
# What run.mcap costs: lockstep `arena run` with and without it (--no-mcap), in interleaved
# pairs (scripts/bench-pairs.sh: ticks/s and CPU time of each run, the medians of the ratios).
#
#   scripts/bench-mcap.sh [ROUNDS] [TICKS]      # default 7 rounds of 20 000 ticks
#
# Needs the release binaries (cargo build --release --workspace), jq and /usr/bin/time. Runs in
# a temporary directory it removes; everything on loopback.
set -euo pipefail
source "$(dirname "$0")/bench-pairs.sh"
rounds="${1:-7}"
ticks="${2:-20000}"

with_round() { echo "$(bench_run "$1") (run.mcap $(du -m "$1/run.mcap" | cut -f1) MB)"; }
without_round() { bench_run "$1" --no-mcap; }

bench_pairs "$rounds" "$ticks ticks, --policy straight, 2 robots; with: run.mcap, without: --no-mcap"
