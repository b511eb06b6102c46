// The raceline dashboard: lists jobs, submits one, follows it live over the
// event stream (through fetch, so that a --private server's token can go in
// an Authorization header, which EventSource cannot send) and draws a
// finished one with Observable Plot. Every figure is drawn from what the
// server sends: the raceline, the job, its events and its geometry
// (/v1/jobs/{id}/geometry: edges, nodes, the lines after 0..40 iterations).
"use strict";

const $ = (sel) => document.querySelector(sel);
const state = {
  tracks: [], vehicles: [], uploadedTrack: null,
  job: null, evaluations: [], geometry: null, raceline: null,
  stream: null, zoom: d3.zoomIdentity, compare: new Set(), listTimer: null,
};
// For the browser test and for curious users.
window.dashboard = state;

// ---------- HTTP ----------

function token() { return $("#token").value.trim(); }

function headers(extra = {}) {
  const h = { ...extra };
  if (token()) h.Authorization = `Bearer ${token()}`;
  return h;
}

class ApiError extends Error {
  constructor(status, body) {
    const e = body && body.error;
    super(e ? `${status} ${e.code}: ${e.message}${e.field ? ` (field: ${e.field})` : ""}` : `HTTP ${status}`);
    this.status = status;
  }
}

async function api(path, options = {}) {
  const r = await fetch(path, { ...options, headers: headers(options.headers) });
  if (!r.ok) {
    let body = null;
    try { body = await r.json(); } catch (_) { /* not JSON */ }
    throw new ApiError(r.status, body);
  }
  return r;
}
const getJson = async (path) => (await api(path, { headers: { Accept: "application/json" } })).json();

function showError(e) {
  const el = $("#error");
  if (!e) { el.hidden = true; el.textContent = ""; return; }
  el.hidden = false;
  el.textContent = String(e.message || e);
}

// ---------- the form ----------

const DEFAULTS = { initial: 10, seed: 0, points: 100, fine_points: 1000, tolerance_s: 1e-4 };
// Every field of a vehicle JSON, as the form names them (`v_` + field).
const VEHICLE_FIELDS = ["name", "mass", "lf", "lr", "width", "mu", "g", "mu_long", "mu_lat", "v_max", "c_d_a", "c_l_a", "rho",
  "drive_force_max", "brake_force_max", "power_max"];

async function loadCatalog() {
  const [t, v] = await Promise.all([getJson("/v1/tracks"), getJson("/v1/vehicles")]);
  state.tracks = t.tracks; state.vehicles = v.vehicles;
  $("#track-select").innerHTML = state.tracks
    .map((x) => `<option value="${x.name}">${x.name} (${x.length_m.toFixed(x.length_m > 100 ? 0 : 1)} m)</option>`).join("");
  $("#vehicle-select").innerHTML = state.vehicles.map((x) => `<option value="${x.name}">${x.name}</option>`).join("")
    + `<option value="">custom (the form below)</option>`;
  fillVehicle();
}

function fillVehicle() {
  const v = state.vehicles.find((x) => x.name === $("#vehicle-select").value);
  const form = $("#job-form");
  for (const k of VEHICLE_FIELDS) {
    const input = form.elements[`v_${k}`];
    if (v) input.value = v[k] ?? "";
    input.disabled = Boolean(v);
  }
}

async function readTrackFile() {
  const f = $("#track-file").files[0];
  state.uploadedTrack = null;
  $("#track-file-info").textContent = "";
  if (!f) return;
  try {
    const text = await f.text();
    // A CSV goes to the server as it is, read there by the CLI's reader.
    const rows = (t) => t.split(/\r?\n/).filter((l) => l.trim() && !l.trim().startsWith("#")).length;
    state.uploadedTrack = /\.csv$/i.test(f.name) ? { name: f.name.replace(/\.csv$/i, ""), csv: text } : JSON.parse(text);
    const count = state.uploadedTrack.center_line?.length ?? (state.uploadedTrack.csv ? rows(text) : "?");
    $("#track-file-info").textContent = `${f.name}: ${count} rows (used instead of the picker)`;
    showError(null);
  } catch (e) {
    showError(new Error(`track file ${f.name}: ${e.message}`));
  }
}

function formBodies() {
  const form = $("#job-form").elements;
  const options = {};
  const num = (k) => (form[k].value === "" ? undefined : Number(form[k].value));
  for (const k of ["initial", "iterations", "seed", "nodes", "points", "fine_points", "margin_m", "patience", "tolerance_s"]) {
    const v = num(k);
    if (v !== undefined) options[k] = v;
  }
  options.method = form.method.value;
  options.lap = form.lap.value || (options.method === "bo" ? "standing" : "flying");
  options.containment = form.containment.checked;
  const custom = { name: form.v_name.value || "custom" };
  for (const k of VEHICLE_FIELDS.slice(1)) {
    if (num(`v_${k}`) !== undefined) custom[k] = num(`v_${k}`);
  }
  const vehicle = $("#vehicle-select").value || custom;
  const track = state.uploadedTrack || $("#track-select").value;
  const acquisitions = form.acquisition.value.split(",");
  const trials = Math.max(1, num("trials") || 1);
  const seed = options.seed ?? DEFAULTS.seed;
  const bodies = [];
  for (const acquisition of acquisitions) {
    for (let k = 0; k < trials; k++) {
      bodies.push({ track, vehicle, options: { ...options, acquisition, seed: seed + k } });
    }
  }
  return bodies;
}

async function submit(ev) {
  ev.preventDefault();
  showError(null);
  $("#submit").disabled = true;
  try {
    const ids = [];
    for (const body of formBodies()) {
      const r = await api("/v1/jobs", {
        method: "POST", body: JSON.stringify(body),
        headers: { "Content-Type": "application/json", Accept: "application/json" },
      });
      ids.push((await r.json()).id);
    }
    await refreshJobs();
    if (ids.length === 1) {
      openJob(ids[0]);
    } else {
      state.compare = new Set(ids);
      await refreshJobs();
      openCompare();
    }
  } catch (e) {
    showError(e);
  } finally {
    $("#submit").disabled = false;
  }
}

// ---------- the job list ----------

async function refreshJobs() {
  try {
    const list = await getJson("/v1/jobs?limit=50");
    const rows = list.jobs.map((j) => {
      const best = j.progress.best_lap_time_s;
      const sel = state.job && state.job.id === j.id ? "selected" : "";
      return `<tr data-id="${j.id}" class="${sel}"><td><input type="checkbox" data-compare="${j.id}" ${state.compare.has(j.id) ? "checked" : ""}></td>`
        + `<td title="${j.id}">${j.id.slice(0, 8)}</td><td>${j.track}</td><td class="status-${j.status}">${j.status}</td>`
        + `<td>${j.progress.evaluations}/${j.progress.total}</td><td>${best == null ? "–" : best.toFixed(4)}</td></tr>`;
    });
    $("#jobs-table tbody").innerHTML = rows.join("");
    $("#server-status").textContent = `${list.total} jobs`;
  } catch (e) {
    $("#server-status").textContent = e.status === 401 ? "token needed" : `unreachable: ${e.message}`;
  }
}

function onJobsClick(ev) {
  const box = ev.target.closest("input[data-compare]");
  if (box) {
    if (box.checked) state.compare.add(box.dataset.compare); else state.compare.delete(box.dataset.compare);
    return;
  }
  const row = ev.target.closest("tr[data-id]");
  if (row) openJob(row.dataset.id);
}

// ---------- one job ----------

async function openJob(id) {
  if (state.stream) state.stream.abort();
  Object.assign(state, { job: null, evaluations: [], geometry: null, raceline: null, zoom: d3.zoomIdentity });
  $("#compare-view").hidden = true;
  $("#job-view").hidden = false;
  for (const v of ["#track-view", "#iterations-view", "#convergence-view", "#speed-view", "#gg-view"]) $(v).innerHTML = "";
  $("#convergence-view").dataset.points = "0";
  document.querySelectorAll("#numbers dd").forEach((d) => { d.textContent = "–"; delete d.dataset.value; });
  $("#download-json").disabled = $("#download-csv").disabled = $("#download-f1tenth").disabled = true;
  $("#svg-links").innerHTML = "";
  try {
    state.job = await getJson(`/v1/jobs/${id}`);
    showJobHeader();
    state.geometry = await getJson(`/v1/jobs/${id}/geometry`);
    drawTrack();
    followEvents(id);
  } catch (e) {
    showError(e);
  }
  refreshJobs();
}

function showJobHeader() {
  const j = state.job;
  const o = j.options || {};
  $("#job-title").textContent = `${j.track} · ${j.vehicle} · ${o.method || "auto"}${(o.method || "auto") === "bo" ? ` (${o.acquisition || "ei"})` : ""}`;
  $("#job-status").innerHTML = `job <code>${j.id}</code>: <span class="status-${j.status}">${j.status}</span>, ${j.progress.evaluations}/${j.progress.total} evaluations`
    + (j.error ? `, ${j.error.code}: ${j.error.message}` : "");
  $("#job-view").dataset.status = j.status;
}

// Reads an event stream through fetch (EventSource cannot send a token);
// reconnects with Last-Event-ID until the final event arrives.
async function followEvents(id) {
  const controller = new AbortController();
  state.stream = controller;
  let last = null, ended = false;
  while (!ended && !controller.signal.aborted) {
    try {
      const h = { Accept: "text/event-stream" };
      if (last !== null) h["Last-Event-ID"] = String(last);
      const r = await fetch(`/v1/jobs/${id}/events`, { headers: headers(h), signal: controller.signal });
      if (r.status === 204) break;
      if (!r.ok) throw new ApiError(r.status, await r.json().catch(() => null));
      const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
      let buf = "";
      for (;;) {
        const { value, done } = await reader.read();
        if (done) break;
        buf += value;
        let cut;
        while ((cut = buf.indexOf("\n\n")) >= 0) {
          const block = buf.slice(0, cut); buf = buf.slice(cut + 2);
          const ev = { event: "message", data: [] , id: null };
          for (const line of block.split("\n")) {
            if (!line || line.startsWith(":")) continue;
            const i = line.indexOf(":");
            const field = i < 0 ? line : line.slice(0, i);
            const val = i < 0 ? "" : line.slice(i + 1).replace(/^ /, "");
            if (field === "data") ev.data.push(val); else if (field === "event") ev.event = val; else if (field === "id") ev.id = val;
          }
          if (ev.id !== null) last = Number(ev.id);
          if (!ev.data.length) continue;
          const data = JSON.parse(ev.data.join("\n"));
          if (ev.event === "evaluation") onEvaluation(data);
          else { ended = true; await onEnd(id); }
        }
      }
    } catch (e) {
      if (controller.signal.aborted) return;
      showError(e);
      await new Promise((res) => setTimeout(res, 3000));
    }
  }
  if (!ended && !controller.signal.aborted) await onEnd(id);
}

let redrawPending = false;
function onEvaluation(data) {
  state.evaluations.push(data.evaluation);
  if (!redrawPending) {
    redrawPending = true;
    setTimeout(() => {
      redrawPending = false;
      drawConvergence();
      const n = state.evaluations.length;
      const open = state.job && !["done", "failed", "cancelled"].includes(state.job.status);
      if (open) $("#job-status").innerHTML = `job <code>${state.job.id}</code>: <span class="status-running">running</span>, ${n}/${state.job.progress.total} evaluations, best ${fmt(state.evaluations[n - 1].best_lap_time_s, 4)} s`;
    }, 150);
  }
}

async function onEnd(id) {
  state.job = await getJson(`/v1/jobs/${id}`);
  showJobHeader();
  drawConvergence();
  if (state.job.result) {
    const [line, geometry] = await Promise.all([getJson(`/v1/jobs/${id}/raceline`), getJson(`/v1/jobs/${id}/geometry`)]);
    state.raceline = line; state.geometry = geometry;
    showNumbers();
    drawTrack(); drawIterations(); drawSpeed(); drawGG();
  }
  $("#job-view").dataset.drawn = "true";
  refreshJobs();
}

const fmt = (x, d) => (x == null || !Number.isFinite(x) ? "–" : x.toFixed(d));

function showNumbers() {
  const j = state.job, r = j.result;
  const set = (field, value, text) => {
    const dd = document.querySelector(`#numbers dd[data-field="${field}"]`);
    dd.textContent = text;
    dd.dataset.value = String(value);
  };
  // The lap time shown first is the job's: the line on the finest grid it was timed at.
  const lap = j.progress.best_lap_time_s;
  const checked = r.lap_time_check_s != null;
  set("lap_time", lap, `${fmt(lap, 4)} (${checked ? 4 * state.raceline.points.length : state.raceline.points.length} points)`);
  set("lap_time_fine_s", r.lap_time_fine_s, `${fmt(r.lap_time_fine_s, 4)} (${state.raceline.points.length} points)`);
  set("lap_time_s", r.lap_time_s, fmt(r.lap_time_s, 4));
  const why = { vehicle_width: "from the car's width", none: "the car has no width", options: "as given" }[r.options.margin_source] || "";
  set("margin_m", r.options.margin_m, `${fmt(r.options.margin_m, 3)} (${why})`);
  set("min_edge_distance_m", r.containment.min_edge_distance_m, fmt(r.containment.min_edge_distance_m, 3));
  const method = r.options.method === "bo" ? `bo (${r.options.acquisition})` : r.options.method;
  set("method", method, `${method}, ${r.options.lap}`);
  set("evaluations", j.progress.evaluations, String(j.progress.evaluations));
  set("wall_time_s", r.wall_time_s, fmt(r.wall_time_s, 2));
  $("#download-json").disabled = $("#download-csv").disabled = $("#download-f1tenth").disabled = false;
  $("#svg-links").innerHTML = Object.entries(state.geometry.links.plots)
    .map(([name, href]) => `<a href="${href}" target="_blank" rel="noopener" data-plot="${name}">${name}.svg</a>`).join(" ");
}

async function download(kind) {
  try {
    const id = state.job.id;
    const r = await api(`/v1/jobs/${id}/raceline${kind === "json" ? "" : `?format=${kind === "csv" ? "tum" : kind}`}`);
    const blob = await r.blob();
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = `raceline-${state.job.track}-${id.slice(0, 8)}${kind === "f1tenth" ? "-f1tenth" : ""}.${kind === "json" ? "json" : "csv"}`;
    document.body.append(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  } catch (e) { showError(e); }
}

// ---------- figures ----------

function width(el) { return Math.max(360, Math.min(1000, el.clientWidth || 800)); }

// The track surface between the two edges: one path with both rings, even-odd.
// Clipped to the frame, as the other marks (`clip: true`), for zooming in.
let clipIds = 0;
function trackSurface(g) {
  return (index, scales, values, dim) => {
    const svg = (tag, attrs) => {
      const el = document.createElementNS("http://www.w3.org/2000/svg", tag);
      for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
      return el;
    };
    const id = `raceline-frame-${++clipIds}`;
    const clip = svg("clipPath", { id });
    clip.append(svg("rect", { x: dim.marginLeft, y: dim.marginTop, width: dim.width - dim.marginLeft - dim.marginRight, height: dim.height - dim.marginTop - dim.marginBottom }));
    const ring = (pts) => "M" + pts.map((p) => `${scales.x(p[0])},${scales.y(p[1])}`).join("L") + "Z";
    const group = svg("g", { "clip-path": `url(#${id})` });
    group.append(clip, svg("path", { d: ring(g.left_edge) + ring(g.right_edge), fill: "#d6d6d6", "fill-rule": "evenodd", "aria-label": "track surface" }));
    return group;
  };
}

const closed = (pts) => pts.concat([pts[0]]);

// Domains with one metre the same length on both axes, zoomed by `t`.
function trackFrame(g, w, t) {
  const m = { top: 20, right: 20, bottom: 40, left: 60 };
  const pts = g.left_edge.concat(g.right_edge);
  const [x0, x1] = d3.extent(pts, (p) => p[0]), [y0, y1] = d3.extent(pts, (p) => p[1]);
  const pw = w - m.left - m.right;
  const ph = Math.max(260, Math.min(620, pw * (y1 - y0) / (x1 - x0)));
  const per = Math.max((x1 - x0) / pw, (y1 - y0) / ph) * 1.04;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const sx = d3.scaleLinear([cx - per * pw / 2, cx + per * pw / 2], [m.left, m.left + pw]);
  const sy = d3.scaleLinear([cy - per * ph / 2, cy + per * ph / 2], [m.top + ph, m.top]);
  return { m, width: w, height: ph + m.top + m.bottom, x: t.rescaleX(sx).domain(), y: t.rescaleY(sy).domain() };
}

function startMarks(g) {
  const s = g.start;
  return [
    Plot.vector([s], { x: "x_m", y: "y_m", rotate: 90 - (s.heading_rad * 180) / Math.PI, length: 28, stroke: "#d62728", strokeWidth: 3, anchor: "start", clip: true }),
    Plot.dot([s], { x: "x_m", y: "y_m", fill: "#d62728", r: 4, clip: true }),
    Plot.text([s], { x: "x_m", y: "y_m", text: () => "start", dy: 14, fill: "#d62728", fontWeight: "bold", clip: true }),
  ];
}

function baseTrackMarks(g) {
  return [
    trackSurface(g),
    Plot.line(closed(g.left_edge), { x: (p) => p[0], y: (p) => p[1], stroke: "#444", strokeWidth: 1, clip: true }),
    Plot.line(closed(g.right_edge), { x: (p) => p[0], y: (p) => p[1], stroke: "#444", strokeWidth: 1, clip: true }),
    Plot.link(g.nodes, { x1: (n) => n.right[0], y1: (n) => n.right[1], x2: (n) => n.left[0], y2: (n) => n.left[1], stroke: "#888", clip: true }),
  ];
}

function drawTrack() {
  const el = $("#track-view"), g = state.geometry;
  if (!g) return;
  const f = trackFrame(g, width(el), state.zoom);
  const marks = baseTrackMarks(g);
  const line = state.raceline;
  if (line) {
    const pts = line.mode === "flying" ? closed(line.points) : line.points;
    // Half the track's mean width on screen, 1.5 to 5 px: inside the drawn track of a 5 km circuit.
    const pxPerM = (f.width - f.m.left - f.m.right) / (f.x[1] - f.x[0]);
    const meanWidth = d3.mean(g.left_edge, (l, i) => Math.hypot(l[0] - g.right_edge[i][0], l[1] - g.right_edge[i][1]));
    const strokeWidth = Math.max(1.5, Math.min(5, 0.5 * meanWidth * pxPerM));
    marks.push(Plot.line(pts, { x: "x_m", y: "y_m", z: null, stroke: "speed_mps", strokeWidth, clip: true, className: "racing-line" }));
  }
  marks.push(...startMarks(g));
  const plot = Plot.plot({
    width: f.width, height: f.height, marginTop: f.m.top, marginRight: f.m.right, marginBottom: f.m.bottom, marginLeft: f.m.left,
    x: { domain: f.x, label: "x (m)" }, y: { domain: f.y, label: "y (m)" },
    color: line ? { type: "linear", scheme: "viridis", label: "speed (m/s)", legend: true, width: 320 } : undefined,
    marks,
  });
  el.replaceChildren(plot);
  el.dataset.points = line ? String(line.points.length) : "0";
}

function setupZoom() {
  const el = $("#track-view");
  let pending = false;
  const zoom = d3.zoom().scaleExtent([1, 80]).on("zoom", (e) => {
    state.zoom = e.transform;
    if (!pending) { pending = true; requestAnimationFrame(() => { pending = false; drawTrack(); }); }
  });
  d3.select(el).call(zoom).on("dblclick.zoom", null);
  $("#reset-zoom").addEventListener("click", () => d3.select(el).call(zoom.transform, d3.zoomIdentity));
}

function drawIterations() {
  const el = $("#iterations-view"), g = state.geometry;
  if (!g.iterations.length) {
    el.innerHTML = `<p class="note">This run has no node markers: method <code>${state.job.result.options.method}</code> moves the control values of a B-spline offset line, not the paper's nodes; its line is in the track view above.</p>`;
    el.dataset.lines = "0";
    return;
  }
  const f = trackFrame(g, width(el), d3.zoomIdentity);
  const label = (it) => `after ${it.after} (${it.evaluations} evaluations): ${it.lap_time_s.toFixed(3)} s`;
  const lines = g.iterations.flatMap((it) => it.line.map((p) => ({ x: p[0], y: p[1], k: label(it) })));
  const dots = g.iterations.flatMap((it) => it.node_points.map((p) => ({ x: p[0], y: p[1], k: label(it) })));
  const plot = Plot.plot({
    width: f.width, height: f.height, marginTop: f.m.top, marginRight: f.m.right, marginBottom: f.m.bottom, marginLeft: f.m.left,
    x: { domain: f.x, label: "x (m)" }, y: { domain: f.y, label: "y (m)" },
    color: { type: "ordinal", domain: g.iterations.map(label), scheme: "category10", legend: true },
    marks: [...baseTrackMarks(g), Plot.line(lines, { x: "x", y: "y", z: "k", stroke: "k", strokeWidth: 1.8, className: "iteration-lines" }), Plot.dot(dots, { x: "x", y: "y", fill: "k", r: 3 }), ...startMarks(g)],
  });
  el.replaceChildren(plot);
  el.dataset.lines = String(g.iterations.length);
}

function drawConvergence() {
  const el = $("#convergence-view");
  const evs = state.evaluations;
  const initial = state.job?.options?.initial ?? DEFAULTS.initial;
  const timed = evs.filter((e) => e.lap_time_s != null).map((e) => ({ evaluation: e.index + 1, lap: e.lap_time_s, inside: e.status === "ok" ? "inside the edges" : "outside / not counted" }));
  const best = evs.filter((e) => e.best_lap_time_s != null).map((e) => ({ evaluation: e.index + 1, best: e.best_lap_time_s }));
  const total = Math.max(state.job?.progress?.total ?? 0, evs.length);
  const bo = (state.job?.options?.method ?? "auto") === "bo";
  const plot = Plot.plot({
    width: width(el), height: 340, marginLeft: 60,
    x: { domain: [0.5, total + 0.5], label: "evaluation (initial ones included)" },
    y: { label: "lap time (s)", grid: true, nice: true },
    color: { domain: ["inside the edges", "outside / not counted"], range: ["#1f77b4", "#d62728"], legend: true },
    marks: [
      ...(bo && initial < total ? [Plot.ruleX([initial + 0.5], { stroke: "#999", strokeDasharray: "4 3" })] : []),
      Plot.dot(timed, { x: "evaluation", y: "lap", stroke: "inside", fill: (d) => (d.inside === "inside the edges" ? "#1f77b4" : "none"), r: 2.5, className: "evaluations" }),
      Plot.line(best, { x: "evaluation", y: "best", stroke: "#111", strokeWidth: 2, curve: "step-after", className: "best-so-far" }),
      Plot.tip(best, Plot.pointerX({ x: "evaluation", y: "best", title: (d) => `evaluation ${d.evaluation}: best ${d.best.toFixed(4)} s` })),
    ],
  });
  el.replaceChildren(plot);
  el.dataset.points = String(evs.length);
  el.dataset.timed = String(timed.length);
}

function drawSpeed() {
  const el = $("#speed-view"), pts = state.raceline.points;
  const acc = pts.flatMap((p) => [{ s: p.s_m, a: p.accel_long_mps2, k: "longitudinal" }, { s: p.s_m, a: p.accel_lat_mps2, k: "lateral (+ left)" }]);
  const w = width(el);
  const speed = Plot.plot({ width: w, height: 240, marginLeft: 60, x: { label: "distance (m)" }, y: { label: "speed (m/s)", grid: true },
    marks: [Plot.lineY(pts, { x: "s_m", y: "speed_mps", stroke: "#1f77b4", strokeWidth: 1.5 }), Plot.ruleY([0])] });
  const accel = Plot.plot({ width: w, height: 240, marginLeft: 60, x: { label: "distance (m)" }, y: { label: "acceleration (m/s²)", grid: true },
    color: { legend: true, domain: ["longitudinal", "lateral (+ left)"], range: ["#d62728", "#2ca02c"] },
    marks: [Plot.line(acc, { x: "s", y: "a", z: "k", stroke: "k", strokeWidth: 1.2 }), Plot.ruleY([0])] });
  el.replaceChildren(speed, accel);
  el.dataset.points = String(pts.length);
}

function drawGG() {
  const el = $("#gg-view"), pts = state.raceline.points, v = state.geometry.vehicle;
  const limit = v.mu * v.g, drive = (v.lf / (v.lf + v.lr)) * limit;
  const reach = 1.1 * Math.max(limit, d3.max(pts, (p) => Math.max(Math.abs(p.accel_lat_mps2), Math.abs(p.accel_long_mps2))));
  const circle = d3.range(181).map((i) => { const a = (2 * Math.PI * i) / 180; return { x: limit * Math.cos(a), y: limit * Math.sin(a) }; });
  const half = Math.sqrt(Math.max(0, limit * limit - drive * drive));
  const side = Math.min(560, width(el));
  const plot = Plot.plot({
    width: side, height: side, marginLeft: 60,
    x: { domain: [-reach, reach], label: "lateral acceleration (m/s², + left)" }, y: { domain: [-reach, reach], label: "longitudinal acceleration (m/s²)" },
    grid: true,
    marks: [
      Plot.line(circle, { x: "x", y: "y", stroke: "#111", strokeWidth: 1.5, className: "friction-circle" }),
      Plot.link([{ x1: -half, x2: half, y: drive }], { x1: "x1", x2: "x2", y1: "y", y2: "y", stroke: "#888", strokeDasharray: "5 3", className: "drive-limit" }),
      Plot.text([{ x: 0, y: limit }], { x: "x", y: "y", text: () => `μg = ${limit.toFixed(2)} m/s²`, dy: -8 }),
      Plot.dot(pts, { x: "accel_lat_mps2", y: "accel_long_mps2", r: 1.8, fill: "#1f77b4", fillOpacity: 0.6, className: "gg-points" }),
    ],
  });
  el.replaceChildren(plot);
  el.dataset.points = String(pts.length);
}

// ---------- trials ----------

// Two-sided 95 % Student t quantile (as src/optimize/trials.rs).
const T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042];
function meanCi95(xs) {
  const k = xs.length, mean = d3.mean(xs);
  if (k < 2) return [mean, 0];
  const t = k - 1 <= 30 ? T95[k - 2] : 1.96;
  return [mean, t * Math.sqrt(d3.variance(xs) / k)];
}

// Every event of a job, read to the end of its stream.
async function allEvaluations(id) {
  const r = await api(`/v1/jobs/${id}/events`, { headers: { Accept: "text/event-stream" } });
  const text = await r.text();
  return text.split("\n\n").filter((b) => b.includes("event: evaluation"))
    .map((b) => JSON.parse(b.split("\n").filter((l) => l.startsWith("data:")).map((l) => l.slice(5).trim()).join("\n")).evaluation);
}

async function openCompare() {
  if (state.stream) state.stream.abort();
  $("#job-view").hidden = true;
  $("#compare-view").hidden = false;
  const ids = [...state.compare];
  $("#compare-status").textContent = `${ids.length} jobs; waiting for them to finish…`;
  try {
    let jobs;
    for (;;) {
      jobs = await Promise.all(ids.map((id) => getJson(`/v1/jobs/${id}`)));
      const open = jobs.filter((j) => j.status === "queued" || j.status === "running").length;
      $("#compare-status").textContent = `${ids.length} jobs, ${open} still running`;
      if (!open) break;
      await new Promise((res) => setTimeout(res, 1000));
    }
    const groups = d3.group(jobs.filter((j) => j.status === "done"), (j) => (j.options.method === "bo" ? (j.options.acquisition || "ei") : j.options.method || "auto"));
    const bands = [], rows = [];
    for (const [method, js] of groups) {
      const curves = await Promise.all(js.map((j) => allEvaluations(j.id)));
      const n = d3.max(curves, (c) => c.length);
      for (let i = 0; i < n; i++) {
        const xs = curves.map((c) => c[Math.min(i, c.length - 1)].best_lap_time_s).filter((x) => x != null);
        if (xs.length === curves.length) {
          const [m, h] = meanCi95(xs);
          bands.push({ method, evaluation: i + 1, mean: m, lower: m - h, upper: m + h });
        }
      }
      const [m, h] = meanCi95(js.map((j) => j.result.lap_time_s));
      rows.push(`<tr><td>${method}</td><td>${js.length}</td><td>${m.toFixed(4)}</td><td>±${h.toFixed(4)}</td></tr>`);
    }
    const el = $("#bands-view");
    el.replaceChildren(Plot.plot({
      width: width(el), height: 380, marginLeft: 60,
      x: { label: "evaluation (initial ones included)" }, y: { label: "best lap time (s)", grid: true },
      color: { legend: true },
      marks: [
        Plot.areaY(bands, { x: "evaluation", y1: "lower", y2: "upper", fill: "method", fillOpacity: 0.2 }),
        Plot.line(bands, { x: "evaluation", y: "mean", stroke: "method", strokeWidth: 2 }),
      ],
    }));
    el.dataset.methods = String(groups.size);
    $("#bands-table tbody").innerHTML = rows.join("");
    $("#compare-status").textContent = `${jobs.length} jobs, ${groups.size} methods`;
  } catch (e) { showError(e); }
}

// ---------- start ----------

async function start() {
  $("#token").value = sessionStorage.getItem("raceline-token") || "";
  $("#token").addEventListener("change", () => { sessionStorage.setItem("raceline-token", token()); init(); });
  $("#vehicle-select").addEventListener("change", fillVehicle);
  $("#track-file").addEventListener("change", readTrackFile);
  $("#job-form").addEventListener("submit", submit);
  $("#jobs-table").addEventListener("click", onJobsClick);
  $("#refresh").addEventListener("click", refreshJobs);
  $("#compare").addEventListener("click", openCompare);
  $("#download-json").addEventListener("click", () => download("json"));
  $("#download-csv").addEventListener("click", () => download("csv"));
  $("#download-f1tenth").addEventListener("click", () => download("f1tenth"));
  setupZoom();
  await init();
}

async function init() {
  try {
    await loadCatalog();
    showError(null);
  } catch (e) {
    showError(e.status === 401 ? new Error("this server is private: enter its token above") : e);
  }
  await refreshJobs();
  clearInterval(state.listTimer);
  state.listTimer = setInterval(refreshJobs, 2000);
  const id = new URLSearchParams(location.search).get("job");
  if (id) openJob(id);
  document.body.dataset.ready = "true";
}

start();
