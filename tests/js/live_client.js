// Connect Foxglove's own WebSocket client (@foxglove/ws-protocol's FoxgloveClient, which offers
// only the "foxglove.websocket.v1" subprotocol) to a live run, subscribe to one topic, decode N
// messages with the protobuf schema the server advertises and print one JSON line:
// {protocol, schemaName, messages: [{logTime, msg}]}. Used by tests/test_live_js.py.
// Usage: node live_client.js URL TOPIC N TIMEOUT_S
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [url, topic, n, timeoutS] = [process.argv[2], process.argv[3], Number(process.argv[4]),
  Number(process.argv[5])];
const timer = setTimeout(() => { console.error(`timed out after ${timeoutS} s`); process.exit(1); },
  timeoutS * 1000);
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
let type = null, schemaName = null, subId = null;
const messages = [];
client.on("error", (e) => { console.error(String(e)); process.exit(1); });
client.on("advertise", (channels) => {
  const ch = channels.find((c) => c.topic === topic);
  if (!ch || subId !== null) return;
  const fds = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
  type = protobuf.Root.fromDescriptor(fds).lookupType(ch.schemaName);
  schemaName = ch.schemaName;
  subId = client.subscribe(ch.id);
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  if (subscriptionId !== subId || messages.length >= n) return;
  const msg = type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  messages.push({ logTime: timestamp.toString(), msg: type.toObject(msg, { longs: Number }) });
  if (messages.length === n) {
    console.log(JSON.stringify({ protocol: ws.protocol, schemaName, messages }));
    clearTimeout(timer);
    client.close();
  }
});
