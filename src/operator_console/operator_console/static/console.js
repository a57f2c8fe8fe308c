// The operator console's page: state and thinned frames from /ws, every action through the JSON API.
"use strict";

const $ = (id) => document.getElementById(id);
const WINDOW_S = 10;                 // seconds of samples on each plot
const COLORS = ["#d32f2f", "#388e3c", "#1976d2", "#f57c00", "#7b1fa2", "#00796b"];
const consoleStats = { updates: 0, plotUpdates: 0, lastUpdate: null };
window.consoleStats = consoleStats;

function fmt(value, digits = 3) {
  return value === null || value === undefined ? "-" : Number(value).toFixed(digits);
}
function yesNo(value) { return value === null || value === undefined ? "-" : (value ? "yes" : "no"); }
function clock(seconds) {
  const s = Math.max(0, Math.round(seconds || 0));
  return `${String(Math.floor(s / 60)).padStart(2, "0")}:${String(s % 60).padStart(2, "0")}`;
}
function cell(row, text, tag = "td") {
  const el = document.createElement(tag);
  el.textContent = text;
  row.appendChild(el);
  return el;
}
function fillTable(table, header, rows) {
  table.replaceChildren();
  const head = table.insertRow();
  header.forEach((h) => cell(head, h, "th"));
  rows.forEach((r) => { const row = table.insertRow(); r.forEach((v) => cell(row, v)); });
}

async function api(method, path, body) {
  const options = { method, headers: {} };
  if (method !== "GET") {
    options.headers["Content-Type"] = "application/json";
    options.body = JSON.stringify(body || {});
  }
  const response = await fetch(path, options);
  let data = null;
  try { data = await response.json(); } catch (e) { data = { error: "bad_answer", detail: response.statusText }; }
  return { ok: response.ok, status: response.status, data };
}
function say(id, text, ok) {
  const el = $(id);
  el.textContent = text;
  el.className = "message " + (ok ? "ok" : "error");
}
function errorText(answer) {
  const d = answer.data || {};
  return `refused (${answer.status} ${d.error || ""}): ${d.detail || ""}` + (d.limit ? ` [limit: ${d.limit}]` : "");
}

// ---- the rigs: the console shows one; every action names it, so none reaches a rig this page does not show ----
let shownRig = null;                 // {name, namespace} of the rig this page shows, from the pushes
const rigLabel = (name) => (name === "" ? "(root)" : name);
function showRigs(rigs) {
  const select = $("rig");
  const key = JSON.stringify(rigs.map((r) => [r.name, r.seen, r.shown]));
  if (select.dataset.key === key) return;
  select.dataset.key = key;
  select.replaceChildren();
  for (const r of rigs) {
    const option = document.createElement("option");
    option.value = r.name;
    option.textContent = rigLabel(r.name) + (r.seen ? "" : " (not seen)");
    option.selected = r.shown;
    select.appendChild(option);
  }
}
$("rig").addEventListener("change", async () => {
  const answer = await api("POST", "/api/rigs/shown", { rig: $("rig").value });
  say("manual-message", answer.ok ? `showing rig ${rigLabel(answer.data.shown)}` : errorText(answer), answer.ok);
  if (!answer.ok && shownRig) { $("rig").value = shownRig.name; }
});
const forRig = (body) => (shownRig ? { ...body, rig: shownRig.name } : body);

// ---- STOP: the button and the Escape key, both straight to /api/stop, for the rig shown -----------------
async function stop() {
  const answer = await api("POST", "/api/stop", forRig({}));
  say("manual-message", answer.ok ? `STOP: ${answer.data.message || "stopped"} (rig ${rigLabel(answer.data.rig)})`
    : errorText(answer), answer.ok);
}
// The moment of the click or key press (epoch ms), for the STOP latency benchmark.
const stamp = (e) => { consoleStats.lastStop = performance.timeOrigin + e.timeStamp; };
$("stop").addEventListener("click", (e) => { stamp(e); stop(); });
document.addEventListener("keydown", (e) => { if (e.key === "Escape") { stamp(e); e.preventDefault(); stop(); } });

// ---- manual controls ------------------------------------------------------------------------------
function number(id) { return Number($(id).value); }
async function manual(path, body) {
  const answer = await api("POST", path, forRig(body));
  say("manual-message", answer.ok ? `sent: ${answer.data.what} (rig ${rigLabel(answer.data.rig)})` : errorText(answer),
    answer.ok);
}
$("home").addEventListener("click", () => manual("/api/table/home", {}));
$("move-form").addEventListener("submit", (e) => {
  e.preventDefault();
  manual("/api/table/move", { ia: number("move-ia"), oa: number("move-oa"), speed: number("move-speed") });
});
$("rotate-form").addEventListener("submit", (e) => {
  e.preventDefault();
  manual("/api/table/rotate", { rate_ia: number("rotate-ia"), rate_oa: number("rotate-oa"), time: number("rotate-time") });
});
$("take-control").addEventListener("click", async () => {
  const answer = await api("POST", "/api/control");
  if (!answer.ok) say("manual-message", errorText(answer), false);
});
$("release-control").addEventListener("click", () => api("DELETE", "/api/control"));

// ---- procedures, runs, history ------------------------------------------------------------------
async function loadProcedures() {
  const answer = await api("GET", "/api/procedures");
  if (!answer.ok) return;
  const select = $("procedure");
  select.replaceChildren();
  for (const p of answer.data.procedures) {
    const option = document.createElement("option");
    option.value = p.id;
    option.textContent = `${p.name} (${p.source})`;
    select.appendChild(option);
  }
}
$("validate").addEventListener("click", async () => {
  const answer = await api("POST", "/api/procedures/validate", forRig({ procedure: $("procedure").value }));
  if (!answer.ok) { say("validation", errorText(answer), false); return; }
  const v = answer.data;
  say("validation", v.valid ? `valid: ${v.name}, ${v.steps} steps, planned ${clock(v.planned_s)} (${v.planned_s} s)`
    : `invalid:\n${v.errors.join("\n")}`, v.valid);
});
$("start-run").addEventListener("click", async () => {
  const answer = await api("POST", "/api/runs", forRig({ procedure: $("procedure").value }));
  say("validation", answer.ok ? `started: ${answer.data.steps} steps, planned ${clock(answer.data.planned_s)}`
    : errorText(answer), answer.ok);
});
$("cancel-run").addEventListener("click", async () => {
  const answer = await api("DELETE", "/api/runs/current", forRig({}));
  say("validation", answer.ok ? "table stopped, run canceling" : errorText(answer), answer.ok);
});
async function loadHistory() {
  const answer = await api("GET", "/api/runs");
  if (!answer.ok) return;
  const table = $("history");
  table.replaceChildren();
  const head = table.insertRow();
  ["run", "procedure", "status", "report"].forEach((h) => cell(head, h, "th"));
  for (const r of answer.data.runs) {
    const row = table.insertRow();
    cell(row, r.name); cell(row, r.procedure || "-"); cell(row, r.status);
    const td = cell(row, "");
    if (r.report) {
      const a = document.createElement("a");
      a.href = r.report; a.textContent = "report"; a.target = "_blank";
      td.appendChild(a);
    } else td.textContent = "-";
  }
}

// ---- plots (uPlot): one per sensor, the last WINDOW_S seconds --------------------------------------
const plots = {};   // group -> {plot, names, data}
function plotGroups(fields) {
  const groups = {};
  for (const name of fields.shown) (groups[name.split(".")[0]] ||= []).push(name);
  if (fields.temperatures.length) groups["temperatures"] = fields.temperatures.slice();
  return groups;
}
function makePlots(fields) {
  const container = $("plots");
  container.replaceChildren();
  for (const [group, names] of Object.entries(plotGroups(fields))) {
    const div = document.createElement("div");
    div.className = "plot";
    div.dataset.group = group;
    const title = document.createElement("h4");
    title.textContent = group;
    div.appendChild(title);
    container.appendChild(div);
    // A sensor's plot labels its axes; the temperatures' plot names each sensor.
    const label = (n) => (group === "temperatures" ? n : n.split(".").slice(1).join(".") || n);
    const series = [{}].concat(names.map((n, i) => ({ label: label(n),
      stroke: COLORS[i % COLORS.length], width: 1 })));
    const plot = new uPlot({ width: 270, height: 150, series, legend: { show: true },
      scales: { x: { time: false } }, axes: [{ size: 30 }, { size: 55 }] },
      [[], ...names.map(() => [])], div);
    plots[group] = { plot, names, data: [[], ...names.map(() => [])] };
  }
}
function addSamples(samples) {
  const t = samples.t || [];
  if (!t.length) return;
  for (const entry of Object.values(plots)) {
    const data = entry.data;
    data[0].push(...t);
    entry.names.forEach((n, i) => data[i + 1].push(...(samples[n] || t.map(() => null))));
    const cut = t[t.length - 1] - WINDOW_S;
    let drop = 0;
    while (drop < data[0].length && data[0][drop] < cut) drop++;
    if (drop) data.forEach((column) => column.splice(0, drop));
    entry.plot.setData(data);
    consoleStats.plotUpdates++;
  }
}

// ---- the live state -------------------------------------------------------------------------------
let fieldsKey = null;
let lastRunStatus = null;
function showTable(table) {
  // No table state of the rig shown yet (just switched to): "-", never the values of the rig shown before.
  const t = table || { inner: {}, outer: {} };
  $("ia-pos").textContent = fmt(t.inner.position, 4); $("ia-rate").textContent = fmt(t.inner.rate, 3);
  $("oa-pos").textContent = fmt(t.outer.position, 4); $("oa-rate").textContent = fmt(t.outer.rate, 3);
  $("ia-moving").textContent = yesNo(t.inner.moving); $("oa-moving").textContent = yesNo(t.outer.moving);
  $("connected").textContent = yesNo(t.connected); $("homed").textContent = yesNo(t.homed);
  $("moving").textContent = yesNo(t.moving); $("active-goal").textContent = t.active_goal || "-";
  $("wrap-left").textContent = fmt(t.wrap_left, 1); $("wrap").textContent = fmt(t.outer_wrap, 1);
  $("cable-wrap").textContent = fmt(t.cable_wrap, 0);
  $("table-error").textContent = !table ? "-" : t.error_code ? `${t.error_code} ${t.error_text}` : "none";
}
function showRun(run) {
  if (!run) {   // none on the rig shown: nothing of a run of the rig shown before stays
    $("run-line").textContent = "no run"; $("run-bar").value = 0; $("live-mean").replaceChildren();
    $("run-end").hidden = true;
    return;
  }
  const total = (run.elapsed || 0) + (run.remaining || 0);
  $("run-line").textContent = `${run.name || run.procedure}: ${run.status} - step ${run.step} of ${run.count} ` +
    `${run.command || ""} ${run.state || ""} - elapsed ${clock(run.elapsed)}, remaining ${clock(run.remaining)}`;
  $("run-bar").value = total > 0 ? run.elapsed / total : 0;
  fillTable($("live-mean"), ["live window mean", "value"], Object.entries(run.live || {}).map(([k, v]) => [k, fmt(v, 5)]));
  if (run.status !== lastRunStatus) {
    lastRunStatus = run.status;
    loadHistory();
  }
  const ended = ["succeeded", "failed", "aborted", "canceled"].includes(run.status);
  if (!ended) { $("run-end").hidden = true; return; }
  $("run-end").hidden = false;
  const result = $("run-result");
  result.replaceChildren(`run ${run.status}: ${run.message || ""} `);
  if (run.report) {
    const a = document.createElement("a");
    a.href = run.report; a.textContent = "report.html"; a.target = "_blank"; a.id = "report-link";
    result.appendChild(a);
  }
  fillTable($("residuals"), ["triad", "units", "n", "max |r| x", "y", "z", "rms x", "y", "z", "flags"],
    (run.residuals || []).map((r) => [r.triad, r.units, r.observations, ...r.max_abs.map((v) => v.toExponential(2)),
      ...r.rms.map((v) => v.toExponential(2)), r.flags.join(" ")]));
  const pm = (v, s, i) => (v ? `${Number(v[i]).toPrecision(6)} ± ${s && s[i] !== null ? Number(s[i]).toPrecision(2) : "?"}` : "-");
  fillTable($("parameters"), ["triad", "bias x", "y", "z", "scale x", "y", "z"],
    (run.parameters || []).map((p) => [p.triad, ...[0, 1, 2].map((i) => pm(p.bias, p.bias_sigma, i)),
      ...[0, 1, 2].map((i) => pm(p.scale, p.scale_sigma, i))]));
}
function show(message) {
  const s = message.data.state;
  consoleStats.updates++;
  consoleStats.lastUpdate = s;
  // Another rig: its own plots from its samples since it is shown, its name on STOP.
  const key = JSON.stringify([s.fields, s.rig]);
  if (key !== fieldsKey) { fieldsKey = key; makePlots(s.fields); lastRunStatus = null; }
  shownRig = s.rig;
  $("stop").textContent = `STOP ${rigLabel(s.rig.name)}`;
  $("stop").title = `Stop every axis of rig ${rigLabel(s.rig.name)} at once (Escape)`;
  showRigs(message.data.rigs || []);
  addSamples(message.data.samples);
  showTable(s.table);
  const link = s.link;
  $("frame-rate").textContent = fmt(link.frame_rate_hz, 0); $("frames").textContent = link.frames;
  $("lost-frames").textContent = link.lost_frames;
  $("bridge-counters").textContent = Object.entries(link.bridge).map(([k, v]) => `${k} ${v}`).join(", ") || "-";
  if (s.limits) {
    const l = s.limits;
    $("limits").textContent = `limits: IA ${l.inner_min}..${l.inner_max} deg, OA ${l.outer_min}..${l.outer_max} deg, ` +
      `speed ${l.min_speed}..${l.max_speed} deg/s, cable wrap ±${l.cable_wrap} deg`;
  }
  fillTable($("diagnostics"), ["node", "status", "level", "message"],
    s.diagnostics.map((d) => [d.node, d.name, d.level, d.message]));
  for (const row of $("diagnostics").rows) if (row.cells[2]) row.cells[2].className = "level-" + row.cells[2].textContent;
  showRun(s.run);
  const control = message.control;
  const badge = $("control-status");
  badge.textContent = control.mine ? "you hold control" : control.held ? "another client holds control" : "control free";
  badge.className = "badge " + (control.mine ? "mine" : control.held ? "bad" : "");
}

function connect() {
  const ws = new WebSocket(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
  ws.onopen = () => { $("link-status").textContent = "live"; $("link-status").className = "badge ok"; };
  ws.onmessage = (event) => show(JSON.parse(event.data));
  ws.onclose = () => {
    $("link-status").textContent = "disconnected"; $("link-status").className = "badge bad";
    setTimeout(connect, 1000);
  };
}
$("run-end").hidden = true;
loadProcedures();
loadHistory();
connect();
