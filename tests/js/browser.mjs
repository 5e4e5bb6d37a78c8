#!/usr/bin/env node
// Open a page in headless Chromium (the Debian package) and read it as a person sees it,
// through the DevTools protocol over `ws`: used by tests/process/test_live_page.py.
//
//   node browser.mjs CHROMIUM URL --until JS_EXPRESSION --screenshot FILE.png [--timeout-s S] [--width W --height H]
//
// Starts CHROMIUM --headless with a throw-away profile (removed at exit), navigates to URL, evaluates the
// expression every 200 ms until it is true (the page has live data), then prints one JSON
// object: {ok, waited_s, dom (document.documentElement.outerHTML), screenshot}. Exit 0 when
// the condition came true, 1 on timeout (the DOM and screenshot are still taken), 2 on errors.

import { spawn } from "node:child_process";
import { mkdtempSync, rmSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import path from "node:path";
import WebSocket from "ws";

const [chromium, url, ...rest] = process.argv.slice(2);
const opt = { until: "true", screenshot: null, timeoutS: 60, width: 1024, height: 1100 };
for (let i = 0; i < rest.length; i++) {
  if (rest[i] === "--until") opt.until = rest[++i];
  else if (rest[i] === "--screenshot") opt.screenshot = rest[++i];
  else if (rest[i] === "--timeout-s") opt.timeoutS = Number(rest[++i]);
  else if (rest[i] === "--width") opt.width = Number(rest[++i]);
  else if (rest[i] === "--height") opt.height = Number(rest[++i]);
  else { process.stderr.write(`browser.mjs: unknown argument ${rest[i]}\n`); process.exit(2); }
}

// The profile, and (TMPDIR) the shared-memory files that --disable-dev-shm-usage puts in the
// temporary directory, live in one throw-away directory, removed once Chromium has exited.
const profile = mkdtempSync(path.join(tmpdir(), "hp-chromium-"));
const browser = spawn(chromium, ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
  "--no-first-run", "--remote-debugging-port=0", `--user-data-dir=${profile}`,
  `--window-size=${opt.width},${opt.height}`, "about:blank"],
  { stdio: ["ignore", "ignore", "pipe"], env: { ...process.env, TMPDIR: profile }, detached: true });
let stderr = "";
let closing = false;
const exited = new Promise((resolve) => browser.once("exit", resolve));
const within = (ms) => new Promise((resolve) => setTimeout(resolve, ms).unref());
// Chromium and its helpers are a process group of their own (detached). SIGTERM lets Chromium
// stop its helpers and remove its files; SIGKILL if it hangs. The profile is removed once no
// process of the group is left (a helper that outlives the main process can still write there),
// with retries for a file created while the tree is removed.
const group = (signal) => { try { process.kill(-browser.pid, signal); return true; } catch { return false; } };
const cleanup = async () => {
  closing = true;
  if (browser.exitCode === null && browser.signalCode === null) {
    browser.kill("SIGTERM");
    if ((await Promise.race([exited.then(() => true), within(10000).then(() => false)])) === false) {
      browser.kill("SIGKILL");
      await Promise.race([exited, within(5000)]);
    }
  }
  for (let i = 0; i < 50 && group(0); i++) {  // helpers still alive: let them go (5 s), then make them
    if (i === 20) group("SIGKILL");
    await new Promise((resolve) => setTimeout(resolve, 100));  // (a timer that keeps node alive)
  }
  rmSync(profile, { recursive: true, force: true, maxRetries: 10, retryDelay: 100 });
};
const finish = (code) => cleanup().catch((err) => process.stderr.write(`browser.mjs: cleanup: ${err}\n`))
  .finally(() => process.exit(code));
const fail = (text) => { process.stderr.write(`browser.mjs: ${text}\n${stderr.slice(-2000)}\n`); finish(2); };
setTimeout(() => fail(`no result within ${opt.timeoutS + 60} s`), (opt.timeoutS + 60) * 1000).unref();

const devtools = await new Promise((resolve) => {
  browser.stderr.on("data", (chunk) => {
    stderr += chunk;
    const m = stderr.match(/DevTools listening on (ws:\/\/\S+)/);
    if (m) resolve(m[1]);
  });
  browser.on("exit", (code) => { if (!closing) fail(`chromium exited with ${code} before it listened`); });
});
const port = new URL(devtools).port;
const targets = await (await fetch(`http://127.0.0.1:${port}/json/list`)).json();
const page = targets.find((t) => t.type === "page");
if (!page) fail("no page target");
const ws = new WebSocket(page.webSocketDebuggerUrl);
await new Promise((resolve, reject) => { ws.on("open", resolve); ws.on("error", reject); });
let nextId = 1;
const pending = new Map();
ws.on("message", (data) => {
  const msg = JSON.parse(data.toString());
  if (msg.id && pending.has(msg.id)) { pending.get(msg.id)(msg); pending.delete(msg.id); }
});
const send = (method, params = {}) => new Promise((resolve) => {
  const id = nextId++;
  pending.set(id, resolve);
  ws.send(JSON.stringify({ id, method, params }));
});
const evaluate = async (expression) => (await send("Runtime.evaluate", { expression, returnByValue: true })).result?.result?.value;

await send("Page.enable");
await send("Page.navigate", { url });
const t0 = performance.now();
let ok = false;
while ((performance.now() - t0) / 1000 < opt.timeoutS) {
  if (await evaluate(`Boolean(${opt.until})`)) { ok = true; break; }
  await new Promise((r) => setTimeout(r, 200));
}
const dom = await evaluate("document.documentElement.outerHTML");
if (opt.screenshot) {
  const shot = await send("Page.captureScreenshot", { format: "png", captureBeyondViewport: true });
  writeFileSync(opt.screenshot, Buffer.from(shot.result.data, "base64"));
}
process.stdout.write(JSON.stringify({ ok, waited_s: (performance.now() - t0) / 1000, dom, screenshot: opt.screenshot }) + "\n",
  () => finish(ok ? 0 : 1));
