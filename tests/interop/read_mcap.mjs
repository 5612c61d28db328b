// Read a plant recording with the official TypeScript MCAP reader (@mcap/core).
//
//     node read_mcap.mjs RECORDING.mcap
//
// 1. McapIndexedReader (footer, summary section, chunk and message indexes; summary
//    and chunk CRCs checked): every message is read, its channel and
//    schema looked up (message encoding "json", schema encoding "jsonschema"), and its
//    bytes decoded as UTF-8 and JSON.parse'd. The summary statistics must agree with
//    what was read: message_count, every channel's count, channel_count,
//    schema_count, the first and last log times, and chunk, attachment and
//    metadata counts against their indexes.
// 2. McapStreamReader (the file front to back, without the indexes; chunk CRCs
//    checked) must see the same messages per channel, and the data section CRC in
//    DataEnd must match the file's bytes.
//
// zstd chunks are decompressed by @foxglove/wasm-zstd. Prints one line and exits 0
// when all is well; otherwise prints what failed (topic, log time, error) and
// exits 1. Exit 2: the file cannot be read. See tests/interop/README.md.

import { open } from "node:fs/promises";
import { createReadStream } from "node:fs";
import { crc32 } from "node:zlib";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import * as zstd from "@foxglove/wasm-zstd";

const MAX_SHOWN = 10;

const path = process.argv[2];
if (!path || process.argv.length !== 3) {
  console.error("usage: node read_mcap.mjs RECORDING.mcap");
  process.exit(2);
}

await zstd.isLoaded;
const decompressHandlers = {
  zstd: (buffer, decompressedSize) => zstd.decompress(buffer, Number(decompressedSize)),
};

const failures = [];
const fail = (topic, logTime, text) => failures.push({ topic, logTime, text });

// An IReadable over a file handle.
class FileReadable {
  constructor(handle) {
    this.handle = handle;
  }
  async size() {
    return BigInt((await this.handle.stat()).size);
  }
  async read(offset, size) {
    const buf = Buffer.allocUnsafe(Number(size));
    const { bytesRead } = await this.handle.read(buf, 0, Number(size), Number(offset));
    if (bytesRead !== Number(size)) {
      throw new Error(`short read at ${offset}: ${bytesRead} of ${size} bytes`);
    }
    return buf;
  }
}

let handle;
try {
  handle = await open(path, "r");
} catch (e) {
  console.log(`typescript mcap: cannot open ${path}: ${e.message}`);
  process.exit(2);
}

let reader;
try {
  reader = await McapIndexedReader.Initialize({
    readable: new FileReadable(handle),
    decompressHandlers,
  });
} catch (e) {
  console.log(`typescript mcap: ${path}: cannot read the footer and summary: ${e.message}`);
  process.exit(2);
}

// 1. Every message through the indexes.
const decoder = new TextDecoder("utf-8", { fatal: true });
const counts = new Map(); // channel id -> number
let n = 0;
let firstLog;
let lastLog;
try {
  for await (const message of reader.readMessages({ validateCrcs: true })) {
    n += 1;
    counts.set(message.channelId, (counts.get(message.channelId) ?? 0) + 1);
    const t = message.logTime;
    if (firstLog === undefined || t < firstLog) firstLog = t;
    if (lastLog === undefined || t > lastLog) lastLog = t;
    const channel = reader.channelsById.get(message.channelId);
    if (!channel) {
      fail(`channel ${message.channelId}`, t, "no such channel in the summary");
      continue;
    }
    if (channel.messageEncoding !== "json") {
      fail(channel.topic, t, `message encoding ${JSON.stringify(channel.messageEncoding)}, not "json"`);
      continue;
    }
    const schema = reader.schemasById.get(channel.schemaId);
    if (!schema) {
      fail(channel.topic, t, `channel ${channel.id} has no schema (schema_id ${channel.schemaId})`);
      continue;
    }
    if (schema.encoding !== "jsonschema") {
      fail(channel.topic, t, `schema ${schema.name} encoding ${JSON.stringify(schema.encoding)}, not "jsonschema"`);
      continue;
    }
    try {
      const value = JSON.parse(decoder.decode(message.data));
      if (value === null || typeof value !== "object" || Array.isArray(value)) {
        fail(channel.topic, t, `decodes to ${value === null ? "null" : typeof value}, not an object`);
      }
    } catch (e) {
      fail(channel.topic, t, `not JSON: ${e.message}`);
    }
  }
} catch (e) {
  console.log(`typescript mcap: ${path}: reading failed after ${n} messages: ${e.message}`);
  process.exit(1);
}

// Every schema must itself be JSON.
for (const schema of reader.schemasById.values()) {
  try {
    JSON.parse(decoder.decode(schema.data));
  } catch (e) {
    fail("-", 0n, `schema ${schema.name} (id ${schema.id}) is not JSON: ${e.message}`);
  }
}

// The summary section against what was read.
const st = reader.statistics;
if (!st) {
  fail("(summary)", 0n, "the summary section has no Statistics record");
} else {
  if (st.messageCount !== BigInt(n)) {
    fail("(summary)", 0n, `statistics message_count ${st.messageCount}, read ${n}`);
  }
  if (st.channelCount !== reader.channelsById.size) {
    fail("(summary)", 0n, `statistics channel_count ${st.channelCount}, summary has ${reader.channelsById.size} channels`);
  }
  if (st.schemaCount !== reader.schemasById.size) {
    fail("(summary)", 0n, `statistics schema_count ${st.schemaCount}, summary has ${reader.schemasById.size} schemas`);
  }
  for (const [what, want, got] of [
    ["chunk_count", st.chunkCount, reader.chunkIndexes.length],
    ["attachment_count", st.attachmentCount, reader.attachmentIndexes.length],
    ["metadata_count", st.metadataCount, reader.metadataIndexes.length],
  ]) {
    if (want !== got) fail("(summary)", 0n, `statistics ${what} ${want}, the summary section indexes ${got}`);
  }
  const ids = new Set([...st.channelMessageCounts.keys(), ...counts.keys(), ...reader.channelsById.keys()]);
  for (const id of [...ids].sort((a, b) => a - b)) {
    const want = st.channelMessageCounts.get(id) ?? 0n;
    const got = BigInt(counts.get(id) ?? 0);
    const topic = reader.channelsById.get(id)?.topic ?? `channel ${id}`;
    if (want !== got) fail(topic, 0n, `statistics count ${want}, read ${got}`);
  }
  if (n > 0 && (st.messageStartTime !== firstLog || st.messageEndTime !== lastLog)) {
    fail("(summary)", 0n,
      `statistics time range [${st.messageStartTime}, ${st.messageEndTime}], read [${firstLog}, ${lastLog}]`);
  }
}

// 2. The same file front to back with the stream reader, and the data section CRC.
const streamed = new Map();
let streamedN = 0;
let dataEnd;
let sawFooter = false;
const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
let crc = 0;
let crcBytes = 0n; // bytes of the data section fed to the CRC so far
const dataEndOffset = reader.dataEndOffset;
try {
  for await (const chunk of createReadStream(path, { highWaterMark: 1 << 20 })) {
    if (crcBytes < dataEndOffset) {
      const take = Number(dataEndOffset - crcBytes < BigInt(chunk.length) ? dataEndOffset - crcBytes : BigInt(chunk.length));
      crc = crc32(chunk.subarray(0, take), crc);
      crcBytes += BigInt(take);
    }
    stream.append(chunk);
    for (let record; (record = stream.nextRecord()); ) {
      if (record.type === "Message") {
        streamedN += 1;
        streamed.set(record.channelId, (streamed.get(record.channelId) ?? 0) + 1);
      } else if (record.type === "DataEnd") {
        dataEnd = record;
      } else if (record.type === "Footer") {
        sawFooter = true;
      }
    }
  }
  if (!stream.done() || !sawFooter) fail("(stream)", 0n, "the stream reader did not reach a valid footer");
} catch (e) {
  fail("(stream)", 0n, `McapStreamReader failed after ${streamedN} messages: ${e.message}`);
}
if (streamedN !== n) fail("(stream)", 0n, `McapStreamReader read ${streamedN} messages, the indexed reader ${n}`);
for (const [id, c] of counts) {
  if ((streamed.get(id) ?? 0) !== c) {
    const topic = reader.channelsById.get(id)?.topic ?? `channel ${id}`;
    fail(topic, 0n, `McapStreamReader read ${streamed.get(id) ?? 0} messages, the indexed reader ${c}`);
  }
}
if (!dataEnd) {
  fail("(stream)", 0n, "no DataEnd record");
} else if (dataEnd.dataSectionCrc !== 0 && dataEnd.dataSectionCrc !== crc >>> 0) {
  fail("(stream)", 0n, `data section CRC ${crc >>> 0}, DataEnd says ${dataEnd.dataSectionCrc}`);
}
await handle.close();

const channels = reader.channelsById.size;
if (failures.length === 0) {
  const crcNote = dataEnd && dataEnd.dataSectionCrc !== 0 ? ", data section CRC ok" : "";
  console.log(
    `typescript mcap: ${n} messages on ${channels} channels, all JSON-parsed, ` +
      `indexed and streamed readers agree with the summary statistics${crcNote}`,
  );
  process.exit(0);
}
console.log(
  `typescript mcap: FAILED: ${failures.length} failure(s) in ${n} messages on ${channels} channels of ${path} ` +
    `(writer: ${JSON.stringify(reader.header.library)})`,
);
for (const { topic, logTime, text } of failures.slice(0, MAX_SHOWN)) {
  console.log(`  ${topic} log_time ${logTime}: ${text}`);
}
if (failures.length > MAX_SHOWN) console.log(`  ... and ${failures.length - MAX_SHOWN} more`);
process.exit(1);
