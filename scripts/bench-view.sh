#!/usr/bin/env bash
# Benchmark: lockstep ticks/s of `arena run` with a live viewer attached (`--view`, and a real
# headless Chromium showing the page for the whole run) against the same run without, in
# interleaved rounds (plain, viewer, viewer + browser, plain, …, so drift of a shared machine
# hits all three). Prints each round, the medians and the medians of the per-round ratios. The
# issue's goal: ratio >= 0.95. "viewer" alone is what the viewer itself costs the run; the
# browser's own CPU competes with the run when both share this machine's cores.
#
#   scripts/bench-view.sh [PAIRS=5] [TICKS=20000]     # ARENA=path/to/arena: another build (before/after)
#
# `--policy straight` keeps the agents cheap, so the server's own work (where the viewer's
# cost would show) dominates each tick: the least favourable case for the viewer.
set -euo pipefail
cd "$(dirname "$0")/.."
pairs=${1:-5}
ticks=${2:-20000}
arena=${ARENA:-target/release/arena}
chromium=${ARENA_CHROMIUM:-chromium}
[ -x "$arena" ] || { echo "build first: cargo build --release --workspace" >&2; exit 1; }
command -v "$chromium" >/dev/null || { echo "needs chromium (apt-get install chromium)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

steady() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["steady_ticks_per_sec"])' "$1/summary.json"; }

run_plain() {
  "$arena" run --ticks "$ticks" --policy straight --seed 1 --quiet --out "$1" >/dev/null 2>&1
}

run_viewed() {
  local out=$1 log=$1.log browse=$2
  "$arena" run --ticks "$ticks" --policy straight --seed 1 --quiet --out "$out" \
    --view --http 127.0.0.1:0 >"$log" 2>&1 &
  local run_pid=$!
  local url="" i
  for i in $(seq 1 200); do
    url=$(grep -o 'viewer: http://[0-9.:]*/' "$log" 2>/dev/null | head -1 | cut -d' ' -f2 || true)
    [ -n "$url" ] && break
    sleep 0.05
  done
  local browser_pid=""
  if [ -n "$url" ] && [ "$browse" = yes ]; then
    "$chromium" --headless --no-sandbox --disable-gpu --disable-dev-shm-usage --no-first-run \
      --disable-extensions --disable-background-networking --disable-component-update \
      --user-data-dir="$work/profile" --window-size=1000,620 "$url" >/dev/null 2>&1 &
    browser_pid=$!
  elif [ -z "$url" ]; then
    echo "no viewer URL in $log" >&2
  fi
  wait "$run_pid"
  if [ -n "$browser_pid" ]; then kill "$browser_pid" 2>/dev/null || true; wait "$browser_pid" 2>/dev/null || true; fi
}

echo "lockstep, 2 robots, --policy straight, $ticks ticks; $pairs interleaved rounds"
results=()
for p in $(seq 1 "$pairs"); do
  run_plain "$work/plain_$p"
  run_viewed "$work/viewer_$p" no
  run_viewed "$work/browser_$p" yes
  a=$(steady "$work/plain_$p"); b=$(steady "$work/viewer_$p"); c=$(steady "$work/browser_$p")
  printf 'round %d: without viewer %6.0f, viewer %6.0f, viewer + browser %6.0f ticks/s\n' "$p" "$a" "$b" "$c"
  results+=("$a,$b,$c")
done
python3 - "${results[@]}" <<'EOF'
import statistics, sys
rounds = [tuple(map(float, p.split(","))) for p in sys.argv[1:]]
names = ["without viewer", "viewer", "viewer + browser"]
medians = [statistics.median(r[i] for r in rounds) for i in range(3)]
print("medians: " + ", ".join(f"{n} {m:.0f} ticks/s" for n, m in zip(names, medians)))
for i in (1, 2):
    ratios = [r[i] / r[0] for r in rounds]
    print(f"{names[i]} / without, median of round ratios: {statistics.median(ratios):.3f} "
          f"(min {min(ratios):.3f}, max {max(ratios):.3f}); goal >= 0.95")
EOF
