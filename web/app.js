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
  defaults: null, uploadRejected: false, jobs: new Map(), trackScales: null, lines: null,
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
    this.field = e?.field ?? null;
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

// Every field of a vehicle JSON, as the form names them (`v_` + field).
const VEHICLE_FIELDS = ["name", "mass", "lf", "lr", "width", "mu", "g", "mu_long", "mu_lat", "v_max", "c_d_a", "c_l_a", "rho",
  "drive_force_max", "brake_force_max", "power_max"];
// The options whose placeholders are the server's defaults (/v1/defaults).
const DEFAULTED = ["initial", "iterations", "seed", "points", "fine_points", "tolerance_s"];

async function loadCatalog() {
  const [t, v, d] = await Promise.all([getJson("/v1/tracks"), getJson("/v1/vehicles"), getJson("/v1/defaults")]);
  state.tracks = t.tracks; state.vehicles = v.vehicles; state.defaults = d;
  $("#track-select").innerHTML = state.tracks
    .map((x) => `<option value="${x.name}">${x.name} (${x.length_m.toFixed(x.length_m > 100 ? 0 : 1)} m)</option>`).join("");
  $("#vehicle-select").innerHTML = state.vehicles.map((x) => `<option value="${x.name}">${x.name}</option>`).join("")
    + `<option value="">custom (the form below)</option>`;
  fillVehicle();
  showDefaults();
}

// The placeholders: what the server runs with for the chosen method(s).
function showDefaults() {
  const d = state.defaults;
  if (!d) return;
  const form = $("#job-form").elements;
  const methods = form.method.value.split(",").map((m) => d.methods[m]).filter(Boolean);
  const per = (k) => {
    const vals = [...new Set(methods.map((o) => o[k]))];
    return vals.length === 1 ? String(vals[0]) : methods.map((o) => `${o.method}: ${o[k]}`).join(", ");
  };
  for (const k of DEFAULTED) form[k].placeholder = per(k);
  // The offset-line methods check their line at 4x the descent's points: fine_points is a floor.
  if (methods.some((o) => o.method !== "bo")) form.fine_points.placeholder = `at least ${per("fine_points")} (4x the descent's points)`;
  form.nodes.placeholder = "the track's";
  form.trials.placeholder = "1 (one run)";
  form.lap.options[0].textContent = `default (${per("lap")})`;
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

// A TUM track CSV has four columns: x_m, y_m, w_tr_right_m, w_tr_left_m.
function checkTrackCsv(text) {
  const rows = text.split(/\r?\n/).map((l) => l.trim()).filter((l) => l && !l.startsWith("#"));
  if (rows.length < 3) return `${rows.length} rows: a track needs at least 3`;
  for (let i = 0; i < rows.length; i++) {
    const cols = rows[i].split(/[,;]/).map((c) => c.trim());
    if (cols.length !== 4 || cols.some((c) => c === "" || !Number.isFinite(Number(c)))) {
      if (i === 0 && cols.some((c) => !Number.isFinite(Number(c)))) continue; // a header without '#'
      return `row ${i + 1} has ${cols.length} columns: a TUM track CSV has 4 (x_m, y_m, w_tr_right_m, w_tr_left_m)`;
    }
  }
  return null;
}

// A rejected upload: the file is cleared and Submit stays blocked until the
// user picks another file or, explicitly, the built-in track.
function rejectUpload(message) {
  state.uploadedTrack = null;
  state.uploadRejected = true;
  $("#track-file").value = "";
  $("#track-file-info").textContent = `rejected: ${message}. Pick another file, or use the picker.`;
  $("#track-file-info").classList.add("rejected");
  $("#clear-file").hidden = false;
  updateSubmit();
}

function clearUpload() {
  state.uploadedTrack = null;
  state.uploadRejected = false;
  $("#track-file").value = "";
  $("#track-file-info").textContent = "";
  $("#track-file-info").classList.remove("rejected");
  $("#clear-file").hidden = true;
  updateSubmit();
}

function updateSubmit() {
  $("#submit").disabled = state.uploadRejected;
  $("#submit").title = state.uploadRejected ? "the uploaded track was rejected: pick another file or use the picker" : "";
}

async function readTrackFile() {
  const f = $("#track-file").files[0];
  state.uploadedTrack = null;
  state.uploadRejected = false;
  $("#track-file-info").textContent = "";
  $("#track-file-info").classList.remove("rejected");
  updateSubmit();
  if (!f) return;
  try {
    const text = await f.text();
    const csv = /\.csv$/i.test(f.name);
    if (csv) {
      const bad = checkTrackCsv(text);
      if (bad) { rejectUpload(`${f.name}: ${bad}`); return; }
    }
    // A CSV goes to the server as it is, read there by the CLI's reader.
    state.uploadedTrack = csv ? { name: f.name.replace(/\.csv$/i, ""), csv: text } : JSON.parse(text);
    const count = state.uploadedTrack.center_line?.length ?? (csv ? text.split(/\r?\n/).filter((l) => l.trim() && !l.trim().startsWith("#")).length : "?");
    $("#track-file-info").textContent = `${f.name}: ${count} rows (used instead of the picker)`;
    $("#clear-file").hidden = false;
    showError(null);
  } catch (e) {
    rejectUpload(`${f.name}: ${e.message}`);
  }
}

// One body: a single run, or one comparison job of arms x trials when
// several methods or acquisitions are chosen or trials > 1.
function formBody() {
  const form = $("#job-form").elements;
  const options = {};
  const num = (k) => (form[k].value === "" ? undefined : Number(form[k].value));
  for (const k of ["initial", "iterations", "seed", "nodes", "points", "fine_points", "margin_m", "patience", "tolerance_s"]) {
    const v = num(k);
    if (v !== undefined) options[k] = v;
  }
  if (form.lap.value) options.lap = form.lap.value;
  options.containment = form.containment.checked;
  const custom = { name: form.v_name.value || "custom" };
  for (const k of VEHICLE_FIELDS.slice(1)) {
    if (num(`v_${k}`) !== undefined) custom[k] = num(`v_${k}`);
  }
  const vehicle = $("#vehicle-select").value || custom;
  const track = state.uploadedTrack || $("#track-select").value;
  const methods = form.method.value.split(",");
  const acquisitions = form.acquisition.value.split(",");
  const trials = num("trials") ?? 1;
  if (methods.length === 1 && acquisitions.length === 1 && trials === 1) {
    return { track, vehicle, options: { ...options, method: methods[0], acquisition: acquisitions[0] } };
  }
  const arms = [];
  for (const method of methods) {
    for (const acquisition of acquisitions) {
      // An acquisition changes only bo: other methods get one arm each.
      if (method !== "bo" && acquisition !== acquisitions[0]) continue;
      const name = method === "bo" ? (methods.length > 1 ? `bo-${acquisition}` : acquisition) : method;
      arms.push({ name, options: method === "bo" ? { method, acquisition } : { method } });
    }
  }
  return { track, vehicle, options: { ...options, trials }, arms };
}

async function submit(ev) {
  ev.preventDefault();
  if (state.uploadRejected) return;
  showError(null);
  $("#submit").disabled = true;
  const uploaded = Boolean(state.uploadedTrack);
  try {
    const r = await api("/v1/jobs", {
      method: "POST", body: JSON.stringify(formBody()),
      headers: { "Content-Type": "application/json", Accept: "application/json" },
    });
    const id = (await r.json()).id;
    await refreshJobs();
    openJob(id);
  } catch (e) {
    showError(e);
    // The server refused the uploaded track: never fall back to the picker's.
    if (uploaded && e.field && e.field.startsWith("track")) rejectUpload(e.message);
  } finally {
    updateSubmit();
  }
}

// ---------- the job list ----------

function methodOf(j) {
  const s = j.summary || {};
  if (s.arms) return `compare ${s.arms.join(", ")} ×${s.trials}`;
  return s.method === "bo" ? `bo (${s.acquisition || "ei"})` : (s.method || "auto");
}

async function refreshJobs() {
  try {
    const list = await getJson("/v1/jobs?limit=50");
    for (const j of list.jobs) state.jobs.set(j.id, j);
    const rows = list.jobs.map((j) => {
      const best = j.progress.best_lap_time_s;
      const sel = state.job && state.job.id === j.id ? "selected" : "";
      const margin = j.summary?.margin_m;
      return `<tr data-id="${j.id}" class="${sel}"><td><input type="checkbox" aria-label="compare" data-compare="${j.id}" ${state.compare.has(j.id) ? "checked" : ""}></td>`
        + `<td title="${j.id}"><code>${j.id.slice(0, 8)}</code></td><td>${j.track}</td><td>${j.vehicle}</td><td>${methodOf(j)}</td>`
        + `<td>${margin == null ? "–" : margin.toFixed(2)}</td><td class="status-${j.status}">${j.status}</td>`
        + `<td>${j.progress.evaluations}/${j.progress.total}</td><td>${best == null ? "–" : best.toFixed(3)}</td></tr>`;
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

// The views are exclusive; each one's permalink goes into the address bar.
function showView(name, query) {
  for (const v of ["job-view", "compare-view", "lines-view"]) $(`#${v}`).hidden = v !== name;
  if (query !== undefined) history.replaceState(null, "", query ? `?${query}` : location.pathname);
}
// ---------- one job ----------

const JOB_VIEWS = ["#track-view", "#iterations-view", "#convergence-view", "#speed-view", "#gg-view"];

async function openJob(id) {
  if (state.stream) state.stream.abort();
  Object.assign(state, { job: null, evaluations: [], geometry: null, raceline: null, zoom: d3.zoomIdentity });
  showView("job-view", `job=${id}`);
  const view = $("#job-view");
  delete view.dataset.drawn;
  for (const v of JOB_VIEWS) $(v).innerHTML = "";
  $("#convergence-view").dataset.points = "0";
  $("#iterations-section").hidden = false;
  $("#search-summary").hidden = true;
  document.querySelectorAll("#numbers dd").forEach((d) => { d.textContent = "–"; delete d.dataset.value; });
  $("#download-json").disabled = $("#download-csv").disabled = $("#download-f1tenth").disabled = true;
  $("#svg-links").innerHTML = "";
  try {
    state.job = await getJson(`/v1/jobs/${id}`);
    if (state.job.comparison) { openComparison(state.job); return; }
    showJobHeader();
    state.geometry = await getJson(`/v1/jobs/${id}/geometry`);
    drawTrack();
    followEvents(id);
  } catch (e) {
    showError(e);
  }
  refreshJobs();
}

function methodLabel(o) {
  const m = o?.method || "auto";
  return m === "bo" ? `bo (${o.acquisition || "ei"})` : m;
}

function showJobHeader() {
  const j = state.job;
  $("#job-title").textContent = `${j.track} · ${j.vehicle} · ${methodLabel(j.options)}`;
  $("#job-status").innerHTML = `job <code>${j.id}</code>: <span class="status-${j.status}">${j.status}</span>, ${j.progress.evaluations}/${j.progress.total} evaluations`
    + (j.error ? `, ${j.error.code}: ${j.error.message}` : "");
  $("#job-view").dataset.status = j.status;
}

// Reads an event stream through fetch (EventSource cannot send a token);
// reconnects with Last-Event-ID until the final event arrives.
async function followEvents(id, onEvent = onEvaluation, onFinal = onEnd) {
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
          const ev = { event: "message", data: [], id: null };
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
          if (ev.event === "evaluation") onEvent(data);
          else { ended = true; await onFinal(id); }
        }
      }
    } catch (e) {
      if (controller.signal.aborted) return;
      showError(e);
      await new Promise((res) => setTimeout(res, 3000));
    }
  }
  if (!ended && !controller.signal.aborted) await onFinal(id);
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
    showSearch(state.job.result.search);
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
  const method = methodLabel(r.options);
  set("method", method, `${method}, ${r.options.lap}`);
  set("evaluations", j.progress.evaluations, String(j.progress.evaluations));
  set("wall_time_s", r.wall_time_s, fmt(r.wall_time_s, 2));
  $("#download-json").disabled = $("#download-csv").disabled = $("#download-f1tenth").disabled = false;
  $("#svg-links").innerHTML = Object.entries(state.geometry.links.plots)
    .map(([name, href]) => `<a href="${href}" target="_blank" rel="noopener" data-plot="${name}">${name}.svg</a>`).join(" ");
}

// A multi-start search's summary (`result.search`, where the run has one):
// how many starts, their spread, the winner.
function showSearch(search) {
  const el = $("#search-summary");
  const starts = search?.starts;
  if (!Array.isArray(starts) || !starts.length) { el.hidden = true; return; }
  const laps = starts.map((s) => s.lap_time_s).filter(Number.isFinite);
  const winner = typeof search.winner === "object" && search.winner ? search.winner.label : search.winner;
  const spread = laps.length ? `${fmt(d3.min(laps), 3)} to ${fmt(d3.max(laps), 3)} s (spread ${fmt(d3.max(laps) - d3.min(laps), 3)} s)` : "no lap times";
  el.innerHTML = `Search: ${starts.length} starts, ${spread}; winner <b>${winner ?? "?"}</b>. `
    + starts.map((s) => `${s.label}: ${fmt(s.lap_time_s, 3)}`).join(", ");
  el.dataset.starts = String(starts.length);
  el.hidden = false;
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

// The width a figure gets: its box's, never wider than the page (390 px phones).
function width(el) {
  const w = el.clientWidth || el.parentElement?.clientWidth || 800;
  return Math.max(240, Math.min(1000, w));
}

function svgEl(tag, attrs) {
  const el = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, v);
  return el;
}

// The track surface between the two edges: one path with both rings, even-odd.
// Clipped to the frame, as the other marks (`clip: true`), for zooming in.
let clipIds = 0;
function trackSurface(g) {
  return (index, scales, values, dim) => {
    const id = `raceline-frame-${++clipIds}`;
    const clip = svgEl("clipPath", { id });
    clip.append(svgEl("rect", { x: dim.marginLeft, y: dim.marginTop, width: dim.width - dim.marginLeft - dim.marginRight, height: dim.height - dim.marginTop - dim.marginBottom }));
    const ring = (pts) => "M" + pts.map((p) => `${scales.x(p[0])},${scales.y(p[1])}`).join("L") + "Z";
    const group = svgEl("g", { "clip-path": `url(#${id})` });
    group.append(clip, svgEl("path", { d: ring(g.left_edge) + ring(g.right_edge), fill: "#d6d6d6", "fill-rule": "evenodd", "aria-label": "track surface" }));
    return group;
  };
}

const closed = (pts) => pts.concat([pts[0]]);

// Domains with one metre the same length on both axes, zoomed by `t`. The
// zoom's transform is in the coordinates of the element it listens on;
// `offset` is where the plot's own SVG sits in that element (below the
// colour legend), so that the point under the pointer stays put.
function trackFrame(g, w, t, offset = [0, 0, 1]) {
  const m = { top: 20, right: 20, bottom: 40, left: 60 };
  const pts = g.left_edge.concat(g.right_edge);
  const [x0, x1] = d3.extent(pts, (p) => p[0]), [y0, y1] = d3.extent(pts, (p) => p[1]);
  const pw = w - m.left - m.right;
  const ph = Math.max(Math.min(260, 0.9 * pw), Math.min(620, pw * (y1 - y0) / (x1 - x0)));
  const per = Math.max((x1 - x0) / pw, (y1 - y0) / ph) * 1.04;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  // The plot's pixels in the element's: offset, and the scale CSS gives the SVG.
  const [ox, oy, k] = offset;
  const sx = d3.scaleLinear([cx - per * pw / 2, cx + per * pw / 2], [ox + k * m.left, ox + k * (m.left + pw)]);
  const sy = d3.scaleLinear([cy - per * ph / 2, cy + per * ph / 2], [oy + k * (m.top + ph), oy + k * m.top]);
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

// Stroke width of a line on the track: half the track's mean width on
// screen, 1.5 to 5 px (inside the drawn track of a 5 km circuit).
function lineWidth(g, f) {
  const pxPerM = (f.width - f.m.left - f.m.right) / (f.x[1] - f.x[0]);
  const meanWidth = d3.mean(g.left_edge, (l, i) => Math.hypot(l[0] - g.right_edge[i][0], l[1] - g.right_edge[i][1]));
  return Math.max(1.5, Math.min(5, 0.5 * meanWidth * pxPerM));
}


function drawTrack() {
  const el = $("#track-view"), g = state.geometry;
  if (!g) return;
  const f = trackFrame(g, width(el), state.zoom, state.trackOffset || [0, 0, 1]);
  const marks = baseTrackMarks(g);
  const line = state.raceline;
  if (line) {
    const pts = line.mode === "flying" ? closed(line.points) : line.points;
    marks.push(Plot.line(pts, { x: "x_m", y: "y_m", z: null, stroke: "speed_mps", strokeWidth: lineWidth(g, f), clip: true, className: "racing-line" }));
  }
  marks.push(...startMarks(g));
  const plot = Plot.plot({
    width: f.width, height: f.height, marginTop: f.m.top, marginRight: f.m.right, marginBottom: f.m.bottom, marginLeft: f.m.left,
    x: { domain: f.x, label: "x (m)" }, y: { domain: f.y, label: "y (m)" },
    color: line ? { type: "linear", scheme: "viridis", label: "speed (m/s)", legend: true, width: Math.min(320, f.width - 20) } : undefined,
    marks,
  });
  el.replaceChildren(plot);
  el.dataset.points = line ? String(line.points.length) : "0";
  // Where the plot's SVG sits in the element the zoom listens on.
  const svg = plot.tagName.toLowerCase() === "svg" ? plot : plot.querySelector(":scope > svg:last-of-type");
  const a = el.getBoundingClientRect(), b = svg.getBoundingClientRect();
  state.trackScales = { x: plot.scale("x"), y: plot.scale("y"), svg, width: f.width };
  if (!b.width) return; // not displayed: nothing to measure
  const offset = [b.left - a.left - el.clientLeft, b.top - a.top - el.clientTop, b.width / f.width];
  if (!state.trackOffset || offset.some((v, i) => Math.abs(v - state.trackOffset[i]) > 1e-3)) {
    const scaled = state.trackOffset && Math.abs(offset[2] - state.trackOffset[2]) > 1e-3;
    state.trackOffset = offset;
    if (scaled || state.zoom.k !== 1 || state.zoom.x !== 0 || state.zoom.y !== 0) drawTrack();
  }
}

function setupZoom() {
  const el = $("#track-view");
  let pending = false;
  const zoom = d3.zoom().scaleExtent([1, 80]).on("zoom", (e) => {
    state.zoom = e.transform;
    if (!pending) { pending = true; requestAnimationFrame(() => { pending = false; drawTrack(); el.dataset.zoomDrawn = String(Number(el.dataset.zoomDrawn || 0) + 1); }); }
  });
  d3.select(el).call(zoom).on("dblclick.zoom", null);
  // Redrawn when its width changes (a scroll bar, a rotated phone), so
  // that the drawn plot is always the one the zoom's pointer refers to.
  new ResizeObserver(() => {
    if (el.clientWidth && state.geometry && state.trackScales && Math.abs(width(el) - state.trackScales.width) > 0.5) drawTrack();
  }).observe(el);
  state.resetZoom = () => d3.select(el).call(zoom.transform, d3.zoomIdentity);
  $("#reset-zoom").addEventListener("click", state.resetZoom);
}

function drawIterations() {
  const el = $("#iterations-view"), g = state.geometry;
  if (!g.iterations.length) {
    // An offset-line method has no node markers: the paper's figure does not apply.
    $("#iterations-section").hidden = true;
    el.dataset.lines = "0";
    return;
  }
  $("#iterations-section").hidden = false;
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

// What the x axis of a run's convergence holds, by method.
function convergenceCaption(o) {
  const method = o?.method || "auto";
  const lap = o?.lap || (method === "bo" ? "standing" : "flying");
  const initial = o?.initial ?? state.defaults?.methods?.bo?.initial ?? 10;
  if (method === "bo") return { text: `Dots: each candidate's lap time; line: the best so far. Dashed: the end of the ${initial} random initial lines.`, initial };
  if (method === "auto" && lap === "standing") return { text: `auto on a standing start: the paper's search (${initial} random initial lines, dashed, then its candidates), then the descent on offset lines from its best line.`, initial };
  return { text: `${method}: each evaluation is a step of the descent on offset lines (its start, the minimum-curvature solves, then L-BFGS); no random initial lines.`, initial: null };
}

function drawConvergence() {
  const el = $("#convergence-view");
  const evs = state.evaluations;
  const o = state.job?.result?.options || state.job?.options;
  const cap = convergenceCaption(o);
  $("#convergence-caption").textContent = cap.text;
  const timed = evs.filter((e) => e.lap_time_s != null).map((e) => ({ evaluation: e.index + 1, lap: e.lap_time_s, inside: e.status === "ok" ? "inside the edges" : "outside / not counted" }));
  const best = evs.filter((e) => e.best_lap_time_s != null).map((e) => ({ evaluation: e.index + 1, best: e.best_lap_time_s }));
  const total = Math.max(state.job?.progress?.total ?? 0, evs.length);
  const plot = Plot.plot({
    width: width(el), height: 340, marginLeft: 60,
    x: { domain: [0.5, total + 0.5], label: "evaluation (initial ones included)" },
    y: { label: "lap time (s)", grid: true, nice: true },
    color: { domain: ["inside the edges", "outside / not counted"], range: ["#1f77b4", "#d62728"], legend: true },
    marks: [
      ...(cap.initial != null && cap.initial < total ? [Plot.ruleX([cap.initial + 0.5], { stroke: "#999", strokeDasharray: "4 3" })] : []),
      Plot.dot(timed, { x: "evaluation", y: "lap", stroke: "inside", fill: (d) => (d.inside === "inside the edges" ? "#1f77b4" : "none"), r: 2.5, className: "evaluations" }),
      Plot.line(best, { x: "evaluation", y: "best", stroke: "#111", strokeWidth: 2, curve: "step-after", className: "best-so-far" }),
      Plot.tip(best, Plot.pointerX({ x: "evaluation", y: "best", title: (d) => `evaluation ${d.evaluation}: best ${d.best.toFixed(4)} s` })),
    ],
  });
  el.replaceChildren(plot);
  el.dataset.points = String(evs.length);
  el.dataset.timed = String(timed.length);
}

// The limits of the speed program and their colours.
const LIMITS = ["grip", "diamond", "traction", "drive", "power", "brake", "top_speed", "none"];
const LIMIT_COLOURS = ["#9ecae1", "#6baed6", "#fdd0a2", "#fdae6b", "#bcbddc", "#fcbba1", "#c7e9c0", "#eeeeee"];

// Runs of points held by one limit: [{x1, x2, limit}] in metres.
function limitRuns(pts, end) {
  const runs = [];
  for (let i = 0; i < pts.length; i++) {
    const l = pts[i].active_limit || "none";
    const x2 = i + 1 < pts.length ? pts[i + 1].s_m : end;
    if (runs.length && runs[runs.length - 1].limit === l) runs[runs.length - 1].x2 = x2;
    else runs.push({ x1: pts[i].s_m, x2, limit: l });
  }
  return runs;
}

function drawSpeed() {
  const el = $("#speed-view"), line = state.raceline, pts = line.points;
  const end = line.length_m || pts[pts.length - 1].s_m;
  const acc = pts.flatMap((p) => [{ s: p.s_m, a: p.accel_long_mps2, k: "longitudinal" }, { s: p.s_m, a: p.accel_lat_mps2, k: "lateral (+ left)" }]);
  const w = width(el);
  const runs = limitRuns(pts, end);
  const top = d3.max(pts, (p) => p.speed_mps) * 1.05;
  // Where braking zones start, as the server finds them (geometry.braking_points).
  const brakes = (state.geometry.braking_points ?? []).map((b) => pts[b.index]).filter(Boolean);
  const present = LIMITS.filter((l) => runs.some((r) => r.limit === l));
  const speed = Plot.plot({ width: w, height: 260, marginLeft: 60, x: { label: "distance (m)", domain: [0, end] }, y: { label: "speed (m/s)", grid: true, domain: [0, top] },
    color: { type: "ordinal", domain: present, range: present.map((l) => LIMIT_COLOURS[LIMITS.indexOf(l)]), legend: true, label: "active limit" },
    marks: [
      Plot.rect(runs, { x1: "x1", x2: "x2", y1: 0, y2: top, fill: "limit", className: "limit-bands" }),
      Plot.lineY(pts, { x: "s_m", y: "speed_mps", stroke: "#1f4e9c", strokeWidth: 1.5 }),
      Plot.dot(brakes, { x: "s_m", y: "speed_mps", symbol: "triangle", rotate: 180, r: 5, fill: "#b42318", className: "braking-points" }),
      Plot.ruleY([0]),
    ] });
  const accel = Plot.plot({ width: w, height: 240, marginLeft: 60, x: { label: "distance (m)", domain: [0, end] }, y: { label: "acceleration (m/s²)", grid: true },
    color: { legend: true, domain: ["longitudinal", "lateral (+ left)"], range: ["#d62728", "#2ca02c"] },
    marks: [Plot.line(acc, { x: "s", y: "a", z: "k", stroke: "k", strokeWidth: 1.2 }), Plot.ruleY([0])] });
  el.replaceChildren(speed, accel);
  // Is the swing of a_long in corners the model or noise? It is the speed's
  // own: a_long agrees with (v_{j+1}^2 - v_j^2) / (2 ds) of the plotted
  // speeds, and in a corner the car rides the grip limit of the line's
  // curvature, which ripples along a line.
  const seg = d3.range(pts.length - 1).map((j) => (pts[j + 1].speed_mps ** 2 - pts[j].speed_mps ** 2) / (2 * Math.max(1e-9, pts[j + 1].s_m - pts[j].s_m)));
  const kin = pts.map((_, j) => (j === 0 ? seg[0] : j === pts.length - 1 ? seg[j - 1] : 0.5 * (seg[j - 1] + seg[j])));
  const worst = d3.max(pts.slice(1, -1), (p, j) => Math.abs(p.accel_long_mps2 - kin[j + 1])) ?? 0;
  $("#speed-caption").textContent = `The longitudinal acceleration is the speed program's: it matches (v²ⱼ₊₁ − v²ⱼ) / 2Δs of the speeds above to ${worst.toFixed(2)} m/s², so its swings are the speed's, not noise of how it is derived. In a corner held by grip the car runs at v²|κ| = the lateral limit: where the line's curvature κ ripples, the speed and a_long ripple with it (the model's answer to this line).`;
  el.dataset.accelAgreement = String(worst);
  el.dataset.points = String(pts.length);
  el.dataset.limitBands = String(runs.length);
  el.dataset.brakingPoints = String(brakes.length);
}

function drawGG() {
  const el = $("#gg-view"), pts = state.raceline.points, g = state.geometry, v = g.vehicle;
  const envelopes = g.gg?.envelopes ?? [];
  const [lo, hi] = g.gg?.speed_range_mps ?? d3.extent(pts, (p) => p.speed_mps);
  const mug = v.mu * v.g;
  const env = envelopes.flatMap((e) => e.points.map((p) => ({ x: p[0], y: p[1], speed: e.speed_mps })));
  const reach = 1.08 * Math.max(mug, d3.max(pts, (p) => Math.max(Math.abs(p.accel_lat_mps2), Math.abs(p.accel_long_mps2))), d3.max(env, (p) => Math.max(Math.abs(p.x), Math.abs(p.y))) ?? 0);
  const circle = d3.range(181).map((i) => { const a = (2 * Math.PI * i) / 180; return { x: mug * Math.cos(a), y: mug * Math.sin(a) }; });
  const side = Math.min(560, width(el));
  const plot = Plot.plot({
    width: side, height: side, marginLeft: 60,
    x: { domain: [-reach, reach], label: "lateral acceleration (m/s², + left)" }, y: { domain: [-reach, reach], label: "longitudinal acceleration (m/s²)" },
    color: { type: "linear", scheme: "viridis", domain: [lo, hi], label: "speed (m/s)", legend: true, width: Math.min(320, side - 20) },
    grid: true,
    marks: [
      Plot.line(circle, { x: "x", y: "y", stroke: "#999", strokeDasharray: "2 3", className: "mu-g-circle" }),
      Plot.text([{ x: 0, y: -mug }], { x: "x", y: "y", text: () => `μg = ${mug.toFixed(2)} m/s² (at rest, no downforce)`, dy: 10, fill: "#777" }),
      Plot.line(env, { x: "x", y: "y", z: "speed", stroke: "speed", strokeWidth: 1.8, className: "gg-envelope" }),
      Plot.dot(pts, { x: "accel_lat_mps2", y: "accel_long_mps2", r: 1.8, fill: "speed_mps", fillOpacity: 0.75, className: "gg-points" }),
    ],
  });
  const note = document.createElement("p");
  note.className = "caption";
  note.textContent = envelopes.length
    ? `The car's limit at ${envelopes.map((e) => e.speed_mps.toFixed(1)).join(", ")} m/s (the colour of its speed).`
    : "No envelope: the job has no line yet.";
  el.replaceChildren(note, plot);
  el.dataset.points = String(pts.length);
  el.dataset.envelopes = String(envelopes.length);
  el.dataset.envelopeReach = String(d3.max(env, (p) => Math.abs(p.x)) ?? 0);
  el.dataset.muG = String(mug);
}
// ---------- a comparison job: per arm its band, best line and numbers ----------

const ARM_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];

function armNames(job) {
  return (job.comparison?.arms || []).map((a, i) => a.name || Object.values(a.options || {}).join("_") || `arm ${i + 1}`);
}

async function openComparison(job) {
  showView("compare-view", `job=${job.id}`);
  const view = $("#compare-view");
  delete view.dataset.drawn;
  $("#bands-view").replaceChildren();
  delete $("#bands-view").dataset.arms;
  $("#bands-table tbody").innerHTML = "";
  $("#arm-lines-section").hidden = true;
  const names = armNames(job);
  const trials = job.comparison?.trials ?? 1;
  $("#compare-title").textContent = `${job.track} · ${job.vehicle} · ${names.join(" vs ")} over ${trials} seed${trials === 1 ? "" : "s"}`;
  // Until it ends: its progress.
  while (job.status === "queued" || job.status === "running") {
    $("#compare-status").innerHTML = `comparison job <code>${job.id}</code>: <span class="status-${job.status}">${job.status}</span>, ${job.progress.evaluations}/${job.progress.total} evaluations of ${names.length} arms × ${trials} seeds`;
    await new Promise((res) => setTimeout(res, 1000));
    if (!$("#job-view").hidden || $("#compare-view").hidden) return;
    job = await getJson(`/v1/jobs/${job.id}`);
  }
  state.job = job;
  $("#compare-status").innerHTML = `comparison job <code>${job.id}</code>: <span class="status-${job.status}">${job.status}</span>, ${job.progress.evaluations} evaluations`
    + (job.error ? `; ${job.error.code}: ${job.error.message}` : "");
  if (!job.result) {
    $("#bands-view").innerHTML = `<p class="note">No arm produced a line (${job.status}${job.error ? `: ${job.error.message}` : ""}), so there is nothing to draw.</p>`;
    $("#bands-view").dataset.arms = "0";
    view.dataset.drawn = "true";
    return;
  }
  try {
    const [report, arms, geometry] = await Promise.all([
      getJson(`/v1/jobs/${job.id}/comparison`), getJson(`/v1/jobs/${job.id}/arms`), getJson(`/v1/jobs/${job.id}/geometry`),
    ]);
    drawBands(report);
    const rows = arms.arms.map((a, i) => {
      const band = report.bands[i] || {};
      const failed = band.failures?.length ? ` (${band.failures.length} failed)` : "";
      return `<tr data-arm="${a.name}"><td><span class="swatch" style="background:${ARM_COLOURS[i % ARM_COLOURS.length]}"></span>${a.name}</td><td>${a.trials}${failed}</td>`
        + `<td>${fmt(a.final_mean_s, 4)}</td><td>±${fmt(a.final_ci95_s, 4)}</td><td>${fmt(a.best.lap_time_s, 4)}</td><td>${a.best.seed ?? "–"}</td><td>${fmt(a.best.min_edge_distance_m, 3)}</td></tr>`;
    });
    $("#bands-table tbody").innerHTML = rows.join("");
    const lines = await Promise.all(arms.arms.map((a) => getJson(a.links.raceline).catch(() => null)));
    drawArmLines(geometry, arms.arms, lines);
    const svg = report.links?.convergence;
    $("#compare-status").insertAdjacentHTML("beforeend", svg ? ` · <a href="${svg}" target="_blank" rel="noopener">convergence.svg</a>` : "");
  } catch (e) { showError(e); }
  view.dataset.drawn = "true";
}

// Whole-number ticks for an axis of evaluations.
function evaluationTicks(rows) {
  const [lo, hi] = d3.extent(rows, (r) => r.evaluation);
  const step = Math.max(1, Math.ceil((hi - lo) / 10));
  return d3.range(Math.ceil(lo), hi + 1, step);
}

// Mean best lap ({arm, evaluation, mean, lower, upper} rows) against
// evaluations with its 95 % band: one band and one mean per arm.
function bandsPlot(el, rows, names) {
  return Plot.plot({
    width: width(el), height: 380, marginLeft: 60,
    x: { label: "evaluation (initial ones included)", ticks: evaluationTicks(rows), tickFormat: "d" }, y: { label: "best lap time (s)", grid: true },
    color: { type: "ordinal", domain: names, range: ARM_COLOURS, legend: true },
    marks: [
      Plot.areaY(rows, { x: "evaluation", y1: "lower", y2: "upper", z: "arm", fill: "arm", fillOpacity: 0.2, className: "arm-bands" }),
      Plot.line(rows, { x: "evaluation", y: "mean", z: "arm", stroke: "arm", strokeWidth: 2, className: "arm-means" }),
    ],
  });
}

// Per arm the mean best lap against evaluations and its 95 % band, at the
// x of the server's plot: the arm's initial candidates plus i evaluations.
function drawBands(report) {
  const el = $("#bands-view");
  const names = report.bands.map((b) => b.arm);
  const rows = report.bands.flatMap((b) => b.mean.map((m, i) => ({ arm: b.arm, evaluation: b.options.initial + i, mean: m, lower: b.lower[i], upper: b.upper[i] }))
    .filter((d) => d.mean != null));
  if (!rows.length) {
    el.innerHTML = `<p class="note">No arm has a feasible line in every run yet: no band to draw.</p>`;
    el.dataset.arms = "0";
    return;
  }
  el.replaceChildren(bandsPlot(el, rows, names));
  el.dataset.arms = String(new Set(rows.map((r) => r.arm)).size);
}

function drawArmLines(g, arms, lines) {
  const el = $("#arm-lines-view");
  const f = trackFrame(g, width(el), d3.zoomIdentity);
  const marks = baseTrackMarks(g);
  const names = arms.map((a) => a.name);
  lines.forEach((line, i) => {
    if (!line) return;
    const pts = (line.mode === "flying" ? closed(line.points) : line.points).map((p) => ({ x: p.x_m, y: p.y_m, arm: names[i] }));
    marks.push(Plot.line(pts, { x: "x", y: "y", stroke: "arm", strokeWidth: 1.6, className: "arm-line" }));
  });
  marks.push(...startMarks(g));
  el.replaceChildren(Plot.plot({
    width: f.width, height: f.height, marginTop: f.m.top, marginRight: f.m.right, marginBottom: f.m.bottom, marginLeft: f.m.left,
    x: { domain: f.x, label: "x (m)" }, y: { domain: f.y, label: "y (m)" },
    color: { type: "ordinal", domain: names, range: ARM_COLOURS, legend: true },
    marks,
  }));
  el.dataset.lines = String(lines.filter(Boolean).length);
  $("#arm-lines-section").hidden = false;
}

// ---------- checked jobs ----------

function whyNot(text) {
  $("#compare-why").textContent = text;
  $("#compare-why").dataset.refused = text ? "true" : "false";
}

// Two checked jobs on one track: their lines compared. More: the mean best
// lap per method over them, only when they share track and vehicle.
async function openChecked() {
  const jobs = [...state.compare].map((id) => state.jobs.get(id)).filter(Boolean);
  if (jobs.length < 2) { whyNot("Check two finished jobs to compare their lines, or more of one track and car for bands."); return; }
  const list = (xs) => [...new Set(xs)].join(", ");
  const tracks = new Set(jobs.map((j) => j.track)), vehicles = new Set(jobs.map((j) => j.vehicle));
  if (tracks.size > 1) { whyNot(`Not compared: the checked jobs are on different tracks (${list(jobs.map((j) => j.track))}); lines and lap times compare only on one track.`); return; }
  const unfinished = jobs.filter((j) => j.status !== "done");
  if (unfinished.length) { whyNot(`Not compared: ${unfinished.map((j) => `${j.id.slice(0, 8)} is ${j.status}`).join(", ")}; only finished jobs have lines.`); return; }
  if (jobs.length === 2) { whyNot(""); openLines(jobs[0].id, jobs[1].id); return; }
  if (vehicles.size > 1) { whyNot(`Not compared: the checked jobs drive different cars (${list(jobs.map((j) => j.vehicle))}); bands of lap times compare one car. Check two to compare their lines.`); return; }
  if (jobs.some((j) => j.summary?.arms)) { whyNot("Not compared: a comparison job is checked; open it to see its arms."); return; }
  whyNot("");
  await openPooled(jobs);
}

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

// Finished single runs of one track and car, pooled by method.
async function openPooled(jobs) {
  if (state.stream) state.stream.abort();
  showView("compare-view", "");
  $("#compare-title").textContent = `${jobs[0].track} · ${jobs[0].vehicle} · ${jobs.length} checked runs by method`;
  $("#arm-lines-section").hidden = true;
  try {
    const groups = d3.group(jobs, methodOf);
    const rows = [], bands = [];
    for (const [method, js] of groups) {
      const curves = await Promise.all(js.map((j) => allEvaluations(j.id)));
      const n = d3.max(curves, (c) => c.length);
      for (let i = 0; i < n; i++) {
        const xs = curves.map((c) => c[Math.min(i, c.length - 1)]?.best_lap_time_s).filter((x) => x != null);
        if (xs.length === curves.length) {
          const [m, h] = meanCi95(xs);
          bands.push({ arm: method, evaluation: i + 1, mean: m, lower: m - h, upper: m + h });
        }
      }
      const [m, h] = meanCi95(js.map((j) => j.progress.best_lap_time_s));
      rows.push(`<tr><td>${method}</td><td>${js.length}</td><td>${fmt(m, 4)}</td><td>±${fmt(h, 4)}</td><td>${fmt(d3.min(js, (j) => j.progress.best_lap_time_s), 4)}</td><td>–</td><td>–</td></tr>`);
    }
    const el = $("#bands-view");
    const names = [...groups.keys()];
    el.replaceChildren(bandsPlot(el, bands, names));
    el.dataset.arms = String(groups.size);
    $("#bands-table tbody").innerHTML = rows.join("");
    $("#compare-status").textContent = `${jobs.length} runs, ${groups.size} methods (each band: the runs of one method; a run is never joined to another)`;
  } catch (e) { showError(e); }
  $("#compare-view").dataset.drawn = "true";
}

// ---------- two lines ----------

async function openLines(a, b, sectors = "") {
  if (state.stream) state.stream.abort();
  const q = `a=${a}&b=${b}${sectors ? `&sectors=${encodeURIComponent(sectors)}` : ""}`;
  showView("lines-view", q);
  const view = $("#lines-view");
  delete view.dataset.drawn;
  $("#sectors").value = sectors;
  try {
    const [c, g] = await Promise.all([getJson(`/v1/compare?${q}`), getJson(`/v1/jobs/${a}/geometry`)]);
    state.lines = c;
    const label = (s, k) => `${k} ${s.id.slice(0, 8)} ${s.method === "bo" ? `bo (${s.acquisition})` : s.method}, ${s.vehicle}: ${s.lap_time_s.toFixed(3)} s`;
    const names = [label(c.a, "a"), label(c.b, "b")];
    $("#lines-title").textContent = `${c.track}: two lines compared`;
    const d = c.lap_time_b_s - c.lap_time_a_s;
    $("#lines-status").textContent = `${names[0]}; ${names[1]}; b ${d >= 0 ? "slower" : "faster"} by ${Math.abs(d).toFixed(3)} s over the lap.`;
    $("#lines-svg").innerHTML = `<a href="${c.links.svg}" target="_blank" rel="noopener">compare.svg</a>`;
    drawLinesTrack(g, c, names);
    drawDelta(c);
    $("#sectors-table tbody").innerHTML = c.sectors.map((s, i) => `<tr><td>S${i + 1}</td><td>${s.from_m.toFixed(1)}</td><td>${s.to_m.toFixed(1)}</td><td>${s.a_s.toFixed(3)}</td><td>${s.b_s.toFixed(3)}</td>`
      + `<td class="${s.delta_s > 0 ? "slower" : "faster"}">${s.delta_s >= 0 ? "+" : ""}${s.delta_s.toFixed(3)}</td></tr>`).join("");
    drawLinesSpeed(c, names);
    showError(null);
  } catch (e) { showError(e); }
  view.dataset.drawn = "true";
}

function drawLinesTrack(g, c, names) {
  const el = $("#lines-track-view");
  const f = trackFrame(g, width(el), d3.zoomIdentity);
  const close = (s) => (s.mode === "flying" ? closed(s.line) : s.line);
  const marks = [...baseTrackMarks(g),
    Plot.line(close(c.a).map((p) => ({ x: p[0], y: p[1], k: names[0] })), { x: "x", y: "y", stroke: "k", strokeWidth: 1.6, className: "line-a" }),
    Plot.line(close(c.b).map((p) => ({ x: p[0], y: p[1], k: names[1] })), { x: "x", y: "y", stroke: "k", strokeWidth: 1.6, strokeDasharray: "5 3", className: "line-b" }),
    ...startMarks(g)];
  el.replaceChildren(Plot.plot({
    width: f.width, height: f.height, marginTop: f.m.top, marginRight: f.m.right, marginBottom: f.m.bottom, marginLeft: f.m.left,
    x: { domain: f.x, label: "x (m)" }, y: { domain: f.y, label: "y (m)" },
    color: { type: "ordinal", domain: names, range: ["#1f77b4", "#d62728"], legend: true },
    marks,
  }));
}

function drawDelta(c) {
  const el = $("#delta-view");
  const pts = c.distance_m.map((s, i) => ({ s, d: c.delta_s[i] }));
  const bounds = c.sectors.slice(1).map((s) => s.from_m);
  const labels = c.sectors.map((s, i) => ({ s: (s.from_m + s.to_m) / 2, text: `S${i + 1} ${s.delta_s >= 0 ? "+" : ""}${s.delta_s.toFixed(3)} s` }));
  el.replaceChildren(Plot.plot({
    width: width(el), height: 280, marginLeft: 60,
    x: { label: "distance along the center line (m)", domain: [0, c.track_length_m] },
    y: { label: "delta b − a (s)", grid: true, nice: true },
    marks: [
      Plot.ruleY([0], { stroke: "#999" }),
      Plot.ruleX(bounds, { stroke: "#777", strokeDasharray: "4 3" }),
      Plot.areaY(pts, { x: "s", y: "d", fill: "#888", fillOpacity: 0.1 }),
      Plot.line(pts, { x: "s", y: "d", stroke: "#111", strokeWidth: 1.8, className: "delta-line" }),
      Plot.text(labels, { x: "s", frameAnchor: "top", dy: 6, text: "text", fill: "#333" }),
    ],
  }));
  el.dataset.points = String(pts.length);
  el.dataset.end = String(c.delta_s[c.delta_s.length - 1]);
}

function drawLinesSpeed(c, names) {
  const el = $("#lines-speed-view");
  const rows = c.distance_m.flatMap((s, i) => [{ s, v: c.speed_a_mps[i], k: names[0] }, { s, v: c.speed_b_mps[i], k: names[1] }]);
  el.replaceChildren(Plot.plot({
    width: width(el), height: 260, marginLeft: 60,
    x: { label: "distance along the center line (m)", domain: [0, c.track_length_m] }, y: { label: "speed (m/s)", grid: true },
    color: { type: "ordinal", domain: names, range: ["#1f77b4", "#d62728"], legend: true },
    marks: [Plot.line(rows, { x: "s", y: "v", z: "k", stroke: "k", strokeWidth: 1.4, className: "speed-traces" })],
  }));
}

// ---------- start ----------

async function start() {
  $("#token").value = sessionStorage.getItem("raceline-token") || "";
  $("#token").addEventListener("change", () => { sessionStorage.setItem("raceline-token", token()); init(); });
  $("#vehicle-select").addEventListener("change", fillVehicle);
  $("#track-file").addEventListener("change", readTrackFile);
  $("#clear-file").addEventListener("click", clearUpload);
  // Choosing a built-in track is picking again too.
  $("#track-select").addEventListener("change", () => { if (state.uploadRejected) clearUpload(); });
  $("#job-form").elements.method.addEventListener("change", showDefaults);
  $("#job-form").addEventListener("submit", submit);
  $("#jobs-table").addEventListener("click", onJobsClick);
  $("#refresh").addEventListener("click", refreshJobs);
  $("#compare").addEventListener("click", openChecked);
  $("#sectors-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    if (state.lines) openLines(state.lines.a.id, state.lines.b.id, $("#sectors").value.trim());
  });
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
  const q = new URLSearchParams(location.search);
  if (q.get("job")) openJob(q.get("job"));
  else if (q.get("a") && q.get("b")) openLines(q.get("a"), q.get("b"), q.get("sectors") || "");
  document.body.dataset.ready = "true";
}

start();
