#!/usr/bin/env node
// Decode MCAP files (or a rosbag2 bag directory of them) the way Foxglove / Lichtblick do.
// Used by the tests through tests/foxglove_support.py (decode_with_foxglove); the pinned
// libraries come from package-lock.json here (ros2_ws/bootstrap.sh runs npm ci).
//
//   node decode_mcap.mjs FILE.mcap|BAG_DIR [--dump TOPIC ...] [--max-dump N]
//
// Reading: @mcap/core McapIndexedReader over a Node file handle, chunk decompression
// (zstd, lz4, bz2) from @mcap/support loadDecompressHandlers(). A file without a usable
// summary/index falls back to McapStreamReader, as Foxglove does for unindexed files.
//
// Decoding mirrors packages/mcap-support/src/parseChannel.ts of foxglove/studio and
// lichtblick-suite/lichtblick for message encoding "cdr" + schema encoding "ros2msg":
//   parsed = parse(schemaText, { ros2: true })       // @foxglove/rosmsg
//   reader = new MessageReader(parsed)                // @foxglove/rosmsg2-serialization
//   reader.readMessage(data)
// including the "empty schema is an error unless std_msgs/[msg/]Empty" rule. The schema is
// parsed once per channel (as Foxglove does); a parse error fails every message of it.
// Chunk and data CRCs are checked.
//
// Output: one JSON object on stdout:
//   files[]: {path, reader ("indexed" | "stream", with index_error), header,
//             schemas {id: {name, encoding, bytes, parse: "ok"|"error", error, types}},
//             topics {topic: {schema_name, message_count, decoded_ok, decode_failed,
//                             trailing_bytes, first_error, statistics_count}},
//             dump {topic: [{log_time, publish_time, sequence, bytes, message | error}]}}
//   totals: {messages, decoded_ok, decode_failed, schemas, schemas_failed}
// In dumped messages: bigint -> number when exactly representable, else a decimal string;
// typed arrays -> arrays; NaN and +-Infinity -> strings; times as {sec, nanosec}.
// Exit 0 when every input could be read, 2 otherwise (details in read_error).

import { open, readdir, readFile, stat } from "node:fs/promises";
import path from "node:path";

import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import { parse as parseMessageDefinition } from "@foxglove/rosmsg";
import { MessageReader as ROS2MessageReader } from "@foxglove/rosmsg2-serialization";

const KNOWN_EMPTY_SCHEMA_NAMES = ["std_msgs/Empty", "std_msgs/msg/Empty"];

function usage(msg) {
  if (msg) process.stderr.write(`decode_mcap: ${msg}\n`);
  process.stderr.write(
    "usage: node decode_mcap.mjs FILE.mcap|BAG_DIR [--dump TOPIC ...] [--max-dump N]\n",
  );
  process.exit(2);
}

function parseArgs(argv) {
  const opts = { input: undefined, dump: new Set(), maxDump: Infinity };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === "--dump") {
      let n = 0;
      while (i + 1 < argv.length && !argv[i + 1].startsWith("--")) {
        opts.dump.add(argv[++i]);
        n++;
      }
      if (n === 0) usage("--dump needs at least one topic");
    } else if (a === "--max-dump") {
      const v = Number(argv[++i]);
      if (!Number.isInteger(v) || v < 0) usage("--max-dump needs an integer >= 0");
      opts.maxDump = v;
    } else if (a === "-h" || a === "--help") {
      usage();
    } else if (a.startsWith("--")) {
      usage(`unknown option ${a}`);
    } else if (opts.input === undefined) {
      opts.input = a;
    } else {
      usage(`unexpected argument ${a}`);
    }
  }
  if (opts.input === undefined) usage("no input given");
  return opts;
}

/** IReadable over a Node file handle (what @mcap/nodejs FileHandleReadable does). */
class FileReadable {
  constructor(handle, size) {
    this.handle = handle;
    this.fileSize = size;
  }
  async size() {
    return this.fileSize;
  }
  async read(offset, size) {
    if (offset + size > this.fileSize) {
      throw new Error(`read past end of file: ${offset}+${size} > ${this.fileSize}`);
    }
    const buf = new Uint8Array(Number(size));
    let done = 0;
    while (done < buf.length) {
      const { bytesRead } = await this.handle.read(buf, done, buf.length - done, Number(offset) + done);
      if (bytesRead === 0) throw new Error("unexpected end of file");
      done += bytesRead;
    }
    return buf;
  }
}

/** Foxglove's parseChannel(), reduced to what a ROS 2 bag can contain. */
function parseChannel(channel) {
  const schema = channel.schema;
  if (
    ["ros1msg", "ros2msg", "ros2idl"].includes(schema?.encoding ?? "") &&
    schema.data.length === 0 &&
    !KNOWN_EMPTY_SCHEMA_NAMES.includes(schema.name)
  ) {
    throw new Error(`Schema for ${schema.name} is empty`);
  }
  if (channel.messageEncoding !== "cdr") {
    throw new Error(`harness: message encoding '${channel.messageEncoding}' not handled (only cdr)`);
  }
  if (schema?.encoding !== "ros2msg" && schema?.encoding !== "ros2idl" && schema?.encoding !== "omgidl") {
    throw new Error(
      `Message encoding cdr with ${schema == undefined ? "no encoding" : `schema encoding '${schema.encoding}'`} ` +
        `is not supported (expected "ros2msg" or "ros2idl")`,
    );
  }
  if (schema.encoding !== "ros2msg") {
    throw new Error(`harness: schema encoding '${schema.encoding}' is supported by Foxglove but not by this harness`);
  }
  const text = new TextDecoder().decode(schema.data);
  const parsedDefinitions = parseMessageDefinition(text, { ros2: true });
  const reader = new ROS2MessageReader(parsedDefinitions); // no options, as in Foxglove
  return { parsedDefinitions, reader };
}

/** JSON-safe copy: bigint -> number if safe else string, typed arrays -> arrays, NaN/Inf -> strings. */
function toJsonValue(v) {
  if (typeof v === "bigint") return Number.isSafeInteger(Number(v)) && BigInt(Number(v)) === v ? Number(v) : v.toString();
  if (typeof v === "number") return Number.isFinite(v) ? v : String(v);
  if (v == null || typeof v !== "object") return v;
  if (ArrayBuffer.isView(v)) return Array.from(v, toJsonValue);
  if (Array.isArray(v)) return v.map(toJsonValue);
  const out = {};
  for (const [k, x] of Object.entries(v)) out[k] = toJsonValue(x);
  return out;
}

function errText(e) {
  return e instanceof Error ? e.message : String(e);
}

async function openReader(file) {
  const st = await stat(file);
  if (!st.isFile()) throw new Error(`${file} is not a regular file`);
  const handle = await open(file, "r");
  const decompressHandlers = await loadDecompressHandlers();
  const readable = new FileReadable(handle, BigInt(st.size));
  try {
    const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers });
    return {
      kind: "indexed",
      handle,
      header: reader.header,
      schemas: reader.schemasById,
      channels: reader.channelsById,
      statistics: reader.statistics,
      messages: () => reader.readMessages({ validateCrcs: true }),
    };
  } catch (indexErr) {
    // Unindexed or truncated file: stream it (Foxglove does the same).
    const bytes = await readFile(file);
    const stream = new McapStreamReader({ decompressHandlers, validateCrcs: true });
    stream.append(bytes);
    const schemas = new Map();
    const channels = new Map();
    const records = [];
    let header;
    let rec;
    try {
      while ((rec = stream.nextRecord())) {
        if (rec.type === "Header") header = rec;
        else if (rec.type === "Schema") schemas.set(rec.id, rec);
        else if (rec.type === "Channel") channels.set(rec.id, rec);
        else if (rec.type === "Message") records.push(rec);
      }
    } catch (streamErr) {
      if (header == undefined) {
        await handle.close();
        throw new Error(`indexed reader: ${errText(indexErr)}; stream reader: ${errText(streamErr)}`);
      }
    }
    if (header == undefined) {
      await handle.close();
      throw new Error(`indexed reader: ${errText(indexErr)}; stream reader: no MCAP header`);
    }
    return {
      kind: "stream",
      indexError: errText(indexErr),
      streamDone: stream.done(),
      handle,
      header,
      schemas,
      channels,
      statistics: undefined,
      messages: async function* () {
        yield* records;
      },
    };
  }
}

async function decodeFile(file, opts) {
  const out = { path: file };
  let src;
  try {
    src = await openReader(file);
  } catch (e) {
    out.read_error = errText(e);
    return { result: out, readable: false };
  }
  try {
    out.reader = src.kind;
    if (src.indexError) {
      out.index_error = src.indexError;
      out.stream_complete = src.streamDone;
    }
    out.header = { profile: src.header.profile, library: src.header.library };

    // Per schema: parse the way Foxglove does (once; the same text gives the same result).
    const schemas = {};
    for (const [id, s] of src.schemas) {
      const entry = { name: s.name, encoding: s.encoding, bytes: s.data.length };
      if (s.encoding === "ros2msg") {
        try {
          const parsed = parseMessageDefinition(new TextDecoder().decode(s.data), { ros2: true });
          entry.parse = "ok";
          entry.types = parsed.map((d) => d.name ?? "(root)");
        } catch (e) {
          entry.parse = "error";
          entry.error = errText(e);
        }
      } else {
        entry.parse = "not attempted";
      }
      schemas[id] = entry;
    }
    out.schemas = schemas;

    // Per channel: Foxglove's parseChannel, then decode every message.
    const perChannel = new Map();
    const topics = {};
    for (const [id, ch] of src.channels) {
      const schema = ch.schemaId === 0 ? undefined : src.schemas.get(ch.schemaId);
      const t = {
        channel_id: id,
        schema_id: ch.schemaId,
        schema_name: schema?.name ?? null,
        schema_encoding: schema?.encoding ?? null,
        message_encoding: ch.messageEncoding,
        message_count: 0,
        decoded_ok: 0,
        decode_failed: 0,
        trailing_bytes: 0,
        first_error: null,
      };
      if (src.statistics?.channelMessageCounts.has(id)) {
        t.statistics_count = Number(src.statistics.channelMessageCounts.get(id));
      }
      let parsed;
      try {
        parsed = parseChannel({ messageEncoding: ch.messageEncoding, schema });
      } catch (e) {
        t.first_error = `parseChannel: ${errText(e)}`;
      }
      const key = topics[ch.topic] ? `${ch.topic}#${id}` : ch.topic; // several channels, one topic
      topics[key] = t;
      perChannel.set(id, { t, parsed, dump: opts.dump.has(ch.topic) ? [] : undefined });
    }

    let total = 0;
    for await (const msg of src.messages()) {
      total++;
      const c = perChannel.get(msg.channelId);
      if (!c) continue;
      c.t.message_count++;
      let value;
      if (!c.parsed) {
        c.t.decode_failed++;
      } else {
        try {
          value = c.parsed.reader.readMessage(msg.data);
          c.t.decoded_ok++;
          if (c.parsed.reader.lastReadHadTrailingBytes?.()) c.t.trailing_bytes++;
        } catch (e) {
          c.t.decode_failed++;
          c.t.first_error ??= `readMessage: ${errText(e)}`;
          value = undefined;
        }
      }
      if (c.dump && c.dump.length < opts.maxDump) {
        c.dump.push({
          log_time: msg.logTime.toString(),
          publish_time: msg.publishTime.toString(),
          sequence: msg.sequence,
          bytes: msg.data.length,
          ...(value === undefined ? { error: c.t.first_error } : { message: toJsonValue(value) }),
        });
      }
    }
    out.message_count = total;
    out.topics = topics;
    const byTopic = {}; // dumps keyed by topic name
    for (const [id, c] of perChannel) {
      if (!c.dump) continue;
      const topic = src.channels.get(id).topic;
      byTopic[topic] = (byTopic[topic] ?? []).concat(c.dump);
    }
    if (opts.dump.size) out.dump = byTopic;
    return { result: out, readable: true };
  } catch (e) {
    out.read_error = errText(e);
    return { result: out, readable: false };
  } finally {
    await src.handle.close();
  }
}

/** Bag directory: files in metadata.yaml's relative_file_paths order, else every *.mcap, sorted. */
async function bagFiles(dir) {
  const names = (await readdir(dir)).filter((n) => n.endsWith(".mcap")).sort();
  let listed;
  let metadata = false;
  try {
    const yaml = await readFile(path.join(dir, "metadata.yaml"), "utf8");
    metadata = true;
    const m = /relative_file_paths:\s*\n((?:\s*-\s*.+\n?)+)/.exec(yaml);
    if (m) {
      listed = m[1]
        .split("\n")
        .map((l) => l.replace(/^\s*-\s*/, "").trim().replace(/^["']|["']$/g, ""))
        .filter((l) => l);
    }
  } catch {
    // no metadata.yaml: decode what is there
  }
  const files = listed ? [...listed, ...names.filter((n) => !listed.includes(n))] : names;
  return { metadata, listed: listed ?? null, files: files.map((f) => path.join(dir, f)) };
}

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  const out = { input: opts.input, kind: undefined, metadata_yaml: undefined, metadata_files: undefined, files: [] };
  let allReadable = true;
  let st;
  try {
    st = await stat(opts.input);
  } catch (e) {
    out.read_error = errText(e);
    process.stdout.write(JSON.stringify(out) + "\n");
    process.exitCode = 2;
    return;
  }
  let files;
  if (st.isDirectory()) {
    const bag = await bagFiles(opts.input);
    out.kind = "bag";
    out.metadata_yaml = bag.metadata;
    out.metadata_files = bag.listed;
    files = bag.files;
    if (files.length === 0) {
      out.read_error = "no .mcap file in the directory";
      allReadable = false;
    }
  } else {
    out.kind = "file";
    files = [opts.input];
  }
  const totals = { messages: 0, decoded_ok: 0, decode_failed: 0, schemas: 0, schemas_failed: 0 };
  for (const f of files) {
    const { result, readable } = await decodeFile(f, opts);
    allReadable &&= readable;
    out.files.push(result);
    for (const t of Object.values(result.topics ?? {})) {
      totals.messages += t.message_count;
      totals.decoded_ok += t.decoded_ok;
      totals.decode_failed += t.decode_failed;
    }
    for (const s of Object.values(result.schemas ?? {})) {
      totals.schemas++;
      if (s.parse === "error") totals.schemas_failed++;
    }
  }
  out.totals = totals;
  // exitCode, not process.exit(): exiting at once cuts a piped stdout at 64 KiB
  process.stdout.write(JSON.stringify(out) + "\n");
  process.exitCode = allReadable ? 0 : 2;
}

main().catch((e) => {
  process.stderr.write(`decode_mcap: ${e?.stack ?? e}\n`);
  process.exitCode = 2;
});
