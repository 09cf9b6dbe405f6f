// Test helper run by tests/foxglove: Foxglove's own TypeScript MCAP reader and JSON Schemas.
//   node foxglove_tools.js schemas            -> {"foxglove.X": <JSON Schema>, ...}
//   node foxglove_tools.js read FILE.mcap     -> what the indexed reader found, and every problem
"use strict";
const fs = require("fs");

async function schemas() {
  const all = require("@foxglove/schemas/jsonschema");
  const out = {};
  for (const [name, schema] of Object.entries(all)) {
    if (schema && typeof schema === "object" && typeof schema.title === "string") out[schema.title] = schema;
  }
  return out;
}

async function read(path) {
  const { McapIndexedReader } = require("@mcap/core");
  const { loadDecompressHandlers } = require("@mcap/support");
  const problems = [];
  const warn = console.warn;
  console.warn = (...args) => problems.push("console.warn: " + args.join(" "));
  const fd = fs.openSync(path, "r");
  const size = BigInt(fs.fstatSync(fd).size);
  const readable = {
    size: async () => size,
    read: async (offset, length) => {
      const buf = Buffer.alloc(Number(length));
      fs.readSync(fd, buf, 0, Number(length), Number(offset));
      return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
    },
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: await loadDecompressHandlers() });
  if (reader.chunkIndexes.length === 0) problems.push("no chunk indexes: not an indexed file");
  if (reader.statistics === undefined) problems.push("no statistics record");
  const channels = {};
  for (const ch of reader.channelsById.values()) {
    const schema = reader.schemasById.get(ch.schemaId);
    if (schema === undefined) { problems.push(`channel ${ch.topic} has no schema`); continue; }
    if (ch.messageEncoding !== "json") problems.push(`channel ${ch.topic}: message encoding ${ch.messageEncoding}`);
    if (schema.encoding !== "jsonschema") problems.push(`schema ${schema.name}: encoding ${schema.encoding}`);
    try { JSON.parse(new TextDecoder("utf-8", { fatal: true }).decode(schema.data)); }
    catch (e) { problems.push(`schema ${schema.name} is not JSON: ${e}`); }
    channels[ch.topic] = { schema: schema.name, count: 0 };
  }
  const decoder = new TextDecoder("utf-8", { fatal: true });
  let last = -1n, total = 0;
  for await (const msg of reader.readMessages({ validateCrcs: true })) {
    const ch = reader.channelsById.get(msg.channelId);
    if (msg.logTime < last) problems.push(`messages out of log-time order on ${ch.topic}`);
    last = msg.logTime;
    try { JSON.parse(decoder.decode(msg.data)); }
    catch (e) { problems.push(`${ch.topic}: a message is not strict JSON: ${e}`); }
    channels[ch.topic].count += 1;
    total += 1;
  }
  const stats = reader.statistics;
  if (stats !== undefined && Number(stats.messageCount) !== total)
    problems.push(`statistics count ${stats.messageCount} but ${total} messages read`);
  let metadata = 0;
  for await (const _ of reader.readMetadata()) metadata += 1;
  fs.closeSync(fd);
  console.warn = warn;
  return { messages: total, metadata, chunks: reader.chunkIndexes.length, channels, problems };
}

(async () => {
  const [cmd, arg] = process.argv.slice(2);
  const out = cmd === "schemas" ? await schemas() : await read(arg);
  process.stdout.write(JSON.stringify(out));
})().catch((e) => { process.stderr.write(String(e && e.stack || e)); process.exit(1); });
