#!/usr/bin/env bash
# The fuzzing campaign of every decoder the network reaches (docs/design.md §9): builds
# `arena-fuzz` with rustc's SanitizerCoverage pass (inline 8-bit edge counters: stable codegen
# options, no nightly toolchain), in its own target directory and for an explicit --target (so
# that build scripts and proc macros, built for the host, stay uninstrumented), and runs INPUTS
# inputs per target
# (default 1 000 000), coverage-guided, then the Python bindings' campaign (agent-py/bench/
# fuzz_native.py) unless --rust-only. Failing inputs are written to fuzz-crashes/.
#   scripts/fuzz.sh [INPUTS] [SEED] [--rust-only]
set -euo pipefail
cd "$(dirname "$0")/.."
inputs="${1:-1000000}"
seed="${2:-1}"
export CARGO_TARGET_DIR="${FUZZ_TARGET_DIR:-target/fuzz}"
export RUSTFLAGS="-C passes=sancov-module -C llvm-args=-sanitizer-coverage-level=3 \
-C llvm-args=-sanitizer-coverage-inline-8bit-counters -C debug-assertions -C overflow-checks"
host="$(rustc -vV | sed -n 's/^host: //p')"
cargo build --release -p arena-fuzz --target "$host"
"$CARGO_TARGET_DIR/$host/release/arena-fuzz" --inputs "$inputs" --seed "$seed"
if [[ " $* " != *" --rust-only "* ]]; then
    unset RUSTFLAGS CARGO_TARGET_DIR
    .venv/bin/python agent-py/bench/fuzz_native.py --inputs "$inputs" --seed "$seed"
fi
