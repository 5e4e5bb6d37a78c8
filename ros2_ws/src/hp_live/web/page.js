// The strut-health page: its data come from the page node's Foxglove WebSocket server
// (channel /page/state, JSON snapshots). The protocol subset spoken here: the server's
// "advertise" (JSON text), our "subscribe" (JSON text), and binary message-data frames
// (opcode 1, uint32 subscription id, uint64 timestamp, then the payload), little-endian.
"use strict";

const CORNERS = ["FL", "FR", "RL", "RR"];
const COLOURS = ["#1c7ed6", "#e8590c", "#2f9e44", "#ae3ec9"];
const HISTORY_S = 10;
const history = []; // [t, accel, d_fl, d_fr, d_rl, d_rr]
const $ = (id) => document.getElementById(id);

function fmt(v, digits) {
  return typeof v === "number" && isFinite(v) ? v.toFixed(digits) : "\u2013";
}

function setConnection(on, text) {
  const b = $("connection");
  b.className = "badge " + (on ? "on" : "off");
  b.textContent = text;
}

// The monitor's message, whatever its type: per-corner fields are arrays of four; a field X
// with X_std / X_sigma (or X_low and X_high) is an estimate with its uncertainty; the string
// array named verdict is the verdict (a message without one: its first string array).
function monitorCorners(monitor) {
  const out = CORNERS.map(() => ({ verdict: null, rows: [], raw: {} }));
  if (!monitor) return out;
  const keys = Object.keys(monitor);
  const verdictKey = keys.includes("verdict") ? "verdict"
    : keys.find((k) => k !== "corner" && Array.isArray(monitor[k]) && monitor[k].length === 4 && typeof monitor[k][0] === "string");
  for (const k of keys) {
    const v = monitor[k];
    if (!Array.isArray(v) || v.length !== 4 || k === "corner" || k === "level") continue;
    if (/_(std|sigma|low|high)(_|$)/.test(k)) continue;
    if (typeof v[0] === "string") { if (k === verdictKey) v.forEach((x, i) => { out[i].verdict = x; }); continue; }
    if (typeof v[0] !== "number") continue;
    const base = k.replace(/(_[a-z0-9]+)$/, "");
    const unit = k.slice(base.length + 1);
    const std = keys.find((x) => x === `${base}_std_${unit}` || x === `${k}_std` || x === `${base}_sigma_${unit}`);
    const lo = keys.find((x) => x === `${base}_low_${unit}`);
    const hi = keys.find((x) => x === `${base}_high_${unit}`);
    v.forEach((x, i) => {
      out[i].raw[k] = x;
      let unc = "";
      if (std) unc = ` \u00b1 ${Number(monitor[std][i]).toPrecision(3)}`;
      else if (lo && hi) unc = ` [${Number(monitor[lo][i]).toPrecision(3)}, ${Number(monitor[hi][i]).toPrecision(3)}]`;
      out[i].rows.push([k, `${Number(x).toPrecision(4)}${unc}`]);
    });
  }
  return out;
}

// hp_msgs/StrutHealth, the twin's own monitor: each number said in words and in the units a
// maintainer reads (MPa and bar, kJ, mm, kN), with its nominal value and its uncertainty.
const isStrutHealth = (m) => m && Array.isArray(m.charge_state) && Array.isArray(m.charge_pv_j);
const kpa = (pa) => (Math.abs(pa) >= 1e5 ? `${fmt(pa / 1e6, 2)} MPa` : `${fmt(pa / 1e3, 1)} kPa`);
const pct = (v, nominal) => { const p = (100 * (v / nominal - 1)); return `${p >= 0 ? "+" : ""}${fmt(p, 1)} %`; };
const STATE_WORDS = { ok: "OK", warn: "low", error: "low", "cannot tell": "cannot tell", "not assessed": "not assessed",
  stale: "stale", none: "no estimate yet" };

function strutHealthRows(m, i) {
  const rows = [];
  const state = (s) => `<span class="state ${stateClass(s)}">${STATE_WORDS[s] ?? s}</span>`;
  const nom = m.charge_pv_nominal_j[i];
  // the verdict's charge: referred to 20 C (the nominal charge's temperature) where the message has it
  const at20 = Array.isArray(m.charge_pv_20c_j);
  const pv = at20 ? m.charge_pv_20c_j[i] : m.charge_pv_j[i];
  const pvStd = at20 ? m.charge_pv_20c_std_j[i] : m.charge_pv_std_j[i];
  const ref = typeof m.reference_temperature_k === "number" && isFinite(m.reference_temperature_k) ? m.reference_temperature_k - 273.15 : 20;
  const label = at20 ? `gas charge at ${fmt(ref, 0)} C` : "gas charge p<sub>a</sub>V<sub>a</sub>";
  rows.push([label, `${fmt(pv / 1000, 2)} &plusmn; ${fmt(1.96 * pvStd / 1000, 2)} kJ `
    + `(nominal ${fmt(nom / 1000, 2)} kJ, ${isFinite(pv) ? pct(pv, nom) : "\u2013"}) ${state(m.charge_state[i])}`]);
  if (at20) {
    const corrected = m.temperature_corrected && m.temperature_corrected[i];
    rows.push(["gas temperature", corrected ? `${fmt(m.gas_temperature_k[i] - 273.15, 1)} C; as measured ${fmt(m.charge_pv_j[i] / 1000, 2)} kJ`
      : `not measured: not temperature-corrected (assumed ${fmt(ref, 0)} C)`]);
  }
  if (Array.isArray(m.static_stroke_m) && isFinite(m.static_stroke_m[i])) {
    rows.push(["sag from the calibration height", `${fmt(m.static_stroke_m[i] * 1000, 1)} &plusmn; ${fmt(1.96 * m.static_stroke_std_m[i] * 1000, 1)} mm`]);
  }
  if (Array.isArray(m.seal_friction_n) && isFinite(m.seal_friction_n[i])) {
    rows.push(["seal friction", `${fmt(m.seal_friction_n[i] / 1000, 2)} &plusmn; ${fmt(1.96 * m.seal_friction_std_n[i] / 1000, 2)} kN`]);
  }
  const pb = m.static_pressure_pa[i];
  rows.push(["static gas pressure", `${fmt(pb / 1e6, 2)} MPa (${fmt(pb / 1e5, 1)} bar) &plusmn; ${fmt(1.96 * m.static_pressure_std_pa[i] / 1e6, 3)}`]);
  rows.push(["corner load", `${fmt(m.corner_load_n[i] / 1000, 1)} kN`]);
  const d = m.orifice_diameter_m[i], dn = (m.orifice_diameter_nominal_m || [])[i];
  rows.push(["damper orifice", (isFinite(d) ? `${fmt(d * 1000, 2)} &plusmn; ${fmt(1.96 * m.orifice_diameter_std_m[i] * 1000, 2)} mm `
    + `(nominal ${fmt(dn * 1000, 2)} mm, ${pct(d, dn)}) ` : "") + state(m.orifice_state[i])]);
  if (m.samples && m.samples[i] > 0) {
    rows.push(["pressure fit", `residual ${kpa(m.pressure_fit_rms_pa[i])}, sensor noise ${kpa(m.pressure_noise_pa[i])} `
      + `(good below ${kpa(m.pressure_fit_limit_pa[i])}), ${m.samples[i]} samples`]);
  }
  const age = (m.corner_data_age_s || [])[i];
  rows.push(["newest sample", isFinite(age) ? `${fmt(age, 1)} s ago` : "none yet"]);
  if (m.corner_reason && m.corner_reason[i]) rows.push(["why", m.corner_reason[i]]);
  return rows;
}

function stateClass(state) {
  return { ok: "ok", warn: "warn", error: "bad", stale: "stale", none: "stale", "cannot tell": "unknown",
    "not assessed": "unknown" }[state] ?? "";
}

// The verdict's colour: by the diagnostic level where the message has one (0 OK, 1 WARN,
// 2 ERROR, 3 STALE), else by its words.
function verdictClass(text, level) {
  if (typeof level === "number") {
    if (level === 0) return "ok";
    if (level === 3) return "stale";
    if (text && /^cannot tell/i.test(text)) return "unknown";
    return level === 2 ? "bad" : "warn";
  }
  if (!text) return "";
  const t = text.toLowerCase();
  if (/(ok|healthy|good|normal)/.test(t)) return "ok";
  if (/(low|leak|fail|bad|critical|nitrogen)/.test(t)) return "bad";
  return "warn";
}

function renderCorners(snap) {
  const monitor = snap.monitor;
  const mon = monitorCorners(monitor);
  const ours = isStrutHealth(monitor);
  CORNERS.forEach((name, i) => {
    const el = $(`corner-${name}`);
    const c = snap.corners[i];
    const verdict = monitor ? (mon[i].verdict ?? "monitor: no verdict") : "no monitor";
    let rows = "";
    if (c) {
      for (const [key, value] of Object.entries(c)) if (key !== "corner") el.dataset[key.replace(/_([a-z])/g, (_, x) => x.toUpperCase())] = value;
      rows += `<tr><td>deflection</td><td class="num">${fmt(c.deflection_m * 1000, 2)} mm</td></tr>`;
      rows += `<tr><td>gas pressure</td><td class="num">${fmt(c.gas_pressure_pa / 1e6, 3)} MPa</td></tr>`;
      rows += `<tr><td>strut force</td><td class="num">${fmt(c.strut_force_n / 1000, 1)} kN</td></tr>`;
      rows += `<tr><td>wheel dynamic load</td><td class="num">${fmt(c.wheel_dynamic_load_n / 1000, 1)} kN</td></tr>`;
      if (c.bump_stop_contact) rows += `<tr><td colspan="2"><b>bump stop contact</b></td></tr>`;
    }
    if (ours) {
      rows += `<tr><th colspan="2">strut monitor</th></tr>`;
      for (const [k, v] of strutHealthRows(monitor, i)) rows += `<tr class="estimate"><td>${k}</td><td class="num">${v}</td></tr>`;
    } else {
      for (const [k, v] of mon[i].rows) rows += `<tr class="estimate"><td>${k}</td><td class="num">${v}</td></tr>`;
    }
    for (const [k, x] of Object.entries(mon[i].raw)) el.dataset[("monitor_" + k).replace(/_([a-z])/g, (_, y) => y.toUpperCase())] = String(x);
    const level = monitor && Array.isArray(monitor.level) ? Number(monitor.level[i]) : undefined;
    el.innerHTML = `<h3>${name}<span class="verdict ${verdictClass(monitor ? mon[i].verdict : "", level)}"></span></h3><table>${rows}</table>`;
    el.querySelector(".verdict").textContent = verdict;
    el.dataset.verdict = verdict;
    if (level !== undefined) el.dataset.level = String(level);
  });
}

function drawPlot(canvas, series) {
  const ctx = canvas.getContext("2d");
  ctx.clearRect(0, 0, canvas.width, canvas.height);
  if (history.length < 2) return;
  const t1 = history[history.length - 1][0];
  const t0 = t1 - HISTORY_S;
  let lo = Infinity;
  let hi = -Infinity;
  for (const row of history) for (const [col, scale] of series) { lo = Math.min(lo, row[col] * scale); hi = Math.max(hi, row[col] * scale); }
  if (hi - lo < 1e-9) { hi += 1; lo -= 1; }
  const x = (t) => ((t - t0) / HISTORY_S) * canvas.width;
  const y = (v) => canvas.height - 4 - ((v - lo) / (hi - lo)) * (canvas.height - 8);
  ctx.fillStyle = "#5c6370";
  ctx.font = "11px sans-serif";
  ctx.fillText(hi.toPrecision(3), 2, 11);
  ctx.fillText(lo.toPrecision(3), 2, canvas.height - 2);
  series.forEach(([col, scale, colour]) => {
    ctx.strokeStyle = colour;
    ctx.beginPath();
    history.forEach((row, k) => { const px = x(row[0]); const py = y(row[col] * scale); if (k === 0) ctx.moveTo(px, py); else ctx.lineTo(px, py); });
    ctx.stroke();
  });
}

function render(snap) {
  document.body.dataset.snapshots = String(Number(document.body.dataset.snapshots || 0) + 1);
  const mstate = !snap.monitor ? "no monitor" : (snap.monitor.fresh === false ? `stale: ${snap.monitor.reason || "no fresh estimate"}` : "live");
  $("monitor-status").textContent = mstate;
  $("monitor-topic").textContent = snap.monitor_topic;
  // the payload is the monitor's estimate: the ride state carries only the dynamic part of the strut forces
  const m = snap.monitor;
  const payload = m && typeof m.payload_kg === "number" ? m.payload_kg / 1000 : null;
  const payloadStd = m && typeof m.payload_std_kg === "number" ? ` \u00b1 ${fmt(m.payload_std_kg / 1000, 1)}` : "";
  $("payload").textContent = payload !== null ? `${fmt(payload, 1)}${payloadStd} t` : (m ? "not estimated" : "no monitor");
  const skew = $("load-skew");
  if (skew) {
    skew.textContent = m && typeof m.diagonal_load_skew === "number" && isFinite(m.diagonal_load_skew)
      ? `${m.diagonal_load_skew >= 0 ? "+" : ""}${fmt(100 * m.diagonal_load_skew, 1)} % \u00b1 ${fmt(196 * m.diagonal_load_skew_std, 1)}`
        + (isFinite(m.diagonal_load_skew_predicted) ? ` (the charges give ${fmt(100 * m.diagonal_load_skew_predicted, 1)} %)` : "")
      : (m ? "not estimated" : "no monitor");
  }
  // the road: the monitor's estimate from the truck's response when it has one, else the road profile's
  const road = m && typeof m.road_class === "string" && m.road_class ? m : snap.road;
  $("road-class").textContent = road ? `class ${road.road_class} (G_q(n0) ${road.roughness_m3.toExponential(2)} m\u00b3)` : "estimating\u2026";
  if (snap.ride) {
    $("accel-rms").textContent = `${fmt(snap.ride.rms_body_accel_cg_m_s2, 3)} m/s\u00b2`;
    const stamp = $("stamp");
    stamp.textContent = `t = ${fmt(snap.ride.time_s, 3)} s, sample ${snap.ride.sample_index}`;
    stamp.dataset.stampNs = String(snap.ride.stamp_ns);
  }
  renderCorners(snap);
  if (snap.metrics) $("metrics-text").textContent = `objective ${fmt(snap.metrics.objective, 4)}, body acceleration RMS ${fmt(snap.metrics.rms_body_accel_cg_m_s2, 4)} m/s\u00b2, feasible ${snap.metrics.feasible}`;
  for (const row of snap.series || []) {
    if (history.length && row[0] < history[history.length - 1][0]) history.length = 0; // a new stream: its own time
    history.push(row);
  }
  const tEnd = history.length ? history[history.length - 1][0] : 0;
  while (history.length && history[0][0] < tEnd - HISTORY_S) history.shift();
  drawPlot($("plot-accel"), [[1, 1, "#1d2330"]]);
  drawPlot($("plot-deflection"), CORNERS.map((_, i) => [2 + i, 1000, COLOURS[i]]));
}

function connect(port) {
  const ws = new WebSocket(`ws://${location.hostname}:${port}`, ["foxglove.sdk.v1"]);
  ws.binaryType = "arraybuffer";
  let subscribed = false;
  ws.onopen = () => setConnection(true, "live");
  ws.onclose = () => { setConnection(false, "disconnected: retrying"); setTimeout(() => connect(port), 2000); };
  ws.onmessage = (event) => {
    if (typeof event.data === "string") {
      const msg = JSON.parse(event.data);
      if (msg.op === "advertise" && !subscribed) {
        const ch = msg.channels.find((c) => c.topic === "/page/state");
        if (ch) { ws.send(JSON.stringify({ op: "subscribe", subscriptions: [{ id: 1, channelId: ch.id }] })); subscribed = true; }
      }
      return;
    }
    const view = new DataView(event.data);
    if (view.getUint8(0) !== 1 || view.getUint32(1, true) !== 1) return;
    render(JSON.parse(new TextDecoder().decode(new Uint8Array(event.data, 13))));
  };
}

fetch("config.json").then((r) => r.json()).then((cfg) => connect(cfg.ws_port))
  .catch((e) => setConnection(false, `no data: ${e}`));
