// Read an umsnn-mj log with Foxglove's own MCAP reader (@mcap/core, lz4 via @foxglove/wasm-lz4)
// and decode every message with the protobuf schema the file carries; print one JSON line:
// {topic: {schema, n, first}} plus the metadata and attachment names. Used by tests/test_foxglove_js.py.
const { McapIndexedReader } = require("@mcap/core");
const { FileHandleReadable } = require("@mcap/nodejs");
const decompressLZ4 = require("@foxglove/wasm-lz4");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");
const fs = require("fs/promises");

(async () => {
  await decompressLZ4.isLoaded;
  const fh = await fs.open(process.argv[2], "r");
  const reader = await McapIndexedReader.Initialize({
    readable: new FileHandleReadable(fh),
    decompressHandlers: { lz4: (buf, size) => decompressLZ4(buf, Number(size)) },
  });
  const types = new Map();
  for (const [id, ch] of reader.channelsById) {
    const sc = reader.schemasById.get(ch.schemaId);
    const fds = descriptor.FileDescriptorSet.decode(sc.data);
    const root = protobuf.Root.fromDescriptor(fds);
    types.set(id, { topic: ch.topic, type: root.lookupType(sc.name), n: 0, first: null });
  }
  for await (const m of reader.readMessages()) {
    const t = types.get(m.channelId);
    const msg = t.type.decode(m.data);
    if (t.n === 0) t.first = t.type.toObject(msg, { longs: Number });
    t.n++;
  }
  const out = { topics: {}, metadata: reader.metadataIndexes.map((x) => x.name),
                attachments: reader.attachmentIndexes.map((a) => a.name) };
  for (const t of types.values()) out.topics[t.topic] = { schema: t.type.fullName, n: t.n, first: t.first };
  console.log(JSON.stringify(out));
  await fh.close();
})().catch((e) => { console.error(e); process.exit(1); });
