// A Foxglove viewer of the live view, made of the parts the Foxglove app uses:
// @foxglove/ws-protocol's FoxgloveClient over the `ws` WebSocket, @foxglove/rosmsg's
// parse(schema, {ros2: true}) of each advertised `ros2msg` schema and
// @foxglove/rosmsg2-serialization's MessageReader for the `cdr` payloads.
//
// usage: node live_client.mjs [--until N] URL [TOPIC ...]
// Connects (retrying until the server is up, at most 120 s), offering the subprotocols
// foxglove.websocket.v1 (ws-protocol's own) and foxglove.sdk.v1 (what foxglove-sdk's server
// takes); subscribes to the TOPICs (every advertised channel when none is named); prints
// "subscribed N" on stderr once subscribed; decodes every message until the server closes the
// connection (or, with --until N, until N messages have arrived in all). Then prints one JSON object: {"versions", "subprotocol", "channels": {topic:
// {"schemaName", "encoding", "schemaEncoding"}}, "topics": {topic: {"count", "decoded",
// "error", "samples": [decoded messages of JointState topics: {stamp_ns, name, position}]}}}.
// Exit 0 when every message received decoded, 1 otherwise, 2 on a usage error.
import { readFileSync } from "node:fs";
import wsProtocol from "@foxglove/ws-protocol";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;    // a CommonJS package

const argv = process.argv.slice(2);
let until = Infinity;
if (argv[0] === "--until") {
  until = Number(argv[1]);
  argv.splice(0, 2);
}
const [url, ...wanted] = argv;
let received = 0;
if (!url) {
  console.error("usage: node live_client.mjs URL [TOPIC ...]");
  process.exit(2);
}

function version(pkg) {
  const p = new URL(`./node_modules/${pkg}/package.json`, import.meta.url);
  return JSON.parse(readFileSync(p, "utf8")).version;
}

const versions = {};
for (const p of ["@foxglove/ws-protocol", "@foxglove/rosmsg", "@foxglove/rosmsg2-serialization", "ws"]) {
  versions[p] = version(p);
}

const channels = {};
const bySub = new Map();
const topics = {};
let subprotocol = null;

function finish(code) {
  const ok = Object.values(topics).every((t) => t.decoded === t.count && !t.error);
  process.stdout.write(JSON.stringify({ versions, subprotocol, channels, topics }) + "\n");
  process.exit(code ?? (ok ? 0 : 1));
}

function connect(deadline) {
  const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"]);
  let opened = false;
  ws.on("error", (err) => {
    if (!opened && Date.now() < deadline) {
      setTimeout(() => connect(deadline), 100);
    } else if (!opened) {
      console.error(`cannot connect to ${url}: ${err.message}`);
      finish(1);
    }
  });
  ws.on("open", () => {
    opened = true;
    subprotocol = ws.protocol;
  });
  const client = new FoxgloveClient({ ws });
  client.on("advertise", (list) => {
    for (const ch of list) {
      channels[ch.topic] = { schemaName: ch.schemaName, encoding: ch.encoding,
                             schemaEncoding: ch.schemaEncoding };
      if (wanted.length && !wanted.includes(ch.topic)) continue;
      const t = (topics[ch.topic] = { count: 0, decoded: 0, error: null, samples: [] });
      let reader = null;
      try {
        reader = new MessageReader(parse(ch.schema, { ros2: true }));
      } catch (e) {
        t.error = `schema: ${e.message}`;
      }
      bySub.set(client.subscribe(ch.id), { topic: ch.topic, reader, t, joint: ch.schemaName === "sensor_msgs/msg/JointState" });
    }
    console.error(`subscribed ${bySub.size}`);
  });
  client.on("message", ({ subscriptionId, data }) => {
    const s = bySub.get(subscriptionId);
    if (!s) return;
    s.t.count += 1;
    received += 1;
    if (!s.reader) return;
    try {
      const m = s.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
      s.t.decoded += 1;
      if (s.joint) {
        const st = m.header.stamp;
        s.t.samples.push({ stamp_ns: Number(st.sec) * 1e9 + Number(st.nanosec ?? st.nsec),
                           name: m.name, position: Array.from(m.position) });
      }
    } catch (e) {
      s.t.error = s.t.error ?? `decode: ${e.message}`;
    }
    if (received >= until) finish();
  });
  client.on("close", () => {
    if (opened) finish();
  });
}

connect(Date.now() + 120000);
