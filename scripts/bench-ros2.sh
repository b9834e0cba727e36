#!/usr/bin/env bash
# What the ROS 2 mirror costs: lockstep `arena run` with and without it, in interleaved pairs
# (scripts/bench-pairs.sh: ticks/s and CPU time of each run, the medians of the ratios).
#
#   scripts/bench-ros2.sh [ROUNDS] [TICKS]                 # --ros2, nobody on the graph
#   MIRROR=foxglove scripts/bench-ros2.sh [ROUNDS] [TICKS] # --foxglove, one client subscribed
#                                                          # to every channel
# Default 7 rounds of 20 000 ticks. The Foxglove client is tests/foxglove-node/client.mjs
# (`watch`: Foxglove's own client library under Node; `npm ci --prefix tests/foxglove-node`
# first); it connects while the run starts, so it misses at most the first few hundred ticks,
# and it prints how many messages it got. Needs the release binaries (cargo build --release
# --workspace), jq and /usr/bin/time. Runs in a temporary directory it removes; everything on
# loopback.
set -euo pipefail
source "$(dirname "$0")/bench-pairs.sh"
rounds="${1:-7}"
ticks="${2:-20000}"
mirror="${MIRROR:-ros2}"

without_round() { bench_run "$1"; }

case "$mirror" in
ros2)
    with_round() { bench_run "$1" --ros2; }
    ;;
foxglove)
    client="$bench_root/tests/foxglove-node/client.mjs"
    [[ -d "$bench_root/tests/foxglove-node/node_modules" ]] ||
        { echo "run: npm ci --prefix tests/foxglove-node" >&2; exit 2; }
    with_round() {
        local port pid line
        port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
        node "$client" watch --port "$port" --timeout-secs 600 >"$1.client" 2>&1 &
        pid=$!
        line="$(bench_run "$1" --foxglove "127.0.0.1:$port")"
        wait "$pid"
        echo "$line (client: $(cat "$1.client"))"
    }
    ;;
*)
    echo "MIRROR is ros2 or foxglove" >&2
    exit 2
    ;;
esac

bench_pairs "$rounds" "$ticks ticks, --policy straight, 2 robots; with: --$mirror, without: neither"
