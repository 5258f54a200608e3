// wmrtrack serve: the page.  Each change sends the editable tables to api/run; the
// latest request wins (older fetches are aborted, answers whose id or tab is not the
// latest are dropped) and its payload (see serve/simulate.py) is drawn on canvases.
"use strict";

const TAB = (crypto.randomUUID ? crypto.randomUUID() : String(Math.random()).slice(2));
const COLORS = ["#1f5fbf", "#d9480f", "#2b8a3e", "#7048e8", "#c2255c"];
const $ = (id) => document.getElementById(id);

const app = {
  tab: TAB,
  state: null,          // api/state
  tables: null,         // the editable tables as the page holds them
  reference: "scenario",
  seq: 0,               // id of the latest request
  run: null,            // {id, header, data: {name: Float32Array}} of the latest run drawn
  band: null,           // {id, header, data} of the latest band, or null
  drawn: {},            // canvas id -> [{label, x, y}] as last drawn
  drawnId: -1,          // request id of the run last drawn
  drawCount: 0,
  inputAt: 0,           // performance.now() of the change that led to the latest request
  latency: [],          // input -> drawn (next animation frame) [ms], per drawn run
  timings: [],          // per drawn run: {input, sent, received, drawn, frame} (performance.now()),
                        // compute (the server's run) [ms]
  pending: null,        // the timing being filled for the latest request
  error: "",
};
window.wmrtrack = app;

// ---------- payloads ----------
function decode(buf) {
  const n = new DataView(buf).getUint32(0, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, n)));
  return { header, floats: new Float32Array(buf, 4 + n) };
}

function runData(header, floats) {
  const out = {}, n = header.n;
  header.series.forEach((name, k) => { out[name] = floats.subarray(k * n, (k + 1) * n); });
  return out;
}

function bandData(header, floats) {
  const n = header.n, out = { t: floats.subarray(0, n) };
  let k = 1;
  for (const c of header.channels)
    for (const p of header.percentiles) out[`${c}_p${p}`] = floats.subarray(k * n, (++k) * n);
  return out;
}

// ---------- requests ----------
let running = null, banding = null, bandTimer = 0;
const BAND_DELAY = 200;  // [ms] of rest before the band runs (100 runs: it would slow a drag)

function body(id) {
  return JSON.stringify({ id, tab: TAB, reference: app.reference, tables: app.tables });
}

async function post(path, id, controller) {
  return fetch(path, { method: "POST", body: body(id), signal: controller.signal,
                       headers: { "Content-Type": "application/json" } });
}

function changed(ev) {
  app.inputAt = ev && ev.timeStamp ? ev.timeStamp : performance.now();
  request();
}

async function request() {
  const id = ++app.seq;
  if (running) running.abort();
  if (banding) banding.abort();
  clearTimeout(bandTimer);
  app.band = null;
  const controller = running = new AbortController();
  const timing = app.pending = { input: app.inputAt, sent: performance.now() };
  let res;
  try { res = await post("api/run", id, controller); } catch (e) { return; }  // aborted
  if (id !== app.seq) return;                                           // stale
  if (res.status === 204) return;                                       // superseded
  if (!res.ok) { await showError(res, id); return; }
  if (res.headers.get("X-Run-Id") !== String(id) || res.headers.get("X-Tab") !== TAB) return;
  let buf;
  try { buf = await res.arrayBuffer(); } catch (e) { return; }  // aborted while the body came
  const { header, floats } = decode(buf);
  if (id !== app.seq) return;
  timing.received = performance.now();
  timing.compute = 1000 * header.seconds;
  app.run = { id, header, data: runData(header, floats) };
  app.error = "";
  setStatus(header.status === "ok" ? "ok" : "failed", statusText(header));
  draw(id);
  if ($("band").checked) bandTimer = setTimeout(() => requestBand(id), BAND_DELAY);
}

async function requestBand(id) {
  const controller = banding = new AbortController();
  setStatus(statusClass(), statusText(app.run.header) + " · band: running…");
  let res;
  try { res = await post("api/band", id, controller); } catch (e) { return; }
  if (id !== app.seq || res.status === 204) return;
  if (!res.ok) { await showError(res, id); return; }
  if (res.headers.get("X-Run-Id") !== String(id) || res.headers.get("X-Tab") !== TAB) return;
  let buf;
  try { buf = await res.arrayBuffer(); } catch (e) { return; }  // aborted while the body came
  const { header, floats } = decode(buf);
  if (id !== app.seq) return;
  app.band = { id, header, data: bandData(header, floats) };
  const fails = Object.entries(header.failures).map(([k, v]) => `${v} ${k}`).join(", ");
  setStatus(statusClass(), statusText(app.run.header) +
            ` · band: ${header.ok}/${header.samples} ok${fails ? " (" + fails + ")" : ""}, ` +
            `${(1000 * header.seconds).toFixed(0)} ms`);
  draw(id);
}

async function showError(res, id) {
  let raw, text = `${res.status} ${res.statusText}`;
  try { raw = await res.text(); } catch (e) { return; }  // aborted
  try {
    const j = JSON.parse(raw);
    if (typeof j.error === "string") text = j.error;
  } catch (e) { if (raw.trim()) text = raw.trim(); }  // the gate's plain-text refusals
  if (id !== app.seq) return;
  app.error = text;
  setStatus("error", text);
}

function statusClass() { return app.run && app.run.header.status === "ok" ? "ok" : "failed"; }

function statusText(h) {
  const m = h.metrics || {}, f = (x, d = 3) => (x === null || x === undefined ? "–" : Number(x).toPrecision(d));
  const head = h.status === "ok" ? "ok" : `${h.status}: ${h.message}`;
  return `${head} · RMS |p| after t_settle ${f(m.rms_pos_after)} m · peak τ ${f(m.peak_torque)} N m · ` +
         `${(1000 * h.seconds).toFixed(1)} ms`;
}

function setStatus(kind, text) {
  const el = $("status");
  el.className = `status ${kind}`;
  el.textContent = text;
}

async function download() {
  const id = app.seq;  // the values of the latest run; a run in flight stays the latest
  const res = await post("api/toml", id, new AbortController());
  if (!res.ok) { await showError(res, id); return; }
  const url = URL.createObjectURL(await res.blob());
  const a = document.createElement("a");
  a.href = url; a.download = "scenario.toml";
  document.body.appendChild(a); a.click(); a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 1000);
}

// ---------- controls ----------
function fmt(x) { return Number.isFinite(x) ? String(+x.toPrecision(6)) : String(x); }

function parseBox(text) {
  const t = text.trim();
  return t !== "" && Number.isFinite(Number(t)) ? Number(t) : t;  // not a number: sent as typed
}

function sliderRow(table, spec) {
  const key = spec.key;
  const row = document.createElement("div");
  row.className = "row";
  const label = document.createElement("label");
  label.textContent = key; label.title = spec.help;
  const range = document.createElement("input");
  range.type = "range"; range.min = spec.min; range.max = spec.max;
  range.step = (spec.max - spec.min) / 500; range.id = `${table}.${key}`;
  range.setAttribute("aria-label", `${table} ${key}`);
  const box = document.createElement("input");
  box.type = "text"; box.id = `${table}.${key}.box`; box.setAttribute("aria-label", `${table} ${key} value`);
  const rule = document.createElement("span");
  rule.className = "rule";
  let ruleBox = null;
  if (spec.rule) {
    const l = document.createElement("label");
    ruleBox = document.createElement("input");
    ruleBox.type = "checkbox"; ruleBox.id = `${table}.${key}.rule`;
    l.append(ruleBox, "rule");
    rule.append(l);
  }
  const show = () => {
    const v = app.tables[table][key], isRule = v === "rule";
    if (ruleBox) ruleBox.checked = isRule;
    range.disabled = isRule;
    box.value = isRule ? "rule" : fmt(v);
    if (!isRule && typeof v === "number") range.value = v;
    box.setAttribute("aria-invalid", "false");
  };
  range.addEventListener("input", (ev) => {
    app.tables[table][key] = Number(range.value);
    box.value = fmt(Number(range.value));
    changed(ev);
  });
  box.addEventListener("change", (ev) => {
    const v = parseBox(box.value);
    app.tables[table][key] = v;
    if (typeof v === "number") range.value = v;
    changed(ev);
  });
  if (ruleBox) ruleBox.addEventListener("change", (ev) => {
    app.tables[table][key] = ruleBox.checked ? "rule" : Number(range.value);
    show();
    changed(ev);
  });
  show();
  row.append(label, range, box, rule);
  return row;
}

function buildTable(table, specs) {
  const fs = $(table);
  fs.querySelectorAll(".row").forEach((r) => r.remove());
  for (const spec of specs) fs.append(sliderRow(table, spec));
}

function lawSliders(table) {
  const kind = app.tables[table].type;
  buildTable(table, app.state.laws[table][kind].sliders);
}

function setLaw(table, kind) {
  app.tables[table] = structuredClone(app.state.laws[table][kind].values);
  lawSliders(table);
}

function velocityChoices() {
  const steer = app.tables.steering.type, sel = $("velocity-type");
  const kinds = app.state.pairs.filter((p) => p[0] === steer).map((p) => p[1]);
  sel.replaceChildren(...kinds.map((k) => new Option(k, k)));
  if (!kinds.includes(app.tables.velocity.type)) setLaw("velocity", kinds[0]);
  sel.value = app.tables.velocity.type;
}

function build(state) {
  app.state = state;
  app.tables = structuredClone(state.tables);
  const ref = $("reference");
  ref.replaceChildren(...Object.entries(state.references).map(([k, label]) => new Option(label, k)));
  ref.addEventListener("change", (ev) => { app.reference = ref.value; changed(ev); });
  const steer = $("steering-type");
  const steers = [...new Set(state.pairs.map((p) => p[0]))];
  steer.replaceChildren(...steers.map((k) => new Option(k, k)));
  steer.value = app.tables.steering.type;
  steer.addEventListener("change", (ev) => { setLaw("steering", steer.value); velocityChoices(); changed(ev); });
  $("velocity-type").addEventListener("change", (ev) => { setLaw("velocity", ev.target.value); changed(ev); });
  velocityChoices();
  lawSliders("steering"); lawSliders("velocity");
  buildTable("plant", state.sliders.plant);
  buildTable("initial", state.sliders.initial);
  $("band-samples").textContent = state.band_samples;
  $("band-spread").textContent = state.band_spread;
  $("band").addEventListener("change", (ev) => {
    if ($("band").checked && app.run) requestBand(app.seq); else { app.band = null; draw(app.drawnId); }
  });
  $("download").addEventListener("click", download);
  $("controls").addEventListener("submit", (ev) => ev.preventDefault());
}

// ---------- plots ----------
function niceTicks(lo, hi, count = 5) {
  if (!(hi > lo)) { hi = lo + 1; lo -= 1; }
  const raw = (hi - lo) / count, mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((s) => s >= raw) || raw;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) out.push(+v.toPrecision(12));
  return out;
}

function extent(arrays) {
  let lo = Infinity, hi = -Infinity;
  for (const a of arrays) for (let i = 0; i < a.length; i++) {
    const v = a[i];
    if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) return [lo - 1, hi + 1];
  const pad = 0.04 * (hi - lo);
  return [lo - pad, hi + pad];
}

function plot(canvas, lines, bands = [], equal = false) {
  const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
  }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.clearRect(0, 0, w, h);
  const L = 52, R = 8, T = 8, B = 22, pw = w - L - R, ph = h - T - B;
  let [x0, x1] = extent(lines.map((l) => l.x));
  let [y0, y1] = extent([...lines.map((l) => l.y), ...bands.flatMap((b) => [b.lo, b.hi])]);
  if (equal) {  // same scale on both axes (the path)
    const sx = (x1 - x0) / pw, sy = (y1 - y0) / ph, s = Math.max(sx, sy);
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    x0 = cx - s * pw / 2; x1 = cx + s * pw / 2; y0 = cy - s * ph / 2; y1 = cy + s * ph / 2;
  }
  const X = (v) => L + (v - x0) / (x1 - x0) * pw, Y = (v) => T + (1 - (v - y0) / (y1 - y0)) * ph;
  g.font = "11px system-ui, sans-serif"; g.fillStyle = "#5b6677"; g.strokeStyle = "#e6e9ee"; g.lineWidth = 1;
  g.textAlign = "center"; g.textBaseline = "top";
  for (const v of niceTicks(x0, x1)) { g.beginPath(); g.moveTo(X(v), T); g.lineTo(X(v), T + ph); g.stroke(); g.fillText(fmt(v), X(v), T + ph + 4); }
  g.textAlign = "right"; g.textBaseline = "middle";
  for (const v of niceTicks(y0, y1)) { g.beginPath(); g.moveTo(L, Y(v)); g.lineTo(L + pw, Y(v)); g.stroke(); g.fillText(fmt(v), L - 4, Y(v)); }
  g.strokeStyle = "#9aa3b0"; g.strokeRect(L, T, pw, ph);
  g.save(); g.beginPath(); g.rect(L, T, pw, ph); g.clip();
  for (const b of bands) {
    g.fillStyle = b.color; g.beginPath();
    for (let i = 0; i < b.x.length; i++) g.lineTo(X(b.x[i]), Y(b.hi[i]));
    for (let i = b.x.length - 1; i >= 0; i--) g.lineTo(X(b.x[i]), Y(b.lo[i]));
    g.closePath(); g.fill();
  }
  lines.forEach((l, k) => {
    g.strokeStyle = l.color || COLORS[k % COLORS.length]; g.lineWidth = l.width || 1.4;
    g.setLineDash(l.dash || []); g.beginPath();
    let pen = false;
    for (let i = 0; i < l.x.length; i++) {
      const xv = l.x[i], yv = l.y[i];
      if (!Number.isFinite(xv) || !Number.isFinite(yv)) { pen = false; continue; }
      if (pen) g.lineTo(X(xv), Y(yv)); else { g.moveTo(X(xv), Y(yv)); pen = true; }
    }
    g.stroke();
  });
  g.restore(); g.setLineDash([]);
  g.textAlign = "left"; g.textBaseline = "top";  // legend
  let lx = L + 6;
  lines.forEach((l, k) => {
    g.fillStyle = l.color || COLORS[k % COLORS.length]; g.fillRect(lx, T + 6, 12, 3);
    g.fillStyle = "#1d2430"; g.fillText(l.label, lx + 15, T + 2); lx += 22 + g.measureText(l.label).width;
  });
  app.drawn[canvas.id] = lines.map((l) => ({ label: l.label, x: l.x, y: l.y }));
}

function draw(id) {
  if (!app.run) return;
  const d = app.run.data, t = d.t;
  const pos = new Float32Array(t.length);
  for (let i = 0; i < t.length; i++) pos[i] = Math.hypot(d.e1[i], d.e2[i]);
  const band = app.band && app.band.id === app.run.id ? app.band.data : null;
  const shade = (name, color) => band ? [{ x: band.t, lo: band[`${name}_p5`], hi: band[`${name}_p95`], color }] : [];
  plot($("plot-path"), [
    { label: "reference", x: d.x_d, y: d.y_d, color: "#868e96", dash: [5, 4] },
    { label: "robot", x: d.x, y: d.y, color: "#1f5fbf", width: 1.8 }], [], true);
  plot($("plot-errors"), [{ label: "e1", x: t, y: d.e1 }, { label: "e2", x: t, y: d.e2 }, { label: "e3", x: t, y: d.e3 }]);
  plot($("plot-pos"), [{ label: "|p|", x: t, y: pos }].concat(
    band ? [{ label: "band p50", x: band.t, y: band.pos_err_p50, color: "#868e96", dash: [3, 3] }] : []),
    shade("pos_err", "rgba(31,95,191,0.18)"));
  plot($("plot-velocity"), [{ label: "v_e", x: t, y: d.v_e }, { label: "ω_e", x: t, y: d.omega_e }],
    [...shade("v_e", "rgba(31,95,191,0.18)"), ...shade("omega_e", "rgba(217,72,15,0.18)")]);
  plot($("plot-torque"), [{ label: "τ_L", x: t, y: d.tau_l }, { label: "τ_R", x: t, y: d.tau_r }]);
  const timing = app.pending;
  if (timing) timing.drawn = performance.now();
  requestAnimationFrame(() => {  // the frame holding the new plot
    app.drawnId = id;
    app.drawCount++;
    if (timing && timing.received && !timing.frame) {
      timing.frame = performance.now();
      app.timings.push(timing);
      if (timing.input) app.latency.push(timing.frame - timing.input);
    }
  });
}

// ---------- start ----------
function showKernels(p) {
  $("kernels").textContent = p.ready ? "" :
    `kernels ${p.done}/${p.total} ready${p.current ? ", loading " + p.current : ""}…`;
}

async function start() {
  const res = await fetch("api/state");
  if (!res.ok) { setStatus("error", await res.text()); return; }
  const state = await res.json();
  build(state);
  let p = state.progress, first = true;
  for (;;) {  // the served scenario's kernel comes first: run it as soon as it is there
    showKernels(p);
    if (p.error) { setStatus("error", `kernels: ${p.error}`); return; }
    if (first && (p.done >= 1 || p.ready)) { first = false; request(); }
    if (p.ready) break;
    if (first) setStatus("", "loading kernels…");
    await new Promise((r) => setTimeout(r, 250));
    p = await (await fetch("api/progress")).json();
  }
}
window.addEventListener("resize", () => draw(app.drawnId));
start();
