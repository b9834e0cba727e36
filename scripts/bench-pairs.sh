# Sourced by the paired benchmarks (scripts/bench-mcap.sh, scripts/bench-ros2.sh): lockstep
# `arena run`s with and without a feature, interleaved (with, without, with, …) so that a drift of
# the machine's speed hits both alike. Each round prints both runs' ticks/s (summary.json's
# steady_ticks_per_sec: after the first tick, so agent start-up is left out) and CPU time (user +
# system of `arena run` and its agents, which a loaded machine's other processes do not inflate
# as they do wall time), and their ratios with / without; the end the medians of each column.
#
# The sourcing script sets `ticks` and defines `with_round OUT` and `without_round OUT`, each
# running one `arena run` into OUT with `bench_run OUT [FLAGS…]` and printing its line (a note
# for the row may follow on the same line), then calls `bench_pairs ROUNDS "HEADER"`.
# Needs the release binaries (cargo build --release --workspace), jq and /usr/bin/time.

bench_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bench_arena="${CARGO_TARGET_DIR:-$bench_root/target}/release/arena"
bench_tmp="$(mktemp -d)"
trap 'rm -rf "$bench_tmp"' EXIT

# bench_run OUT [FLAGS…]: one lockstep run of $ticks ticks into OUT (--policy straight, seed 1,
# 2 robots); prints "TICKS_PER_SEC CPU_SECONDS".
bench_run() {
    local out="$1"
    shift
    if ! /usr/bin/time -f '%U %S' -o "$out.time" "$bench_arena" run --ticks "$ticks" \
        --policy straight --seed 1 --quiet --out "$out" "$@" >"$out.log" 2>&1; then
        cat "$out.log" >&2
        return 1
    fi
    printf '%s %s\n' "$(jq -r .steady_ticks_per_sec "$out/summary.json")" \
        "$(awk '{ print $1 + $2 }' "$out.time")"
}

# The median of the numbers on stdin, one a line.
bench_median() { sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }

# bench_pairs ROUNDS HEADER: the interleaved rounds, their table and medians.
bench_pairs() {
    local rounds="$1" header="$2" i a b at ac bt bc note col
    local -a ta=() tb=() tr=() ca=() cb=() cr=()
    echo "load: $(uptime | sed 's/.*load average/load average/')"
    echo "round  with t/s  without t/s  ratio  | with CPU s  without CPU s  ratio   ($header)"
    for i in $(seq 1 "$rounds"); do
        a="$(with_round "$bench_tmp/with-$i")"
        rm -rf "$bench_tmp/with-$i"*
        b="$(without_round "$bench_tmp/without-$i")"
        rm -rf "$bench_tmp/without-$i"*
        read -r at ac note <<<"$a"
        read -r bt bc _ <<<"$b"
        ta+=("$at") tb+=("$bt") ca+=("$ac") cb+=("$bc")
        tr+=("$(awk -v a="$at" -v b="$bt" 'BEGIN { printf "%.3f", a / b }')")
        cr+=("$(awk -v a="$ac" -v b="$bc" 'BEGIN { printf "%.3f", a / b }')")
        printf '%5d  %8.0f  %11.0f  %s  | %10.2f  %13.2f  %s   %s\n' "$i" "$at" "$bt" "${tr[-1]}" \
            "$ac" "$bc" "${cr[-1]}" "$note"
    done
    local m=()
    for col in ta tb tr ca cb cr; do
        local -n values="$col"
        m+=("$(printf '%s\n' "${values[@]}" | bench_median)")
    done
    printf 'median %8.0f  %11.0f  %s  | %10.2f  %13.2f  %s\n' "${m[@]}"
    printf 'cost: ticks/s %.1f %%, CPU %.1f %% (median ratios)\n' \
        "$(awk -v r="${m[2]}" 'BEGIN { print (1 - r) * 100 }')" \
        "$(awk -v r="${m[5]}" 'BEGIN { print (r - 1) * 100 }')"
    echo "load: $(uptime | sed 's/.*load average/load average/')"
}
