// Reads an MCAP file written by `formation export --mcap` with Foxglove's own
// reader (@mcap/core: McapIndexedReader from the footer and summary, and
// McapStreamReader front to back with every CRC checked), decodes each message
// with its channel's Protobuf schema (protobufjs) and compares with the record:
// the message count per topic, and every pose against the CSV export.
// Usage: node mcap_check.js FILE.mcap EXPECTED_COUNTS.json POSE.csv OUT.json
// (EXPECTED_COUNTS: {"topic": count}). Exit 0 when everything matches.
"use strict";
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const fzstd = require("fzstd");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");
const fs = require("fs");

const [file, expectedPath, poseCsv, outPath] = process.argv.slice(2);
const expected = JSON.parse(fs.readFileSync(expectedPath, "utf8"));
const decompressHandlers = { zstd: (buf, size) => fzstd.decompress(buf, new Uint8Array(Number(size))) };
const fails = [];
const result = { file, topics: {}, stream: {}, fails };
const check = (ok, what) => {
  console.log((ok ? "PASS " : "FAIL ") + what);
  if (!ok) fails.push(what);
};

function typeOf(schema) {
  const set = descriptor.FileDescriptorSet.decode(schema.data);
  return protobuf.Root.fromDescriptor(set).lookupType(schema.name);
}

async function indexed(bytes) {
  const readable = {
    size: async () => BigInt(bytes.length),
    read: async (offset, length) => bytes.subarray(Number(offset), Number(offset + length)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const types = new Map();
  for (const [id, ch] of reader.channelsById) {
    const schema = reader.schemasById.get(ch.schemaId);
    types.set(id, { topic: ch.topic, type: typeOf(schema), schema: schema.name });
    result.topics[ch.topic] = { schema: schema.name, count: 0, undecodable: 0 };
    check(ch.messageEncoding === "protobuf" && schema.encoding === "protobuf",
          `${ch.topic}: protobuf messages with a protobuf schema (${ch.messageEncoding}/${schema.encoding})`);
  }
  const poses = new Map();
  let last = -1n, ordered = true;
  for await (const m of reader.readMessages({ validateCrcs: true })) {
    const c = types.get(m.channelId);
    const t = result.topics[c.topic];
    ordered = ordered && m.logTime >= last;
    last = m.logTime;
    let msg;
    try {
      msg = c.type.decode(m.data);
    } catch (e) {
      t.undecodable++;
      continue;
    }
    t.count++;
    if (c.topic === "/formation/pose") poses.set(`${msg.robot} ${msg.stamp.seq}`, msg);
  }
  check(ordered, "the indexed reader gives messages in log-time order");
  for (const [topic, n] of Object.entries(expected)) {
    const t = result.topics[topic] || { count: 0, undecodable: 0 };
    check(t.count === n && t.undecodable === 0, `${topic}: ${t.count} messages decode (record: ${n}), ${t.undecodable} do not`);
  }
  const scene = (result.topics["/scene"] || {}).count || 0, tf = (result.topics["/tf"] || {}).count || 0;
  check(scene > 0 && tf === scene, `/scene and /tf: one message each a frame (${scene}, ${tf})`);
  const stats = reader.statistics;
  const total = Object.values(result.topics).reduce((a, t) => a + t.count, 0);
  check(stats && Number(stats.messageCount) === total, `Statistics: ${stats && stats.messageCount} messages, read ${total}`);
  const meta = [];
  for await (const m of reader.readMetadata({ name: "run" })) meta.push(Object.fromEntries(m.metadata));
  result.metadata = meta;
  check(meta.length === 1 && meta[0].scenario && meta[0].scenario_text.length > 0,
        `the run's metadata (scenario ${meta.length ? meta[0].scenario : "none"}, its text)`);
  // Every pose equals the record's (the CSV export's row with that robot and seq).
  const lines = fs.readFileSync(poseCsv, "utf8").trim().split("\n");
  const cols = lines[0].split(",");
  const col = (n) => cols.indexOf(n);
  let compared = 0, worst = 0, missing = 0;
  for (const line of lines.slice(1)) {
    const r = line.split(",");
    const m = poses.get(`${r[col("robot")]} ${r[col("seq")]}`);
    if (!m) {
      missing++;
      continue;
    }
    compared++;
    worst = Math.max(worst, Math.abs(m.x - Number(r[col("x")])), Math.abs(m.y - Number(r[col("y")])),
                     Math.abs(m.theta - Number(r[col("theta")])));
  }
  check(compared === lines.length - 1 && missing === 0 && worst < 1e-12,
        `every pose is the record's: ${compared} compared, ${missing} missing, worst difference ${worst}`);
}

function stream(bytes) {
  // Front to back, the way a player without the index reads, every CRC checked.
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  reader.append(bytes);
  const counts = {};
  let rec, footer = false;
  while ((rec = reader.nextRecord())) {
    counts[rec.type] = (counts[rec.type] || 0) + 1;
    if (rec.type === "Footer") footer = true;
  }
  result.stream = counts;
  check(reader.done() && footer, `the stream reader reaches the footer (${JSON.stringify(counts)})`);
}

(async () => {
  const bytes = new Uint8Array(fs.readFileSync(file));
  try {
    stream(bytes);
    await indexed(bytes);
  } catch (e) {
    check(false, `reading ${file}: ${e && e.stack ? e.stack : e}`);
  }
  fs.writeFileSync(outPath, JSON.stringify(result, null, 1));
  process.exit(fails.length ? 1 : 0);
})();
