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
//   trials (UCB, ei, nei and random, 2 seeds each, 3 + 5 evaluations: the
//   comparison of the mean best lap and its 95 % band per method), invalid
//   (`iterations` 20000: the error the server names is shown)
import { chromium } from "playwright-core";
import { mkdirSync, mkdtempSync } from "node:fs";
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
try {
  const page = browser.pages()[0] || (await browser.newPage());
  page.on("console", (m) => { if (m.type() === "error") report.console_errors.push(m.text()); });
  page.on("pageerror", (e) => report.console_errors.push(`page error: ${e.message}`));
  if (token) await page.addInitScript((t) => sessionStorage.setItem("raceline-token", t), token);
  await page.goto(url);
  await page.waitForSelector("body[data-ready=true]", { timeout: 20000 });
  await page.waitForSelector("#track-select option[value=UCB]", { state: "attached" });
  const form = page.locator("#job-form");
  if (scenario === "circuit") {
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
    await page.waitForSelector("#bands-view[data-methods]", { timeout: 60000 });
    await page.locator("#compare-view").screenshot({ path: join(out, "trials-compare.png") });
    report.compare = await page.evaluate(() => ({
      ids: [...window.dashboard.compare],
      methods: Number(document.querySelector("#bands-view").dataset.methods),
      rows: [...document.querySelectorAll("#bands-table tbody tr")].map((tr) => [...tr.children].map((td) => td.textContent)),
      band_paths: document.querySelectorAll("#bands-view svg g[aria-label=area] path").length,
    }));
    report.error_shown = await page.evaluate(() => (document.querySelector("#error").hidden ? null : document.querySelector("#error").textContent));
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
    await page.locator(`#${view}-view`).screenshot({ path: join(out, `${scenario}-${view}.png`) });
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
      iterations_note: document.querySelector("#iterations-view .note")?.textContent ?? null,
      speed_points: Number(document.querySelector("#speed-view").dataset.points),
      speed_charts: count("#speed-view svg"),
      gg_points: count('#gg-view svg g.gg-points circle'),
      gg_circle: count('#gg-view svg g.friction-circle path'),
      plot_links: [...document.querySelectorAll("#svg-links a")].map((a) => a.getAttribute("href")),
      error_shown: document.querySelector("#error").hidden ? null : document.querySelector("#error").textContent,
    };
  }));
  // Zoom into the track (wheel over the view) and pan (drag): the domain changes.
  await page.locator("#track-view").scrollIntoViewIfNeeded();
  const box = await page.locator("#track-view").boundingBox();
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  for (let i = 0; i < 5; i++) await page.mouse.wheel(0, -300);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width / 2 + 80, box.y + box.height / 2 + 40, { steps: 5 });
  await page.mouse.up();
  await page.waitForTimeout(300);
  report.zoom = await page.evaluate(() => ({ k: window.dashboard.zoom.k, x: window.dashboard.zoom.x, y: window.dashboard.zoom.y }));
  await page.locator("#track-view").screenshot({ path: join(out, `${scenario}-track-zoomed.png`) });
} catch (e) {
  // `{done: true}`: a scenario that ends before the job views (trials).
  if (!(e && e.done)) report.failure = String(e && e.stack ? e.stack : e);
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(report) + "\n");
