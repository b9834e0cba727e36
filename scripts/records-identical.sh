#!/usr/bin/env bash
# Records of two builds, byte for byte: the same lockstep runs (same seeds) by the `arena` of
# BEFORE and the `arena` of AFTER (each a directory holding `arena` and `arena-agent`, e.g. a
# copy of target/release made before a change), then every record file compared with cmp.
# Two runs: DQN agents with fixed-length episodes and a flush every 250 ticks (ticks.csv,
# telemetry.csv, segments.csv, episodes.csv, run.mcap, the agents' history.csv), and random
# agents with the defaults. summary.json is compared without its wall-clock fields
# (wall_secs, ticks_per_sec, steady_ticks_per_sec, startup_secs); config.toml, agent.json and
# the logs name the commit or the time and are not compared.
#
#   scripts/records-identical.sh BEFORE AFTER [TICKS]     # default 3 000 ticks
#
# Needs jq. Exits 1 at the first difference (after listing them all). Everything on loopback,
# in a temporary directory it removes.
set -euo pipefail
before="${1:?usage: $0 BEFORE_BIN_DIR AFTER_BIN_DIR [TICKS]}"
after="${2:?usage: $0 BEFORE_BIN_DIR AFTER_BIN_DIR [TICKS]}"
ticks="${3:-3000}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

runs=("dqn 21 --episode-ticks 700 --set run.flush_every_ticks=250" "random 22")
differ=0
for spec in "${runs[@]}"; do
    read -r policy seed extra <<<"$spec"
    for side in before after; do
        bin="$before"
        [ "$side" = after ] && bin="$after"
        # shellcheck disable=SC2086 # $extra is a list of flags
        "$bin/arena" run --ticks "$ticks" --seed "$seed" --policy "$policy" $extra --quiet \
            --out "$tmp/$side-$policy" >"$tmp/$side-$policy.log" 2>&1
    done
    a="$tmp/before-$policy" b="$tmp/after-$policy"
    for f in ticks.csv telemetry.csv segments.csv episodes.csv run.mcap robot_0/history.csv \
        robot_1/history.csv; do
        if [ -e "$a/$f" ] || [ -e "$b/$f" ]; then
            if cmp -s "$a/$f" "$b/$f"; then
                echo "$policy: $f identical ($(wc -c <"$a/$f") bytes)"
            else
                echo "$policy: $f DIFFERS"
                differ=1
            fi
        fi
    done
    strip='del(.wall_secs, .ticks_per_sec, .steady_ticks_per_sec, .startup_secs)'
    if cmp -s <(jq -S "$strip" "$a/summary.json") <(jq -S "$strip" "$b/summary.json"); then
        echo "$policy: summary.json identical but for its wall-clock fields"
    else
        echo "$policy: summary.json DIFFERS"
        differ=1
    fi
done
exit "$differ"
