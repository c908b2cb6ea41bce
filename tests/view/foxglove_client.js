// Connects to formation_view with Foxglove's own protocol client
// (@foxglove/ws-protocol's FoxgloveClient), subscribes to every advertised
// channel and decodes each message with the channel's advertised Protobuf
// schema (protobufjs). Usage: node foxglove_client.js URL MIN_PER_CHANNEL TIMEOUT_S OUT.json [TOPICS]
// (TOPICS: a comma-separated subset to subscribe to, e.g. /scene,/tf as a 3D
// panel does; default every channel). Exit 0 when every channel subscribed to
// gave MIN_PER_CHANNEL messages that decode.
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");
const fs = require("fs");

const [url, minArg, timeoutArg, outPath, topicsArg] = process.argv.slice(2);
const only = topicsArg ? new Set(topicsArg.split(",")) : null;
const min = Number(minArg), timeoutS = Number(timeoutArg);
const client = new FoxgloveClient({ ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]) });
const channels = new Map(); // subscription id -> {topic, schemaName, type, count, bad, sample}
const result = { url, serverInfo: null, channels: {}, errors: [] };

function finish(code) {
  for (const c of channels.values())
    result.channels[c.topic] = { schemaName: c.schemaName, count: c.count, undecodable: c.bad, sample: c.sample };
  fs.writeFileSync(outPath, JSON.stringify(result, null, 1));
  client.close();
  process.exit(code);
}

client.on("serverInfo", (info) => { result.serverInfo = info; });
client.on("status", (s) => { result.errors.push(s); });
client.on("error", (e) => { result.errors.push(String(e && e.message ? e.message : e)); });
client.on("advertise", (list) => {
  for (const ch of list) {
    if (only && !only.has(ch.topic)) continue;
    if (ch.encoding !== "protobuf" || ch.schemaEncoding !== "protobuf") {
      result.errors.push(`channel ${ch.topic}: encoding ${ch.encoding}/${ch.schemaEncoding}`);
      continue;
    }
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
    const root = protobuf.Root.fromDescriptor(set);
    const type = root.lookupType(ch.schemaName);
    const id = client.subscribe(ch.id);
    channels.set(id, { topic: ch.topic, schemaName: ch.schemaName, type, count: 0, bad: 0, sample: null });
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const c = channels.get(subscriptionId);
  if (!c) return;
  try {
    const m = c.type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    c.count++;
    if (!c.sample) c.sample = c.type.toObject(m, { longs: String, defaults: false });
  } catch (e) {
    c.bad++;
  }
  if (channels.size > 0 && [...channels.values()].every((x) => x.count >= min)) finish(0);
});
setTimeout(() => finish(1), timeoutS * 1000);
