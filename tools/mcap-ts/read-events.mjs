// Reads a hil run log with the official TypeScript MCAP reader (@mcap/core, indexed) and prints
// one JSON object: the /hil/events channel's schema and encoding, every event (log time in ns as
// a string, level, message), and the number of /hil/tick messages.
// Usage: node tools/mcap-ts/read-events.mjs RUN.mcap   (after `npm ci` in tools/mcap-ts)
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { decompress } from "fzstd";

const path = process.argv[2];
const fh = await open(path, "r");
const readable = {
  size: async () => BigInt((await fh.stat()).size),
  read: async (offset, size) => {
    const buf = new Uint8Array(Number(size));
    await fh.read(buf, 0, Number(size), Number(offset));
    return buf;
  },
};
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { zstd: (data, size) => decompress(data, new Uint8Array(Number(size))) },
});
const byTopic = new Map([...reader.channelsById.values()].map((c) => [c.topic, c]));
const events = byTopic.get("/hil/events");
const out = { events: [], ticks: 0 };
if (events) {
  const schema = reader.schemasById.get(events.schemaId);
  out.schema = { name: schema.name, encoding: schema.encoding };
  out.message_encoding = events.messageEncoding;
}
const text = new TextDecoder();
for await (const m of reader.readMessages({ topics: ["/hil/events", "/hil/tick"] })) {
  if (events && m.channelId === events.id) {
    const msg = JSON.parse(text.decode(m.data));
    out.events.push({ log_time: m.logTime.toString(), level: msg.level, message: msg.message });
  } else {
    out.ticks += 1;
  }
}
await fh.close();
console.log(JSON.stringify(out));
