// A Foxglove WebSocket client (@foxglove/ws-protocol over ws) for the live-view test.
// Usage: node foxglove_live_client.mjs URL TOPIC[,TOPIC…]|* SECONDS read|stall [KEEP[,KEEP…]]
// Prints one JSON object: the advertised channels and, when reading, every message received
// on the topics (or, given KEEP, on those of them only: a viewer that takes everything but
// reports a few) with its log time and the wall-clock time it arrived (ns), and how many
// messages it received in all.
import protocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = protocol;

const [url, topicList, secondsText, mode, keepList] = process.argv.slice(2);
const topics = new Set(topicList.split(","));
const keep = keepList ? new Set(keepList.split(",")) : null;
let received = 0;
const seconds = Number(secondsText);
const ws = new WebSocket(url, ["foxglove.sdk.v1"]);
const client = new FoxgloveClient({ ws });
const channels = [];
const byId = new Map();
const bySubscription = new Map();
const messages = [];
const decoder = new TextDecoder();
let subprotocol = null;

client.on("open", () => {
  subprotocol = ws.protocol;
});
client.on("advertise", (list) => {
  for (const c of list) {
    channels.push(c);
    byId.set(c.id, c);
    if (topics.has(c.topic) || topics.has("*")) {
      const sub = client.subscribe(c.id);
      bySubscription.set(sub, c);
      if (mode === "stall") {
        // Stop reading: the server's queue for this client fills and must not hold the
        // recorder back.
        setTimeout(() => ws._socket.pause(), 300);
      }
    }
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const receivedNs = BigInt(Math.round((performance.timeOrigin + performance.now()) * 1e6));
  const channel = bySubscription.get(subscriptionId);
  if (!channel) return;
  received += 1;
  if (keep && !keep.has(channel.topic)) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  messages.push({
    topic: channel.topic,
    log_time_ns: timestamp.toString(),
    received_unix_ns: receivedNs.toString(),
    message: JSON.parse(decoder.decode(bytes)),
  });
});
client.on("error", (e) => {
  process.stderr.write(`client error: ${e}\n`);
});

setTimeout(() => {
  // Exit once the whole reply is out (a pipe takes 64 KiB at a time).
  process.stdout.write(JSON.stringify({ protocol: subprotocol, channels, messages, received }), () =>
    process.exit(0),
  );
}, seconds * 1000);
