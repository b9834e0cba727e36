#!/usr/bin/env bash
# Copies the compact records of a study directory SRC into DST (to check in under docs/results/):
# the plan and stage log (study.json, stages.json), the report (report.md, report.json,
# figures/) if there is one, and per run summary.json, segments.csv, episodes.csv, config.toml
# and robot_<k>/agent.json, per LSTM its outcome record (<model>.json) and losses
# (<model>.safetensors.losses.csv). Not copied: ticks.csv, telemetry.csv, history.csv, run.mcap,
# the models and the logs (tens of MB per run).
#
#   scripts/compact-study.sh /work/runs/shaping docs/results/shaping
set -euo pipefail
if [[ $# -ne 2 ]]; then
    echo "usage: $0 SRC DST" >&2
    exit 2
fi
src="$1"
dst="$2"
[[ -f "$src/study.json" ]] || { echo "$src holds no study (no study.json)" >&2; exit 1; }
mkdir -p "$dst"
for f in study.json stages.json report.md report.json; do
    [[ -f "$src/$f" ]] && cp "$src/$f" "$dst/$f"
done
[[ -d "$src/figures" ]] && mkdir -p "$dst/figures" && cp "$src"/figures/*.png "$dst/figures/" 2>/dev/null || true
(
    cd "$src"
    find . -path './seed_*' -type f \( -name summary.json -o -name segments.csv \
        -o -name episodes.csv -o -name config.toml -o -name agent.json \
        -o -name 'robot_*.json' -o -name '*.losses.csv' \) -print0
) | while IFS= read -r -d '' f; do
    mkdir -p "$dst/$(dirname "$f")"
    cp "$src/$f" "$dst/$f"
done
echo "compact records of $src in $dst: $(find "$dst" -type f | wc -l) files, $(du -sh "$dst" | cut -f1)"
