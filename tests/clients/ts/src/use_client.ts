// A dashboard's use of the TypeScript client made from openapi.yaml by
// openapi-typescript (types, default settings) and openapi-fetch: submit a
// job, poll it to its end, fetch its racing line. Prints one JSON line with
// what it saw, for tests/clients.rs to check.
//
// usage: node dist/src/use_client.js BASE_URL [SEED]

import createClient from "openapi-fetch";
import type { paths, components } from "../generated/schema.js";

type Job = components["schemas"]["Job"];

const baseUrl = process.argv[2];
if (!baseUrl) {
  throw new Error("usage: use_client.js BASE_URL [SEED]");
}
const seed = Number(process.argv[3] ?? "1");
const client = createClient<paths>({ baseUrl });

const submitted = await client.POST("/v1/jobs", {
  body: {
    track: "UCB",
    vehicle: "f110",
    options: { method: "bo", acquisition: "random", initial: 3, iterations: 5, seed, fine_points: 200 },
  },
});
if (!submitted.data) {
  throw new Error(`submit answered ${submitted.response.status}: ${JSON.stringify(submitted.error)}`);
}
const id = submitted.data.id;

const deadline = Date.now() + 120_000;
let polls = 0;
let job: Job;
for (;;) {
  const got = await client.GET("/v1/jobs/{id}", { params: { path: { id } } });
  if (!got.data) {
    throw new Error(`poll answered ${got.response.status}`);
  }
  job = got.data;
  polls += 1;
  if (job.status === "done" || job.status === "failed" || job.status === "cancelled") {
    break;
  }
  if (Date.now() > deadline) {
    throw new Error("the job did not end in time");
  }
  await new Promise((resolve) => setTimeout(resolve, 50));
}

const line = await client.GET("/v1/jobs/{id}/raceline", {
  params: { path: { id }, query: { format: "json" } },
});
if (!line.data || typeof line.data === "string") {
  throw new Error(`raceline answered ${line.response.status}`);
}
const racingLine = line.data;
const result = job.result;
console.log(
  JSON.stringify({
    id,
    status: job.status,
    polls,
    lap_time_s: result?.lap_time_s ?? null,
    fine_lap_time_s: result?.lap_time_fine_s ?? null,
    w: result?.w ?? null,
    line_lap_time_s: racingLine.lap_time_s,
    line_points: racingLine.points.length,
    first_speed_mps: racingLine.points[0]?.speed_mps ?? null,
  }),
);
