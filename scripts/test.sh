#!/usr/bin/env bash
# The project's test command (README.md "Quick start"; .ci/run calls it too).
# Builds everything once, in release (the end-to-end tests run real servers and agents), and
# runs every test of the workspace: unit, golden CDR fixtures, property tests, end-to-end.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo test --release --workspace "$@"
