#!/usr/bin/env node
// An independent client of the Foxglove WebSocket protocol (the way Foxglove and Lichtblick
// connect to foxglove_bridge): @foxglove/ws-protocol's FoxgloveClient over the `ws` package,
// every message decoded with @foxglove/rosmsg + @foxglove/rosmsg2-serialization as Foxglove's
// parseChannel does for encoding "cdr" + schema encoding "ros2msg". Used by
// tests/foxglove_support.py (watch_bridge) and tests/benchmarks/bench_bridge.py.
//
//   node ws_client.mjs URL [--topics REGEX] [--require TOPIC ...] [--min-messages N]
//                          [--require-gone TOPIC ...] [--timeout-s S] [--dump TOPIC ...] [--max-dump N]
//                          [--no-decode] [--count-s S] [--pause-s S]
//
// Connects, subscribes to every advertised channel whose topic matches --topics (default all),
// and stops when every --require topic was advertised and every subscribed channel has at
// least --min-messages messages (default 1) and every --require-gone topic was unadvertised, or after --timeout-s (default 30). With
// --count-s it then counts messages and bytes for S more seconds (throughput). With
// --pause-s it stops reading the socket for S seconds right after subscribing (a slow client),
// then reads again until done.
// Output: one JSON object on stdout: {server: {name, capabilities}, channels: [...],
// unadvertised: [topic], resubscribed: [topic], topics: {topic: {count, bytes, decoded_ok, first_error, dump: [...]}}, time: {count, first_ns, last_ns},
// window: {seconds, messages, bytes} (with --count-s), timed_out, elapsed_s}.
// Exit 0 on a finished run (timed_out tells whether the goal was met), 2 on a connection error.

import wsProtocol from "@foxglove/ws-protocol"; // CommonJS: named exports through the default one
import { parse as parseMessageDefinition } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

function parseArgs(argv) {
  const opts = { url: argv[0], topics: null, require: [], requireGone: [], minMessages: 1, timeoutS: 30, dump: [], maxDump: 100000,
                 decode: true, countS: 0, pauseS: 0 };
  for (let i = 1; i < argv.length; i++) {
    const a = argv[i];
    const list = () => { const out = []; while (i + 1 < argv.length && !argv[i + 1].startsWith("--")) out.push(argv[++i]); return out; };
    if (a === "--topics") opts.topics = new RegExp(argv[++i]);
    else if (a === "--require") opts.require.push(...list());
    else if (a === "--require-gone") opts.requireGone.push(...list());
    else if (a === "--min-messages") opts.minMessages = Number(argv[++i]);
    else if (a === "--timeout-s") opts.timeoutS = Number(argv[++i]);
    else if (a === "--dump") opts.dump.push(...list());
    else if (a === "--max-dump") opts.maxDump = Number(argv[++i]);
    else if (a === "--no-decode") opts.decode = false;
    else if (a === "--count-s") opts.countS = Number(argv[++i]);
    else if (a === "--pause-s") opts.pauseS = Number(argv[++i]);
    else { process.stderr.write(`ws_client.mjs: unknown argument ${a}\n`); process.exit(2); }
  }
  return opts;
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

const opts = parseArgs(process.argv.slice(2));
const t0 = performance.now();
// The SDK's server (as foxglove_bridge >= 3) speaks the protocol under the name "foxglove.sdk.v1",
// the same protocol as ws-protocol's "foxglove.websocket.v1" (which it refuses); offer both, as
// Foxglove and Lichtblick (since its PR #819) do.
const ws = new WebSocket(opts.url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const report = { server: null, channels: [], unadvertised: [], resubscribed: [], topics: {}, time: { count: 0, first_ns: null, last_ns: null }, window: null,
                 timed_out: false };
const bySub = new Map(); // subscription id -> {topic, reader, error}
let windowStart = null;
let windowMessages = 0;
let windowBytes = 0;
let finished = false;

function finish(timedOut) {
  if (finished) return;
  finished = true;
  report.timed_out = timedOut;
  report.elapsed_s = (performance.now() - t0) / 1000;
  process.stdout.write(JSON.stringify(report) + "\n", () => process.exit(0));
  client.close();
}

function goalMet() {
  const advertised = new Set(report.channels.map((c) => c.topic));
  if (!opts.require.every((t) => advertised.has(t))) return false;
  if (!opts.requireGone.every((t) => report.unadvertised.includes(t))) return false;
  const subscribed = [...bySub.values()];
  return Object.keys(report.topics).length > 0 && subscribed.every((s) => report.topics[s.topic].count >= opts.minMessages);
}

function check() {
  if (finished || windowStart !== null) return;
  if (goalMet()) {
    if (opts.countS > 0) {
      windowStart = performance.now();
      setTimeout(() => {
        report.window = { seconds: (performance.now() - windowStart) / 1000, messages: windowMessages, bytes: windowBytes };
        finish(false);
      }, opts.countS * 1000);
    } else finish(false);
  }
}

const timer = setTimeout(() => finish(true), opts.timeoutS * 1000);
timer.unref?.();

client.on("error", (e) => {
  if (report.server === null) {
    process.stderr.write(`ws_client.mjs: cannot connect to ${opts.url}: ${e?.message ?? e}\n`);
    process.exit(2);
  }
});
client.on("serverInfo", (info) => { report.server = { name: info.name, capabilities: info.capabilities }; });
client.on("time", (t) => {
  report.time.count++;
  report.time.last_ns = toJsonValue(t.timestamp);
  if (report.time.first_ns === null) report.time.first_ns = report.time.last_ns;
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    report.channels.push({ id: ch.id, topic: ch.topic, encoding: ch.encoding, schemaName: ch.schemaName,
                           schemaEncoding: ch.schemaEncoding, schema_bytes: ch.schema.length });
    if (opts.topics !== null && !opts.topics.test(ch.topic)) continue;
    let reader = null;
    let error = null;
    try {
      if (ch.encoding !== "cdr" || ch.schemaEncoding !== "ros2msg") throw new Error(`unexpected encodings ${ch.encoding}/${ch.schemaEncoding}`);
      reader = new MessageReader(parseMessageDefinition(ch.schema, { ros2: true }));
    } catch (e) { error = e instanceof Error ? e.message : String(e); }
    report.topics[ch.topic] = { count: 0, bytes: 0, decoded_ok: 0, first_error: error, dump: [] };
    const sub = client.subscribe(ch.id);
    bySub.set(sub, { topic: ch.topic, reader });
  }
  if (opts.pauseS > 0 && ws._socket) {
    const pauseS = opts.pauseS;
    opts.pauseS = 0;
    ws._socket.pause(); // read nothing: the kernel buffers fill, then the server's queue for us
    setTimeout(() => ws._socket.resume(), pauseS * 1000);
  }
});
// foxglove-sdk (0.30) can refuse a subscription sent at once on an advertisement ("Unknown
// channel ID: N": the channel is advertised before the server registers it for its clients);
// a client then subscribes to that channel again, a little later.
client.on("status", (status) => {
  const m = /Unknown channel ID: (\d+)/.exec(status.message ?? "");
  if (!m) return;
  const id = Number(m[1]);
  const ch = report.channels.find((c) => c.id === id);
  if (!ch || report.unadvertised.includes(ch.topic)) return;
  for (const [sub, s] of bySub) {
    if (s.topic !== ch.topic) continue;
    report.resubscribed.push(ch.topic);
    setTimeout(() => { bySub.delete(sub); bySub.set(client.subscribe(id), s); }, 100);
  }
});
client.on("unadvertise", (ids) => {
  for (const id of ids) {
    const ch = report.channels.find((c) => c.id === id);
    if (ch) report.unadvertised.push(ch.topic);
    for (const [sub, s] of bySub) if (s.topic === ch?.topic) bySub.delete(sub);
  }
  check();
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const s = bySub.get(subscriptionId);
  if (!s) return;
  const t = report.topics[s.topic];
  t.count++;
  t.bytes += data.byteLength;
  if (windowStart !== null) { windowMessages++; windowBytes += data.byteLength; }
  if (opts.decode && s.reader !== null) {
    try {
      const msg = s.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
      t.decoded_ok++;
      if (opts.dump.includes(s.topic) && t.dump.length < opts.maxDump) {
        t.dump.push({ receive_ns: toJsonValue(timestamp), message: toJsonValue(msg) });
      }
    } catch (e) {
      if (t.first_error === null) t.first_error = e instanceof Error ? e.message : String(e);
    }
  }
  check();
});
