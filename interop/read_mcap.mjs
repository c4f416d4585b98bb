// Reads an MCAP file with the official TypeScript reader (@mcap/core) and prints, as JSON,
// the message count of every topic found by reading every message, and the summary's counts.
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { decompress } from "fzstd";

const path = process.argv[2];
const handle = await open(path, "r");
const size = BigInt((await handle.stat()).size);
const readable = {
  size: async () => size,
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    await handle.read(buffer, 0, Number(length), Number(offset));
    return buffer;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, decompressedSize) => decompress(data, new Uint8Array(Number(decompressedSize))) },
});
const counted = {};
const topicOf = new Map([...reader.channelsById.values()].map((c) => [c.id, c.topic]));
let last = -1n;
let ordered = true;
for await (const message of reader.readMessages()) {
  const topic = topicOf.get(message.channelId);
  counted[topic] = (counted[topic] ?? 0) + 1;
  if (message.logTime < last) ordered = false;
  last = message.logTime;
  JSON.parse(new TextDecoder().decode(message.data));
}
const summary = {};
for (const [id, n] of reader.statistics.channelMessageCounts) summary[topicOf.get(id)] = Number(n);
console.log(JSON.stringify({ counted, summary, ordered, library: reader.header.library }));
await handle.close();
