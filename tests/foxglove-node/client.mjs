// A Foxglove WebSocket client as the Foxglove app's is made: Foxglove's own client
// (@foxglove/ws-protocol) over `ws`, schemas parsed by @foxglove/rosmsg and CDR decoded and
// encoded by @foxglove/rosmsg2-serialization; none of Arena's code. Two modes:
//
//   node client.mjs drive --port P --out DIR [--scan-robot 0] [--scans N] [--drive-robot K]
//        [--commands M] [--period-secs 1] [--timeout-secs 60]
//     subscribes to /robot_<scan-robot>/scan (decoded with the advertised schema; each scan's
//     stamp, range count and CDR bytes in hex to DIR/scans.jsonl) and, with --drive-robot, to
//     /robot_<K>/odom, then advertises /robot_<K>/cmd_vel (geometry_msgs/msg/Twist, CDR) and
//     answers each odometry message with one Twist, a function of its tick (`command`), written
//     to DIR/commands.jsonl. Exits 0 once it has N scans and M commands, 1 on timeout.
//
//   node client.mjs watch --port P [--timeout-secs 600]
//     subscribes to every channel, counts what it receives and prints the count when the server
//     closes the connection (0 if it never could connect), or at the timeout.
//
// `ws`'s socket has the browser's interface FoxgloveClient takes. Connects to ws://127.0.0.1:P with Foxglove's current subprotocol `foxglove.sdk.v1` (this
// client's own constant is the old name, `foxglove.websocket.v1`, which the message format is
// the same as), retrying every 100 ms while the server starts.

import { writeFileSync, appendFileSync, mkdirSync } from "node:fs";
import { join } from "node:path";
import { parseArgs } from "node:util";

// The three are CommonJS packages: their exports come as the default import's members.
import rosmsg from "@foxglove/rosmsg";
import serialization from "@foxglove/rosmsg2-serialization";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const parseMessageDefinition = rosmsg.parse;
const { MessageReader, MessageWriter } = serialization;
const { FoxgloveClient } = wsProtocol;

const SUBPROTOCOL = "foxglove.sdk.v1";

// geometry_msgs/msg/Twist as ROS 2 defines it (what a Teleop panel sends).
const TWIST = `geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
`;

const { positionals, values } = parseArgs({
  allowPositionals: true,
  options: {
    port: { type: "string" },
    out: { type: "string" },
    "scan-robot": { type: "string", default: "0" },
    scans: { type: "string", default: "5" },
    "drive-robot": { type: "string" },
    commands: { type: "string", default: "0" },
    "period-secs": { type: "string", default: "1" },
    "timeout-secs": { type: "string", default: "60" },
  },
});
const mode = positionals[0];
const port = Number(values.port);
const timeoutMs = Number(values["timeout-secs"]) * 1000;
if (!["drive", "watch"].includes(mode) || !Number.isInteger(port)) {
  console.error("usage: client.mjs drive|watch --port P ...");
  process.exit(2);
}

/** The command answering tick `tick`: linear x and angular z, different from tick to tick. */
function command(tick) {
  return [0.05 + 0.01 * (tick % 5), 0.1 * ((tick % 3) - 1)];
}

function hex(view) {
  return Buffer.from(view.buffer, view.byteOffset, view.byteLength).toString("hex");
}

let received = 0;
let scans = 0;
let commandsSent = 0;
const progress = () => ({ received, scans, commandsSent });
// Whether a connection opened: the errors and closes of the attempts before are not reported.
let connected = false;

/**
 * Connects, retrying every 100 ms while the server is not listening yet, until `deadline`. The
 * client and its handlers (`setup`) exist before the socket opens: the server sends its
 * serverInfo and advertisements at once, in the same segment as the handshake's answer.
 */
function connect(deadline, setup) {
  return new Promise((resolve, reject) => {
    const attempt = () => {
      const ws = new WebSocket(`ws://127.0.0.1:${port}`, [SUBPROTOCOL]);
      ws.once("open", () => {
        connected = true;
        if (ws.protocol !== SUBPROTOCOL) reject(new Error(`subprotocol ${ws.protocol}`));
        else resolve();
      });
      ws.once("error", (error) => {
        if (connected) return;
        if (Date.now() > deadline) reject(error);
        else setTimeout(attempt, 100);
      });
      const client = new FoxgloveClient({ ws });
      client.on("error", (error) => {
        if (connected) console.error(`client error: ${error}`);
      });
      setup(client);
    };
    attempt();
  });
}

const deadline = Date.now() + timeoutMs;
const timer = setTimeout(() => {
  console.error(`timed out: ${JSON.stringify(progress())}`);
  process.exit(mode === "watch" ? 0 : 1);
}, timeoutMs);

function watch(client) {
  client.on("advertise", (channels) => {
    for (const channel of channels) client.subscribe(channel.id);
  });
  client.on("message", () => {
    received += 1;
  });
  client.on("close", () => {
    if (!connected) return;
    clearTimeout(timer);
    console.log(`${received} messages`);
    process.exit(0);
  });
}

function drive(client) {
  const out = values.out;
  mkdirSync(out, { recursive: true });
  writeFileSync(join(out, "scans.jsonl"), "");
  writeFileSync(join(out, "commands.jsonl"), "");
  const wantedScans = Number(values.scans);
  const drive = values["drive-robot"];
  const wantedCommands = drive === undefined ? 0 : Number(values.commands);
  const periodSecs = Number(values["period-secs"]);
  const scanTopic = `/robot_${values["scan-robot"]}/scan`;
  const odomTopic = drive === undefined ? undefined : `/robot_${drive}/odom`;
  const readers = new Map(); // subscription id -> [topic, MessageReader]
  const twistWriter = new MessageWriter(parseMessageDefinition(TWIST, { ros2: true }));
  let cmdChannel;
  const done = () => {
    if (scans >= wantedScans && commandsSent >= wantedCommands) {
      clearTimeout(timer);
      console.log(`${scans} scans, ${commandsSent} commands`);
      client.close();
      process.exit(0);
    }
  };

  client.on("advertise", (channels) => {
    for (const channel of channels) {
      if (channel.topic !== scanTopic && channel.topic !== odomTopic) continue;
      if (channel.encoding !== "cdr" || channel.schemaEncoding !== "ros2msg") {
        console.error(`unexpected channel ${JSON.stringify(channel)}`);
        process.exit(1);
      }
      const definition = parseMessageDefinition(channel.schema, { ros2: true });
      const id = client.subscribe(channel.id);
      readers.set(id, [channel.topic, new MessageReader(definition)]);
    }
    // Subscriptions first, then the publisher (the arena counts the robot's agent from it).
    const subscribed = [...readers.values()].map(([topic]) => topic);
    if (odomTopic !== undefined && cmdChannel === undefined && subscribed.includes(odomTopic)) {
      cmdChannel = client.advertise({
        topic: `/robot_${drive}/cmd_vel`,
        encoding: "cdr",
        schemaName: "geometry_msgs/msg/Twist",
      });
    }
  });
  client.on("message", ({ subscriptionId, data }) => {
    received += 1;
    const entry = readers.get(subscriptionId);
    if (entry === undefined) return;
    const [topic, reader] = entry;
    const message = reader.readMessage(data);
    const stampNs = BigInt(message.header.stamp.sec) * 1_000_000_000n + BigInt(message.header.stamp.nanosec);
    if (topic === scanTopic) {
      scans += 1;
      appendFileSync(
        join(out, "scans.jsonl"),
        JSON.stringify({
          stamp_ns: stampNs.toString(),
          frame_id: message.header.frame_id,
          ranges: message.ranges.length,
          payload: hex(data),
        }) + "\n",
      );
    } else if (topic === odomTopic && commandsSent < wantedCommands) {
      const tick = Math.round(Number(stampNs) / (periodSecs * 1e9));
      const [linear, angular] = command(tick);
      const twist = { linear: { x: linear, y: 0, z: 0 }, angular: { x: 0, y: 0, z: angular } };
      client.sendMessage(cmdChannel, twistWriter.writeMessage(twist));
      commandsSent += 1;
      appendFileSync(
        join(out, "commands.jsonl"),
        JSON.stringify({ tick, linear_mps: linear, angular_radps: angular }) + "\n",
      );
    }
    done();
  });
  client.on("close", () => {
    if (!connected) return;
    console.error(`the server closed the connection: ${JSON.stringify(progress())}`);
    process.exit(1);
  });
}

try {
  await connect(deadline, mode === "watch" ? watch : drive);
} catch (error) {
  if (mode === "watch") {
    console.log("0 messages (no connection)");
    process.exit(0);
  }
  console.error(`cannot connect: ${error}`);
  process.exit(1);
}
