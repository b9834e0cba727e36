#!/usr/bin/env bash
# The project's test command (README.md "Quick start"; .ci/run calls it too).
# Builds everything once, in release (the end-to-end tests run real servers and agents), and
# runs every test of the workspace: unit, golden CDR fixtures, property tests, end-to-end.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all -- --check
cargo fmt --manifest-path tests/hiroz-node/Cargo.toml -- --check
# The end-to-end tests start the real binaries: build them first (same profile, so nothing is
# compiled twice).
cargo build --release --workspace
# The patched zenoh-link-tls is the published crate plus its recorded patch, and in the build.
./scripts/check-vendor.sh
# Lints of every target, as errors (same profile: the dependencies compiled above are reused).
cargo clippy --release --workspace --all-targets -- -D warnings
# The Python agent (agent-py/): its virtual environment and native module (idempotent, fast when
# done). Before the Rust tests: some of their cells run Python agents (tests/e2e/topology.rs).
./scripts/setup-python.sh
# The Python agent's lint (ruff, pinned in agent-py/requirements.txt; rules in its pyproject.toml).
.venv/bin/ruff check agent-py
# Foxglove's client library under Node.js, for the Foxglove end-to-end test and
# scripts/bench-ros2.sh (tests/foxglove-node; pinned by its package-lock.json): installed when
# missing or older than the lock file.
if [[ tests/foxglove-node/package-lock.json -nt tests/foxglove-node/node_modules/.package-lock.json ]]; then
  npm ci --prefix tests/foxglove-node --no-audit --no-fund
fi
# Every Rust test binary, even if one fails, then the Python agent's pytest suite (which starts
# the release binaries built above).
cargo test --release --workspace --no-fail-fast "$@"
# Not here: the tests against the hiroz node, a second Zenoh build of its own, over CI's budget
# (cold on 2 cores: over 10 minutes in release; a profile at opt-level 1 with Zenoh compiled once
# was still compiling Zenoh and hiroz after 1 347 s of CPU): scripts/test-ros2.sh runs them.
(cd agent-py && ../.venv/bin/python -m pytest)
# The wheel: built from the artefacts above, installed into a fresh virtual environment outside
# the checkout and run from there (third-party packages borrowed from .venv; see the script).
./scripts/test-wheel.sh
