#!/usr/bin/env bash
# The ROS 2 interoperability tests against hiroz, an independent implementation of rmw_zenoh's
# conventions (tests/hiroz-node, outside the workspace: its own Zenoh build, over 10 minutes cold
# on 2 cores, which is why scripts/test.sh does not run them): arena-ros2's keys and tokens
# against hiroz-protocol, and the e2e test where a hiroz node finds the arena, receives its scans
# and drives robot 1 in lockstep (tests/e2e/ros2.rs, ignored in the default run).
#
#   ./scripts/test-ros2.sh        # after scripts/test.sh (or cargo build --release --workspace)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace
./scripts/build-hiroz-node.sh --test
cargo test --release --workspace --test e2e -- --ignored ros2::
