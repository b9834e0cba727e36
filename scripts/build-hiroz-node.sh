#!/usr/bin/env bash
# Builds tests/hiroz-node (`arena-hiroz-node`: a ROS 2 node on the hiroz crate, none of Arena's
# code) into target/hiroz-node/release/, where tests/e2e/ros2.rs looks for it; with `--test`, also
# runs its tests (arena-ros2's keys and tokens against hiroz-protocol). A project of its
# own, outside the workspace, so that hiroz's Zenoh features (shared memory, serial links) stay
# out of Arena's binaries; its own target directory, so that its build does not lock the
# workspace's. `--locked`: tests/hiroz-node/Cargo.lock is committed.
set -euo pipefail
cd "$(dirname "$0")/.."
args=(--release --locked --manifest-path tests/hiroz-node/Cargo.toml --target-dir target/hiroz-node)
cargo build "${args[@]}"
if [[ "${1:-}" == "--test" ]]; then
  cargo test "${args[@]}"
fi
