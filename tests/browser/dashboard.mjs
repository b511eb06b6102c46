// Drives the dashboard of a running `raceline serve` in Debian's headless
// Chromium (playwright-core, no browser download) for tests/dashboard.rs:
// submits a job through the form, samples the convergence chart while the
// job runs, waits for the finished views, and prints what it saw as one JSON
// object on stdout. It asserts nothing itself: the Rust test compares what
// the page showed with the job's JSON from the API.
//
// usage: node dashboard.mjs URL OUT_DIR SCENARIO [TOKEN]
//   SCENARIO: ucb (UCB, f110, the form's defaults), circuit (Spielberg
//   uploaded as TUM CSV, method auto, a custom vehicle, margin 0.6 m), private (UCB, random
//   search, 3 + 5 evaluations, against a --private server with TOKEN),
//   trials (UCB, ei, nei and random, 2 seeds each, 3 + 5 evaluations: one
//   comparison job, its arms' bands, numbers and best lines), invalid
//   (`iterations` 20000: the error the server names is shown), gt (the gt
//   preset on an uploaded oval, 3 + 2 evaluations: the GG envelope, the speed
//   plot's limit bands and braking points, zoom anchored at the pointer,
//   then the same job at 390 px), lines (the jobs of RACELINE_LINES="a,b,c":
//   a and b on one track compared, a and c on two refused), upload (a
//   3-column CSV and a track the server refuses: neither submits)
import { chromium } from "playwright-core";
import { mkdirSync, mkdtempSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { fileURLToPath } from "node:url";

const [url, out, scenario, token] = process.argv.slice(2);
if (!url || !out || !scenario) {
  console.error("usage: node dashboard.mjs URL OUT_DIR SCENARIO [TOKEN]");
  process.exit(2);
}
mkdirSync(out, { recursive: true });
const executablePath = process.env.CHROMIUM || "/usr/bin/chromium";
// A fresh profile each run (playwright passes it as --user-data-dir).
const browser = await chromium.launchPersistentContext(mkdtempSync(join(tmpdir(), "raceline-chromium-")), {
  executablePath,
  headless: true,
  viewport: { width: 1500, height: 1000 },
  args: [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
  ],
});
const report = { scenario, console_errors: [], samples: [] };

const shown = (page, sel) => page.evaluate((s) => !document.querySelector(s).hidden, sel);
const errorShown = (page) => page.evaluate(() => (document.querySelector("#error").hidden ? null : document.querySelector("#error").textContent));
const jobsTotal = (page) => page.evaluate(async () => (await (await fetch("/v1/jobs")).json()).total);

// Two jobs of one track compared, and two of two tracks refused (the ids
// come from the Rust test).
async function linesScenario(page) {
  const [a, b, c] = (process.env.RACELINE_LINES || "").split(",");
  await page.waitForSelector(`input[data-compare="${c}"]`);
  await page.check(`input[data-compare="${a}"]`);
  await page.check(`input[data-compare="${c}"]`);
  await page.click("#compare");
  report.refused = await page.textContent("#compare-why");
  report.refused_view_shown = await shown(page, "#lines-view");
  await page.uncheck(`input[data-compare="${c}"]`);
  await page.check(`input[data-compare="${b}"]`);
  await page.click("#compare");
  await page.waitForSelector("#lines-view[data-drawn=true]", { timeout: 20000 });
  const read = () => page.evaluate(() => {
    const count = (sel) => document.querySelectorAll(sel).length;
    const delta = document.querySelector("#delta-view");
    return {
      search: location.search,
      title: document.querySelector("#lines-title").textContent,
      status: document.querySelector("#lines-status").textContent,
      delta_points: Number(delta.dataset.points),
      delta_end: Number(delta.dataset.end),
      delta_paths: count("#delta-view svg g.delta-line path"),
      line_paths: count("#lines-track-view svg g.line-a path") + count("#lines-track-view svg g.line-b path"),
      speed_paths: count("#lines-speed-view svg g.speed-traces path"),
      sectors: [...document.querySelectorAll("#sectors-table tbody tr")].map((tr) => [...tr.children].map((td) => td.textContent)),
      svg_link: document.querySelector("#lines-svg a")?.getAttribute("href") ?? null,
    };
  });
  report.lines = await read();
  await page.locator("#lines-view").screenshot({ path: join(out, "lines.png") });
  await page.fill("#sectors", "4,9.5");
  await page.click("#sectors-form button[type=submit]");
  await page.waitForFunction(() => document.querySelector("#sectors-table tbody tr td:nth-child(3)")?.textContent === "4.0");
  await page.waitForSelector("#lines-view[data-drawn=true]");
  report.user_sectors = (await read()).sectors;
  report.user_search = await page.evaluate(() => location.search);
}

// A 3-column CSV (refused by the page) and a track the server refuses:
// each clears the file and blocks Submit; nothing is submitted.
async function uploadScenario(page) {
  const dir = mkdtempSync(join(tmpdir(), "raceline-upload-"));
  const before = await jobsTotal(page);
  const three = join(dir, "three.csv");
  writeFileSync(three, "# x_m,y_m,w_tr_m\n0,0,2\n10,0,2\n10,10,2\n0,10,2\n");
  await page.setInputFiles("#track-file", three);
  await page.waitForFunction(() => window.dashboard.uploadRejected === true);
  const look = () => page.evaluate(() => ({
    file: document.querySelector("#track-file").value,
    files: document.querySelector("#track-file").files.length,
    submit_disabled: document.querySelector("#submit").disabled,
    info: document.querySelector("#track-file-info").textContent,
  }));
  report.client_refused = await look();
  await page.locator("#new-job").screenshot({ path: join(out, "upload-refused.png") });
  // Submitting anyway (Enter in a field submits the form): nothing is sent.
  await page.evaluate(() => document.querySelector("#job-form").requestSubmit());
  await page.waitForTimeout(400);
  report.client_refused.jobs_added = (await jobsTotal(page)) - before;
  // Four columns, but the widths are negative: the server refuses it.
  const negative = join(dir, "negative.csv");
  writeFileSync(negative, "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,-1,-1\n10,0,-1,-1\n10,10,-1,-1\n0,10,-1,-1\n");
  await page.setInputFiles("#track-file", negative);
  await page.waitForFunction(() => window.dashboard.uploadedTrack !== null);
  await page.click("#submit");
  await page.waitForFunction(() => window.dashboard.uploadRejected === true);
  report.server_refused = { ...(await look()), error: await errorShown(page) };
  await page.waitForTimeout(200);
  report.server_refused.jobs_added = (await jobsTotal(page)) - before;
  // Picking the built-in track again unblocks Submit.
  await page.selectOption("#track-select", "ETHZ");
  await page.selectOption("#track-select", "UCB");
  report.picked_again = await look();
}

// The point under the pointer before a wheel notch, and how far from the
// pointer it is drawn after it (px).
async function zoomDrift(page, notches) {
  const el = page.locator("#track-view");
  await el.scrollIntoViewIfNeeded();
  await page.waitForTimeout(200);
  // The pointer on the racing line, a third of the way round, once the
  // view has settled (the same place twice in a row).
  const onLine = () => page.evaluate(() => {
    const s = window.dashboard.trackScales, b = s.svg.getBoundingClientRect();
    const pts = window.dashboard.raceline.points, p = pts[Math.floor(pts.length / 3)];
    return [s.x.apply(p.x_m) + b.left, s.y.apply(p.y_m) + b.top];
  });
  let [px, py] = await onLine();
  for (let i = 0; i < 20; i++) {
    await page.waitForTimeout(100);
    const [qx, qy] = await onLine();
    if (Math.hypot(qx - px, qy - py) < 0.01) break;
    [px, py] = [qx, qy];
  }
  await page.mouse.move(px, py);
  await page.waitForTimeout(100);
  const drifts = [];
  for (let i = 0; i < notches; i++) {
    const under = await page.evaluate(([x, y]) => { const s = window.dashboard.trackScales, b = s.svg.getBoundingClientRect(); return [s.x.invert(x - b.left), s.y.invert(y - b.top)]; }, [px, py]);
    const drawn = await page.evaluate(() => Number(document.querySelector("#track-view").dataset.zoomDrawn || 0));
    await page.mouse.wheel(0, -120);
    await page.waitForFunction((n) => Number(document.querySelector("#track-view").dataset.zoomDrawn || 0) > n, drawn);
    const at = await page.evaluate(([x, y]) => { const s = window.dashboard.trackScales, b = s.svg.getBoundingClientRect(); return [s.x.apply(x) + b.left, s.y.apply(y) + b.top]; }, under);
    drifts.push(Math.hypot(at[0] - px, at[1] - py));
  }
  report.zoom_pointer = [px, py];
  return drifts;
}

try {
  const page = browser.pages()[0] || (await browser.newPage());
  page.on("console", (m) => { if (m.type() === "error") report.console_errors.push(m.text()); });
  page.on("pageerror", (e) => report.console_errors.push(`page error: ${e.message}`));
  if (token) await page.addInitScript((t) => sessionStorage.setItem("raceline-token", t), token);
  // RACELINE_WEB_DIR: the page from that folder instead of the binary's
  // copy, to try an edit of web/ without rebuilding the server.
  const web = process.env.RACELINE_WEB_DIR;
  if (web) {
    await page.route(/\/dashboard\/(app\.js|style\.css)$/, (r) => r.fulfill({ path: join(web, new URL(r.request().url()).pathname.split("/").pop()) }));
    await page.route((u) => u.pathname === "/", (r) => r.fulfill({ path: join(web, "index.html"), contentType: "text/html" }));
  }
  await page.goto(url);
  await page.waitForSelector("body[data-ready=true]", { timeout: 20000 });
  await page.waitForSelector("#track-select option[value=UCB]", { state: "attached" });
  if (scenario === "lines") { await linesScenario(page); throw { done: true }; }
  if (scenario === "upload") { await uploadScenario(page); throw { done: true }; }
  const form = page.locator("#job-form");
  if (scenario === "gt") {
    // An oval of 300 m straights and 80 m turns: fast enough for downforce
    // to matter, small enough to solve in a few seconds.
    const pts = [];
    for (let i = 0; i < 30; i++) pts.push([-150 + 10 * i, -80]);
    for (let i = 0; i < 24; i++) { const a = -Math.PI / 2 + Math.PI * i / 24; pts.push([150 + 80 * Math.cos(a), 80 * Math.sin(a)]); }
    for (let i = 0; i < 30; i++) pts.push([150 - 10 * i, 80]);
    for (let i = 0; i < 24; i++) { const a = Math.PI / 2 + Math.PI * i / 24; pts.push([-150 + 80 * Math.cos(a), 80 * Math.sin(a)]); }
    const oval = join(mkdtempSync(join(tmpdir(), "raceline-oval-")), "oval.csv");
    writeFileSync(oval, "# x_m,y_m,w_tr_right_m,w_tr_left_m\n" + pts.map(([x, y]) => `${x.toFixed(3)},${y.toFixed(3)},6,6`).join("\n") + "\n");
    await page.setInputFiles("#track-file", oval);
    await page.waitForFunction(() => window.dashboard.uploadedTrack !== null);
    await page.selectOption("#vehicle-select", "GT");
    await form.locator("select[name=method]").selectOption("bo");
    await form.locator("select[name=acquisition]").selectOption("random");
    for (const [k, v] of Object.entries({ initial: "3", iterations: "2", points: "60", fine_points: "200" })) {
      await form.locator(`input[name=${k}]`).fill(v);
    }
    report.placeholders = await page.evaluate(() => Object.fromEntries(["initial", "iterations", "seed", "points", "fine_points", "tolerance_s"].map((k) => [k, document.querySelector(`#job-form input[name=${k}]`).placeholder])));
  } else if (scenario === "circuit") {
    // Uploaded as the TUM CSV the built-in track comes from.
    await page.setInputFiles("#track-file", fileURLToPath(new URL("../../tracks/tumftm/Spielberg.csv", import.meta.url)));
    await page.waitForFunction(() => window.dashboard.uploadedTrack !== null);
    await page.selectOption("#vehicle-select", "");
    for (const [k, v] of Object.entries({ v_name: "gt", v_mass: "1250", v_lf: "1.4", v_lr: "1.6", v_mu: "1.0", v_g: "9.81" })) {
      await form.locator(`input[name=${k}]`).fill(v);
    }
    await form.locator("select[name=method]").selectOption("auto");
    await form.locator("input[name=margin_m]").fill("0.6");
  } else {
    await page.selectOption("#track-select", "UCB");
    await page.selectOption("#vehicle-select", "F110");
    // The paper's method on the paper's track (the form's default is auto),
    // with the paper's point car (margin 0, not the car's width).
    await form.locator("select[name=method]").selectOption("bo");
    await form.locator("input[name=margin_m]").fill("0");
    if (scenario === "private" || scenario === "trials") {
      await form.locator("select[name=acquisition]").selectOption(scenario === "trials" ? "ei,nei,random" : "random");
      await form.locator("input[name=initial]").fill("3");
      await form.locator("input[name=iterations]").fill("5");
    }
    if (scenario === "trials") {
      await form.locator("input[name=trials]").fill("2");
      await form.locator("input[name=fine_points]").fill("200");
    }
  }
  if (scenario === "invalid") {
    // A bad option: the server's 422 names the field, and the page shows it.
    // The form's own checks pass it (no maximum there); the server's do not.
    await form.locator("input[name=iterations]").fill("20000");
    await page.click("#submit");
    await page.waitForSelector("#error:not([hidden])");
    report.error_shown = await page.textContent("#error");
    report.jobs_listed = await page.locator("#jobs-table tbody tr").count();
    await page.screenshot({ path: join(out, "invalid.png") });
    throw { done: true };
  }
  await page.click("#submit");
  if (scenario === "trials") {
    await page.waitForSelector("#compare-view[data-drawn=true]", { timeout: 60000 });
    await page.locator("#compare-view").screenshot({ path: join(out, "trials-compare.png") });
    report.compare = await page.evaluate(() => ({
      job_id: window.dashboard.job?.id ?? null,
      search: location.search,
      title: document.querySelector("#compare-title").textContent,
      arms: Number(document.querySelector("#bands-view").dataset.arms),
      rows: [...document.querySelectorAll("#bands-table tbody tr")].map((tr) => [...tr.children].map((td) => td.textContent)),
      band_paths: document.querySelectorAll("#bands-view svg g.arm-bands path").length,
      mean_paths: document.querySelectorAll("#bands-view svg g.arm-means path").length,
      arm_lines: Number(document.querySelector("#arm-lines-view").dataset.lines || 0),
      arm_line_paths: document.querySelectorAll("#arm-lines-view svg g.arm-line path").length,
    }));
    report.error_shown = await errorShown(page);
    throw { done: true };
  }
  await page.waitForSelector("#job-view:not([hidden])");
  // Sample the convergence chart until the finished views are drawn.
  const deadline = Date.now() + 120000;
  for (;;) {
    const s = await page.evaluate(() => ({
      status: document.querySelector("#job-view").dataset.status || null,
      points: Number(document.querySelector("#convergence-view").dataset.points || 0),
      circles: document.querySelectorAll('#convergence-view svg g.evaluations circle').length,
      drawn: document.querySelector("#job-view").dataset.drawn === "true",
    }));
    report.samples.push(s);
    if (s.drawn) break;
    if (Date.now() > deadline) throw new Error("the finished views were not drawn within 120 s");
    await page.waitForTimeout(40);
  }
  await page.screenshot({ path: join(out, `${scenario}-dashboard.png`), fullPage: true });
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: join(out, `${scenario}-top.png`) });
  for (const view of ["track", "iterations", "convergence", "speed", "gg"]) {
    const el = page.locator(`#${view}-view`);
    if (await el.isVisible()) await el.screenshot({ path: join(out, `${scenario}-${view}.png`) });
  }
  Object.assign(report, await page.evaluate(() => {
    const dd = (f) => document.querySelector(`#numbers dd[data-field="${f}"]`);
    const numbers = {};
    for (const f of ["lap_time", "lap_time_s", "lap_time_fine_s", "margin_m", "min_edge_distance_m", "method", "evaluations", "wall_time_s"]) {
      numbers[f] = { text: dd(f).textContent, value: dd(f).dataset.value ?? null };
    }
    const count = (sel) => document.querySelectorAll(sel).length;
    return {
      job_id: window.dashboard.job.id,
      numbers,
      convergence_points: Number(document.querySelector("#convergence-view").dataset.points),
      convergence_circles: count('#convergence-view svg g.evaluations circle'),
      convergence_best_paths: count("#convergence-view svg g.best-so-far path"),
      convergence_x_label: [...document.querySelectorAll("#convergence-view svg text")].map((t) => t.textContent).find((t) => t.includes("evaluation")) || null,
      track_line_points: Number(document.querySelector("#track-view").dataset.points),
      track_line_segments: count('#track-view svg g.racing-line path'),
      track_surface: count('#track-view svg path[aria-label="track surface"]'),
      colour_bar: count("#track-view svg") >= 2 || count("#track-view figure svg") >= 2,
      iteration_lines: Number(document.querySelector("#iterations-view").dataset.lines),
      iteration_paths: count('#iterations-view svg g.iteration-lines path'),
      speed_points: Number(document.querySelector("#speed-view").dataset.points),
      speed_charts: count("#speed-view svg"),
      gg_points: count('#gg-view svg g.gg-points circle'),
      gg_envelopes: count('#gg-view svg g.gg-envelope path'),
      iterations_hidden: document.querySelector("#iterations-section").hidden,
      convergence_caption: document.querySelector("#convergence-caption").textContent,
      search: location.search,
      plot_links: [...document.querySelectorAll("#svg-links a")].map((a) => a.getAttribute("href")),
      error_shown: document.querySelector("#error").hidden ? null : document.querySelector("#error").textContent,
    };
  }));
  if (scenario === "gt") {
    report.gg = await page.evaluate(() => {
      const el = document.querySelector("#gg-view");
      return {
        envelopes: Number(el.dataset.envelopes), reach: Number(el.dataset.envelopeReach), mu_g: Number(el.dataset.muG),
        point_colours: new Set([...el.querySelectorAll("svg g.gg-points circle")].map((c) => c.getAttribute("fill"))).size,
      };
    });
    report.speed = await page.evaluate(() => ({
      limit_bands: Number(document.querySelector("#speed-view").dataset.limitBands),
      band_rects: document.querySelectorAll("#speed-view svg g.limit-bands rect").length,
      braking_points: Number(document.querySelector("#speed-view").dataset.brakingPoints),
      braking_marks: document.querySelectorAll("#speed-view svg g.braking-points path").length,
    }));
  }
  // Zoom at the pointer: the point under it stays there, notch after notch.
  report.zoom_drift_px = await zoomDrift(page, 5);
  // Drag: pan by (40, 20) px from where the wheel left the pointer.
  const at = await page.evaluate(() => ({ x: window.dashboard.zoom.x, y: window.dashboard.zoom.y }));
  const [mx, my] = report.zoom_pointer;
  await page.mouse.down();
  await page.mouse.move(mx + 40, my + 20, { steps: 5 });
  await page.mouse.up();
  report.pan = await page.evaluate((a) => ({ dx: window.dashboard.zoom.x - a.x, dy: window.dashboard.zoom.y - a.y }), at);
  await page.waitForTimeout(300);
  report.zoom = await page.evaluate(() => ({ k: window.dashboard.zoom.k, x: window.dashboard.zoom.x, y: window.dashboard.zoom.y }));
  await page.locator("#track-view").screenshot({ path: join(out, `${scenario}-track-zoomed.png`) });
  if (scenario === "gt") {
    // The same job on a phone: its permalink at 390 px.
    await page.setViewportSize({ width: 390, height: 844 });
    await page.goto(`${url}?job=${report.job_id}`);
    await page.waitForSelector("#job-view[data-drawn=true]", { timeout: 30000 });
    await page.waitForTimeout(300);
    report.phone = await page.evaluate(() => ({
      scroll_width: document.documentElement.scrollWidth,
      inner_width: window.innerWidth,
      figures: [...document.querySelectorAll("#job-view .figure")].filter((f) => !f.closest("section[hidden]")).map((f) => {
        const svgs = [...f.querySelectorAll("svg")];
        return { id: f.id, svgs: svgs.length, widest: Math.max(0, ...svgs.map((s) => s.getBoundingClientRect().right)), marks: f.querySelectorAll("svg path, svg circle, svg rect").length };
      }),
      form_right: document.querySelector("#job-form").getBoundingClientRect().right,
    }));
    await page.screenshot({ path: join(out, "phone.png"), fullPage: true });
  }
} catch (e) {
  // `{done: true}`: a scenario that ends before the job views (trials).
  if (!(e && e.done)) report.failure = String(e && e.stack ? e.stack : e);
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(report) + "\n");
