#!/usr/bin/env bash
# Builds the Python agent's wheel (agent-py/) with the Rust executables inside it:
#   scripts/build-wheel.sh [OUT_DIR]        (default: $CARGO_TARGET_DIR/wheels, or target/wheels)
# 1. `cargo build --release --workspace` (the command scripts/test.sh runs: after it, nothing is
#    compiled again) for `arena` and `arena-agent`;
# 2. copies both into agent-py/wheel-data/scripts/ (pyproject.toml's `tool.maturin.data`; they
#    are removed again when the script ends, so that `maturin develop` does not install them
#    into .venv/bin), which the wheel carries as `<name>.data/scripts/` and pip installs beside
#    the environment's `python` (e.g. .venv/bin/arena);
# 3. `maturin build --release` with the repository's .venv interpreter (scripts/setup-python.sh
#    makes it) and the shared target directory, so the native module's artefacts are reused.
# Prints the wheel's path last. Plain `maturin build --release` in agent-py/ also works; its wheel
# then carries no executables (wheel-data/scripts/ holds only .keep), and
# `arena_agent.binaries.find` falls back to PATH (README "Installing the wheel").
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
out="${1:-$CARGO_TARGET_DIR/wheels}"
venv="$root/.venv"
[[ -x "$venv/bin/maturin" ]] || { echo "build-wheel: run scripts/setup-python.sh first" >&2; exit 1; }

(cd "$root" && cargo build --release --workspace --quiet)
data="$root/agent-py/wheel-data/scripts"  # tracked, empty but for .keep
trap 'rm -f "$data/arena" "$data/arena-agent"' EXIT
for bin in arena arena-agent; do
    install -m 0755 "$CARGO_TARGET_DIR/release/$bin" "$data/$bin"
done
rm -f "$out"/arena_agent-*.whl
(
    cd "$root/agent-py"
    export VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH"
    maturin build --release --quiet --interpreter "$venv/bin/python" --out "$out" >&2
)
ls "$out"/arena_agent-*.whl
