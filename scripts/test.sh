#!/usr/bin/env bash
# The project's test command (README.md "Quick start"; .ci/run calls it too).
# Builds everything once, in release (the end-to-end tests run real servers and agents), and
# runs every test of the workspace: unit, golden CDR fixtures, property tests, end-to-end.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
# The end-to-end tests start the real binaries: build them first (same profile, so nothing is
# compiled twice), then run every test binary even if one fails.
cargo build --release --workspace
cargo test --release --workspace --no-fail-fast "$@"
# The Python agent (agent-py/): its virtual environment and native module (idempotent, fast when
# done), then its pytest suite, which starts the release binaries built above.
./scripts/setup-python.sh
(cd agent-py && ../.venv/bin/python -m pytest)
# The wheel: built from the artefacts above, installed into a fresh virtual environment outside
# the checkout and run from there (third-party packages borrowed from .venv; see the script).
./scripts/test-wheel.sh
