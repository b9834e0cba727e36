#!/usr/bin/env bash
# Checks `arena serve --ros2` with a real ROS 2 (Jazzy or later, rmw_zenoh_cpp installed and
# sourced): a short real-time arena on 127.0.0.1, then `ros2 node list`, `ros2 topic list`,
# one scan echoed and Twists on /robot_0/cmd_vel. Not run by the tests (ROS 2 is not installed
# where they run: they use hiroz instead, tests/e2e/ros2.rs). Every wait is bounded; the server
# it starts is stopped by its PID.
#   usage: scripts/check-ros2.sh [PORT]   (default 7447; the arena listens on 127.0.0.1:PORT)
set -euo pipefail
cd "$(dirname "$0")/.."
port="${1:-7447}"
command -v ros2 >/dev/null || { echo "ros2 not found: source /opt/ros/jazzy/setup.bash" >&2; exit 2; }
work="$(mktemp -d)"
cat >"$work/arena-ros2.json5" <<JSON
{
  mode: "client",
  connect: { endpoints: ["tcp/127.0.0.1:$port"] },
  scouting: { multicast: { enabled: false }, gossip: { enabled: false } },
}
JSON
export RMW_IMPLEMENTATION=rmw_zenoh_cpp
export ZENOH_SESSION_CONFIG_URI="$work/arena-ros2.json5"
./target/release/arena serve --ros2 --ros2-agent 0 --robots 2 --mode router \
  --listen "tcp/127.0.0.1:$port" --realtime --rate 10 --ticks 400 \
  --out "$work/run" >"$work/server.log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true' EXIT
sleep 3
ok=0
check() { # name, command...
  local name="$1"; shift
  if out="$(timeout 20 "$@" 2>&1)"; then echo "ok    $name"; else echo "FAIL  $name"; ok=1; fi
  printf '%s\n' "$out" | head -n 12 | sed 's/^/      /'
}
check "ros2 node list shows /arena" bash -c 'ros2 node list | grep -x /arena'
check "ros2 topic list shows the arena's topics" bash -c \
  'ros2 topic list -t | grep -F "/robot_0/scan [sensor_msgs/msg/LaserScan]"'
check "one scan of robot 0" ros2 topic echo --once --qos-reliability best_effort /robot_0/scan --field ranges
check "/tf_static reaches a late subscriber" ros2 topic echo --once --qos-durability transient_local /tf_static
check "Twists drive robot 0" ros2 topic pub --times 20 --rate 10 /robot_0/cmd_vel \
  geometry_msgs/msg/Twist '{linear: {x: 0.1}, angular: {z: 0.2}}'
# The run ends by itself (400 ticks at 10 Hz: 40 s from its start); its records are then whole.
for _ in $(seq 1 60); do kill -0 "$server" 2>/dev/null || break; sleep 1; done
kill "$server" 2>/dev/null || true
wait "$server" 2>/dev/null || true
trap - EXIT
# ticks.csv: tick, robot, x_m, y_m, heading_rad, cmd_linear_mps, cmd_angular_radps, ...
if awk -F, 'NR > 1 && $2 == 0 && $6 == 0.1 && $7 == 0.2 { found = 1 } END { exit !found }' \
    "$work/run/ticks.csv"; then
  echo "ok    robot 0's rows of ticks.csv show the Twists (0.1 m/s, 0.2 rad/s)"
else
  echo "FAIL  robot 0's rows of ticks.csv do not show the Twists"; ok=1
fi
echo "records and server log: $work"
exit "$ok"
