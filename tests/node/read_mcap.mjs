// An MCAP reader that shares no code with gcs or the Python `mcap` package: Foxglove's @mcap/core
// (TypeScript), zstd by fzstd. `node read_mcap.mjs FILE` prints one JSON object:
//   {mode, messages, channels: [{id, topic, schema, messageEncoding, messages}], metadata: [{name, metadata}],
//    error}
// mode "indexed": the file has a footer and summary, read through its index (CRCs checked);
// mode "stream": no usable summary, read record by record until the first record that does not read.
import { readFile } from "node:fs/promises";

import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { decompress } from "fzstd";

const decompressHandlers = {
  zstd: (buffer, decompressedSize) => decompress(buffer, new Uint8Array(Number(decompressedSize))),
};

function summary(mode, channels, schemas, counts, metadata, error) {
  const out = [];
  for (const [id, ch] of [...channels].sort((a, b) => a[0] - b[0])) {
    const schema = schemas.get(ch.schemaId);
    out.push({
      id,
      topic: ch.topic,
      schema: schema ? schema.name : "",
      messageEncoding: ch.messageEncoding,
      messages: counts.get(id) ?? 0,
    });
  }
  const messages = [...counts.values()].reduce((a, b) => a + b, 0);
  return { mode, messages, channels: out, metadata, error };
}

async function indexed(data) {
  const readable = {
    size: async () => BigInt(data.byteLength),
    read: async (offset, size) => data.subarray(Number(offset), Number(offset + size)),
  };
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
  const counts = new Map();
  let error = null;
  try {
    for await (const msg of reader.readMessages({ validateCrcs: true })) {
      counts.set(msg.channelId, (counts.get(msg.channelId) ?? 0) + 1);
    }
  } catch (e) {
    error = String(e && e.message ? e.message : e);
  }
  const metadata = [];
  for await (const md of reader.readMetadata()) {
    metadata.push({ name: md.name, metadata: Object.fromEntries(md.metadata) });
  }
  return summary("indexed", reader.channelsById, reader.schemasById, counts, metadata, error);
}

function streamed(data) {
  const reader = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  const channels = new Map();
  const schemas = new Map();
  const counts = new Map();
  const metadata = [];
  let error = null;
  try {
    reader.append(data);
    for (let rec; (rec = reader.nextRecord()); ) {
      if (rec.type === "Schema") schemas.set(rec.id, rec);
      else if (rec.type === "Channel") channels.set(rec.id, rec);
      else if (rec.type === "Message") counts.set(rec.channelId, (counts.get(rec.channelId) ?? 0) + 1);
      else if (rec.type === "Metadata") metadata.push({ name: rec.name, metadata: Object.fromEntries(rec.metadata) });
    }
    if (!reader.done()) error = `ends after ${data.byteLength - reader.bytesRemaining()} bytes: incomplete record`;
  } catch (e) {
    error = String(e && e.message ? e.message : e);
  }
  return summary("stream", channels, schemas, counts, metadata, error);
}

const data = new Uint8Array(await readFile(process.argv[2]));
let result;
try {
  result = await indexed(data);
} catch (e) {
  result = streamed(data);
  result.indexedError = String(e && e.message ? e.message : e);
}
process.stdout.write(JSON.stringify(result) + "\n");
