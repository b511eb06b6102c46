openapi: 3.0.3
info:
  title: raceline
  version: 0.1.0
  description: |
    Racing lines by Bayesian optimisation (Jain & Morari, "Computing the racing
    line using Bayesian optimization", CDC 2020) as an HTTP service. Submit a
    track and a vehicle as a job; follow its progress as Server-Sent Events or
    poll it; fetch the racing line as JSON or CSV.

    Access: when the server has a token (`--token` or `RACELINE_TOKEN`),
    `POST` and `DELETE` need `Authorization: Bearer <token>`; with `--private`
    every route but `/healthz`, `/readyz` and the dashboard's page and
    assets (`/`, `/dashboard/{file}`) does.

    Bounds: request headers must arrive within `--header-timeout-seconds`
    (also the idle time of a kept-alive connection), bodies within
    `--body-timeout-seconds` and `--max-body-bytes`, URIs within 8 KiB.
    Past `--max-connections` open connections a few more get 503 (the probes
    still answer) and the rest are closed. `POST /v1/laptime` runs at most one
    computation per worker at a time (more get 429) on paths of at most 2000
    points. While the database does not take writes (locked, disk full, the
    file deleted), writes get 503 with `Retry-After`, `/readyz` answers 503
    and jobs that cannot store their progress fail with error `storage`.

    Errors are `{"error": {"code", "message", "field"}}`; `field` is the JSON
    path of the offending field (`options.initial`, `track.center_line[3]`) or
    null.
  license:
    name: MIT
servers:
  - url: http://127.0.0.1:8080
security:
  - {}
  - bearer: []
paths:
  /healthz:
    get:
      summary: "Liveness: the process answers and the database can be read. Never needs the token."
      description: "`status` is `degraded` while the database does not take writes or failed its start-up check (`database` says why), or while the log cannot be written (`log`: its lines are dropped and counted, the server goes on). The database is asked once, without retries: while it cannot be reached the answer is 503 at once."
      operationId: healthz
      security: [{}]
      responses:
        "200":
          description: Alive.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Health"}
              example: {status: ok, version: 0.1.0, uptime_s: 12.5, workers: 2, running: 1, queue_depth: 0, database: {writable: true, error: null, quick_check: ok, unstored_job_ends: 0}, log: {writable: true, dropped_lines: 0}}
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /readyz:
    get:
      summary: "Readiness: the server takes jobs (not shutting down, the database takes writes and passed its start-up check). Never needs the token."
      operationId: readyz
      security: [{}]
      responses:
        "200":
          description: Ready.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Health"}
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /openapi.yaml:
    get:
      summary: This contract, as compiled into the server.
      operationId: openapi
      responses:
        "200":
          description: OpenAPI 3.0 in YAML.
          content:
            application/yaml:
              schema: {type: object, description: "The OpenAPI document."}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        default:
          $ref: "#/components/responses/OtherError"
  /:
    get:
      summary: The web dashboard (its scripts and styles are compiled into the server). Never needs the token.
      description: |
        Lists jobs, submits one (built-in or uploaded track, vehicle,
        options), follows a running job over the event stream and draws a
        finished one. On a `--private` server the page asks for the token and
        sends it with every request (the page itself holds no data).
      operationId: dashboard
      security: [{}]
      responses:
        "200":
          description: The page.
          content:
            text/html:
              schema: {type: string}
        "406":
          $ref: "#/components/responses/NotAcceptable"
        default:
          $ref: "#/components/responses/OtherError"
  /dashboard/{file}:
    parameters:
      - name: file
        in: path
        required: true
        description: A script or style sheet of the page (any other name is 404).
        schema: {type: string, enum: [app.js, style.css, d3.min.js, plot.umd.min.js]}
    get:
      summary: A script or style sheet of the dashboard. Never needs the token.
      operationId: dashboardAsset
      security: [{}]
      responses:
        "200":
          description: The file.
          content:
            text/javascript:
              schema: {type: string}
            text/css:
              schema: {type: string}
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        default:
          $ref: "#/components/responses/OtherError"
  /metrics:
    get:
      summary: Prometheus metrics (jobs by status, queue depth, evaluations, evaluation latency histogram).
      operationId: metrics
      responses:
        "200":
          description: Prometheus text exposition format 0.0.4.
          content:
            text/plain:
              schema: {type: string}
              example: |
                raceline_jobs{status="done"} 3
                raceline_queue_depth 0
                raceline_evaluations_total 240
                raceline_evaluation_seconds_bucket{le="0.005"} 236
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs:
    get:
      summary: Jobs, newest first, paged, optionally of one status.
      operationId: listJobs
      parameters:
        - name: status
          in: query
          schema: {$ref: "#/components/schemas/JobStatus"}
        - name: limit
          in: query
          description: Jobs per page (1 to 100).
          schema: {type: integer, minimum: 1, maximum: 100, default: 20}
        - name: offset
          in: query
          description: Jobs to skip (at most 2^62 - 1; more is 400).
          schema: {type: integer, minimum: 0, maximum: 4611686018427387903, default: 0}
      responses:
        "200":
          description: One page of jobs.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobList"}
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
    post:
      summary: Submit a job.
      description: |
        `track` and `vehicle` are built-in names (see `/v1/tracks`,
        `/v1/vehicles`) or inline objects; `options` are those of
        `raceline optimize`, every field optional. The job is queued; the
        answer is immediate.

        A comparison (the paper's figures): `options.trials` seeds (seed,
        seed + 1, ...) for each of `arms`, each arm changing some options
        of the base `options` (acquisitions, methods, node counts, ...;
        method `bo` unless the base or the arm says otherwise). Every
        arm x seed is a run of its own, run one after the other on a
        worker; `/v1/jobs/{id}/comparison`, `/arms` and
        `/plots/convergence.svg` give the results.
      operationId: submitJob
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/JobRequest"}
            examples:
              builtin:
                value: {track: UCB, vehicle: f110, options: {acquisition: ei, initial: 10, iterations: 100, seed: 0}}
              inline:
                value:
                  track: {name: square, center_line: [[0, 0], [10, 0], [10, 10], [0, 10]], width: 2}
                  vehicle: {name: kart, mass: 150, lf: 0.5, lr: 0.5, mu: 1.1}
                  options: {acquisition: random, initial: 5, iterations: 20}
              comparison:
                value:
                  track: UCB
                  vehicle: f110
                  options: {trials: 10, initial: 10, iterations: 100}
                  arms: [{options: {acquisition: ei}}, {options: {acquisition: nei}}, {options: {acquisition: random}}]
      responses:
        "202":
          description: Accepted and queued.
          headers:
            Location:
              description: The job's URL.
              schema: {type: string}
          links:
            GetJob:
              operationId: getJob
              parameters: {id: "$response.body#/id"}
            JobEvents:
              operationId: jobEvents
              parameters: {id: "$response.body#/id"}
            GetRaceline:
              operationId: getRaceline
              parameters: {id: "$response.body#/id"}
            CancelJob:
              operationId: cancelJob
              parameters: {id: "$response.body#/id"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobAccepted"}
              example:
                id: 0b6f8a1e-3c1d-4d8e-9a55-2f0c7b1e9d42
                status: queued
                links:
                  self: /v1/jobs/0b6f8a1e-3c1d-4d8e-9a55-2f0c7b1e9d42
                  events: /v1/jobs/0b6f8a1e-3c1d-4d8e-9a55-2f0c7b1e9d42/events
                  raceline: /v1/jobs/0b6f8a1e-3c1d-4d8e-9a55-2f0c7b1e9d42/raceline
        "400":
          $ref: "#/components/responses/MalformedJson"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "408":
          $ref: "#/components/responses/BodyTimeout"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "429":
          $ref: "#/components/responses/QueueFull"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: One job for pollers; its status, progress, timings, and the result when it has one.
      operationId: getJob
      responses:
        "200":
          description: The job.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Job"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
    delete:
      summary: Cancel a queued or running job.
      description: A queued job is `cancelled` at once; a running one stops before its next evaluation.
      operationId: cancelJob
      responses:
        "202":
          description: Cancelled, or cancellation requested.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/JobSummary"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/events:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: Progress as Server-Sent Events.
      description: |
        Past events first, then live ones, then one final event named `done`,
        `failed` or `cancelled` (data: `FinalEvent`), after which the stream
        closes. Every evaluation is an event named `evaluation` with `id` its
        sequence number and data a `ProgressEvent`. Reconnect with
        `Last-Event-ID` to get only later events. The stream starts with
        `retry: 3000` (the reconnection delay, ms); the final event's id is one
        past the last evaluation's, and a reconnect with that id (or later)
        gets 204, which ends an EventSource's reconnecting. Comments keep the
        connection alive. A stream that ends without a final event was closed
        by a server shutdown: reconnect.
      operationId: jobEvents
      parameters:
        - name: Last-Event-ID
          in: header
          description: The last event id received; only later events are sent (at most 2^63 - 1; more is 400).
          schema: {type: integer, minimum: 0, maximum: 9223372036854775807}
      responses:
        "200":
          description: An event stream.
          content:
            text/event-stream:
              schema: {type: string, description: "The stream as text (`text/event-stream`): events as `StreamEvent` describes them, one after the other, each ended by a blank line."}
              example: |
                retry: 3000

                id: 0
                event: evaluation
                data: {"seq":0,"lap_time_s":5.50,"best_lap_time_s":5.50,"elapsed_s":0.003,"evaluation":{...}}

                id: 8
                event: done
                data: {"status":"done","evaluations":8,"best_lap_time_s":4.89,"error":null,"links":{...}}
        "204":
          description: "The job has ended and `Last-Event-ID` is its final event's id (or later): nothing more will come."
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/raceline:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: The job's racing line as JSON, or as CSV (`Accept text/csv` or `format=csv`).
      description: |
        CSV: the TUM global trajectory format, header
        `# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2`, `;`-separated, psi
        0 = north. A client generated from this contract reads this
        operation's answer as JSON: for the CSV it calls `getRacelineCsv`
        (`/v1/jobs/{id}/raceline.csv`).
      operationId: getRaceline
      parameters:
        - name: format
          in: query
          description: "json; csv or tum: TUM's traj_race_cl (`# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2`, psi 0 = north, a flying lap closed by its first point again at s = length); f1tenth: waypoints `# x_m,y_m,yaw_rad,v_mps` (yaw 0 = east, counter-clockwise)."
          schema: {type: string, enum: [json, csv, tum, f1tenth]}
        - name: step
          in: query
          description: "The line (JSON or CSV) at this fixed arc-length step (m, at least 0.001), interpolated linearly in s, instead of its own points."
          schema: {type: number, minimum: 0.001}
        - name: active_limit
          in: query
          description: "true: a last column `active_limit` in the tum layout (grip, diamond, traction, drive, power, brake, top_speed, none)."
          schema: {type: boolean}
      responses:
        "200":
          description: The racing line.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RacingLine"}
            text/csv:
              schema: {type: string}
              example: |
                # s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2
                0.000000;0.000000;0.000000;-1.799827;0.000000;0.000000;4.716346
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/raceline.csv:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: The job's racing line as CSV (the TUM global trajectory format).
      description: "The same CSV as `format=csv` on the route without `.csv`, in an operation of one media type: clients generated from this contract read an operation's answer as its first media type."
      operationId: getRacelineCsv
      parameters:
        - name: format
          in: query
          description: "csv or tum (the default): TUM's layout; f1tenth: waypoints `# x_m,y_m,yaw_rad,v_mps`."
          schema: {type: string, enum: [csv, tum, f1tenth]}
        - name: step
          in: query
          description: "The line at this fixed arc-length step (m, at least 0.001)."
          schema: {type: number, minimum: 0.001}
        - name: active_limit
          in: query
          description: "true: a last column `active_limit` in the tum layout."
          schema: {type: boolean}
      responses:
        "400":
          $ref: "#/components/responses/BadRequest"
        "200":
          description: The CSV.
          content:
            text/csv:
              schema: {type: string}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/comparison:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: A comparison job's report as JSON, or its table as CSV (`Accept text/csv` or `format=csv`).
      description: |
        Per arm: the mean best lap time against evaluations with its t-based
        95 % band (index 0: after the initial candidates), the final mean
        and its 95 % half-width, every run's summary, the seed of the best
        run and the mean wall time per run; the same numbers as
        `raceline optimize --trials K --arms ...` for the same seeds. CSV:
        one row per arm (`track,arm,trials,failures,mean_best_s,ci95_s,fine_mean_s,best_s,best_seed,min_edge_mm,wall_s_per_run`).
        404 for a job of one run, 409 while the comparison runs.
      operationId: getComparison
      parameters:
        - name: format
          in: query
          schema: {type: string, enum: [json, csv]}
      responses:
        "200":
          description: The comparison.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/TrialsReport"}
            text/csv:
              schema: {type: string}
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/comparison.csv:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: A comparison job's table as CSV, one row per arm.
      description: "The same CSV as `format=csv` on the route without `.csv`, in an operation of one media type: clients generated from this contract read an operation's answer as its first media type."
      operationId: getComparisonCsv
      responses:
        "200":
          description: The CSV.
          content:
            text/csv:
              schema: {type: string}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/arms:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: A comparison job's arms, each with its best run over the seeds and the link to its line.
      description: 404 for a job of one run, 409 while the comparison runs.
      operationId: listArms
      responses:
        "200":
          description: The arms, in the order asked.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ArmList"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/arms/{arm}/raceline:
    parameters:
      - $ref: "#/components/parameters/JobId"
      - name: arm
        in: path
        required: true
        description: The arm's name (an unknown one is 404).
        schema: {type: string}
    get:
      summary: The best line of one arm of a comparison over its seeds, as JSON or CSV (as `/v1/jobs/{id}/raceline`).
      operationId: getArmRaceline
      parameters:
        - name: format
          in: query
          description: "json; csv or tum: TUM's traj_race_cl (`# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2`, psi 0 = north, a flying lap closed by its first point again at s = length); f1tenth: waypoints `# x_m,y_m,yaw_rad,v_mps` (yaw 0 = east, counter-clockwise)."
          schema: {type: string, enum: [json, csv, tum, f1tenth]}
        - name: step
          in: query
          description: "The line (JSON or CSV) at this fixed arc-length step (m, at least 0.001), interpolated linearly in s, instead of its own points."
          schema: {type: number, minimum: 0.001}
        - name: active_limit
          in: query
          description: "true: a last column `active_limit` in the tum layout (grip, diamond, traction, drive, power, brake, top_speed, none)."
          schema: {type: boolean}
      responses:
        "200":
          description: The racing line.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/RacingLine"}
            text/csv:
              schema: {type: string}
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/arms/{arm}/raceline.csv:
    parameters:
      - $ref: "#/components/parameters/JobId"
      - name: arm
        in: path
        required: true
        description: The arm's name.
        schema: {type: string}
    get:
      summary: An arm's best line as CSV.
      description: "The same CSV as `format=csv` on the route without `.csv`, in an operation of one media type: clients generated from this contract read an operation's answer as its first media type."
      operationId: getArmRacelineCsv
      parameters:
        - name: format
          in: query
          description: "csv or tum (the default): TUM's layout; f1tenth: waypoints `# x_m,y_m,yaw_rad,v_mps`."
          schema: {type: string, enum: [csv, tum, f1tenth]}
        - name: step
          in: query
          description: "The line at this fixed arc-length step (m, at least 0.001)."
          schema: {type: number, minimum: 0.001}
        - name: active_limit
          in: query
          description: "true: a last column `active_limit` in the tum layout."
          schema: {type: boolean}
      responses:
        "400":
          $ref: "#/components/responses/BadRequest"
        "200":
          description: The CSV.
          content:
            text/csv:
              schema: {type: string}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/geometry:
    parameters:
      - $ref: "#/components/parameters/JobId"
    get:
      summary: What a client draws the job with, so that it never recomputes it.
      description: |
        The track's center line and both edges (one point each per center
        line point), the start and its direction, the node markers (the
        segment across the track along which each node of the paper's search
        moves; empty for the offset-line methods `mincurv`, `mintime` and
        `auto` on a flying lap) and, once the job has a result, the best line
        after 0, 10, 20, 30 and 40 iterations with the points where it crosses
        the nodes (the paper's figure; those the run reached). Also the
        vehicle, its GG envelope at a few of the line's speeds (`gg`) and
        links to the plots (no `iterations` for an offset-line job).
      operationId: getGeometry
      responses:
        "200":
          description: The geometry.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Geometry"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "429":
          $ref: "#/components/responses/QueueFull"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/jobs/{id}/plots/{plot}:
    parameters:
      - $ref: "#/components/parameters/JobId"
      - name: plot
        in: path
        required: true
        description: The plot (any other name is 404).
        schema: {type: string, enum: [line.svg, iterations.svg, convergence.svg, speed.svg, gg.svg]}
    get:
      summary: One plot of a job with a result, as SVG (drawn with plotters).
      description: |
        `line`: the track with the racing line coloured by speed, a colour
        bar, the start and the direction of travel, the node markers.
        `iterations`: the best line after 0, 10, 20, 30, 40 iterations with
        its node markers (the paper's figure). `convergence`: every
        evaluation's lap time and the best lap so far against evaluations,
        counted from 1 with the initial ones. `speed`: speed and
        longitudinal and lateral acceleration against distance. `gg`: the
        GG diagram with the car's envelope at a few speeds, points and
        envelopes coloured by speed. `iterations` of an offset-line job is
        404 (it has no node markers). 409 while the job has no result. As many geometries and plots are drawn
        at once as the server has cores, more get 429 `overloaded`.
      operationId: getPlot
      responses:
        "200":
          description: The plot.
          content:
            image/svg+xml:
              schema: {type: string}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "429":
          $ref: "#/components/responses/QueueFull"
        "503":
          $ref: "#/components/responses/Unavailable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/laptime:
    post:
      summary: Algorithm 1 on one fixed path, synchronously.
      description: |
        The path is given as points (`path`, at most 2000) or as node offsets
        of a track (`offsets`, one per node, m, positive to the left; neither:
        the center line). At most one computation per worker runs at a time;
        more at once get 429 with `Retry-After`.
      operationId: laptime
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/LaptimeRequest"}
            example: {track: ETHZ, vehicle: orca, points: 100, lap: standing}
      responses:
        "200":
          description: The speed profile.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/LaptimeResponse"}
        "400":
          $ref: "#/components/responses/MalformedJson"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "408":
          $ref: "#/components/responses/BodyTimeout"
        "413":
          $ref: "#/components/responses/PayloadTooLarge"
        "415":
          $ref: "#/components/responses/UnsupportedMediaType"
        "422":
          $ref: "#/components/responses/Invalid"
        "429":
          $ref: "#/components/responses/QueueFull"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/compare:
    get:
      summary: Two finished jobs' lines on the same track compared along its center line.
      description: |
        Every point of both racing lines is projected onto the track's
        center line, so that both are timed on one distance axis (the center
        line's arc length from the start, 0 to its closed length). Gives
        both lines, the cumulative delta (time of `b` minus time of `a` at
        the same distance: 0 at the start, the lap-time difference at the
        end), the sector times (at the `sectors` boundaries, else equal
        thirds; each line's sectors sum to its lap time) and both speed
        traces, at 501 distances. Jobs on different tracks are 422 (field
        `b`); a job without a result is 409.
      operationId: compareLines
      parameters:
        - {name: a, in: query, required: true, description: "The reference job's id.", schema: {type: string, format: uuid}}
        - {name: b, in: query, required: true, description: "The job compared with it.", schema: {type: string, format: uuid}}
        - {name: sectors, in: query, required: false, description: "Sector boundaries along the center line (m), comma-separated, increasing strictly inside the lap; default: equal thirds.", schema: {type: string}, example: "120,260"}
      responses:
        "200":
          description: The comparison.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/LineComparison"}
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "422":
          $ref: "#/components/responses/Invalid"
        "429":
          $ref: "#/components/responses/QueueFull"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/compare.svg:
    get:
      summary: The comparison of /v1/compare drawn as SVG (delta with sectors, speed traces).
      operationId: compareLinesSvg
      parameters:
        - {name: a, in: query, required: true, description: "The reference job's id.", schema: {type: string, format: uuid}}
        - {name: b, in: query, required: true, description: "The job compared with it.", schema: {type: string, format: uuid}}
        - {name: sectors, in: query, required: false, description: "As for /v1/compare.", schema: {type: string}}
      responses:
        "200":
          description: The plot.
          content:
            image/svg+xml:
              schema: {type: string}
        "400":
          $ref: "#/components/responses/BadRequest"
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        "409":
          $ref: "#/components/responses/Conflict"
        "422":
          $ref: "#/components/responses/Invalid"
        "429":
          $ref: "#/components/responses/QueueFull"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/defaults:
    get:
      summary: The options a job runs with where it gives none, per method (the dashboard's placeholders).
      description: |
        Each method's options with every default made explicit, as the
        server resolves them, with the iteration and evaluation budgets.
        `margin_m` follows from the vehicle (half its width plus 5 %, 0
        without one) and is shown as 0 here; for the offset-line methods
        `fine_points` is a lower bound (the line is checked at four times
        the descent's path points, often several thousand).
      operationId: getDefaults
      responses:
        "200":
          description: The defaults.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Defaults"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/tracks:
    get:
      summary: The built-in tracks.
      operationId: listTracks
      responses:
        "200":
          description: Track summaries.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/TrackList"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/tracks/{name}:
    get:
      summary: One built-in track, in the inline track format (it can be posted back).
      operationId: getTrack
      parameters:
        - name: name
          in: path
          required: true
          description: Track name, case-insensitive.
          schema: {type: string}
          example: UCB
      responses:
        "200":
          description: The track.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Track"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "404":
          $ref: "#/components/responses/NotFound"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        default:
          $ref: "#/components/responses/OtherError"
  /v1/vehicles:
    get:
      summary: The built-in vehicles.
      operationId: listVehicles
      responses:
        "200":
          description: Vehicles.
          content:
            application/json:
              schema: {$ref: "#/components/schemas/VehicleList"}
        "401":
          $ref: "#/components/responses/Unauthorized"
        "406":
          $ref: "#/components/responses/NotAcceptable"
        default:
          $ref: "#/components/responses/OtherError"
components:
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
  parameters:
    JobId:
      name: id
      in: path
      required: true
      description: The job's uuid (anything else is 404).
      schema: {type: string, format: uuid}
  headers:
    RetryAfter:
      description: Seconds to wait before trying again.
      schema: {type: integer, minimum: 1}
  responses:
    MalformedJson:
      description: The body is not JSON.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: malformed_json, message: "the body is not valid JSON: EOF while parsing a value at line 1 column 9", field: null}}
    BadRequest:
      description: A query parameter or header cannot be read.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: bad_request, message: "must be one of queued, running, done, failed, cancelled", field: status}}
    Invalid:
      description: Well-formed JSON, but a field is missing, unknown, of the wrong type or out of range, or the track or vehicle is invalid.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: invalid, message: "invalid type: string \"x\", expected usize", field: options.initial}}
    Unauthorized:
      description: The bearer token is missing or wrong.
      headers:
        WWW-Authenticate:
          schema: {type: string}
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    NotFound:
      description: No such job or track.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    NotAcceptable:
      description: "`Accept` admits none of the media types this route answers in."
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    Conflict:
      description: The job is not in a state that allows this.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    BodyTimeout:
      description: The body did not arrive within `--body-timeout-seconds`.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    PayloadTooLarge:
      description: The body is larger than `--max-body-bytes`.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    UnsupportedMediaType:
      description: The body is declared as something else than `application/json`.
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    QueueFull:
      description: The queue is full (`queue_full`), or too many laptime computations run at once (`overloaded`).
      headers:
        Retry-After: {$ref: "#/components/headers/RetryAfter"}
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    Unavailable:
      description: Shutting down, too many open connections, or the database does not take writes (or cannot be read).
      headers:
        Retry-After: {$ref: "#/components/headers/RetryAfter"}
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
    OtherError:
      description: "Any other error: 404 no route, 405 wrong method, 414 URI too long, and the like."
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
  schemas:
    Error:
      type: object
      additionalProperties: false
      required: [error]
      properties:
        error: {$ref: "#/components/schemas/ErrorDetail"}
    ErrorDetail:
      type: object
      additionalProperties: false
      required: [code, message, field]
      properties:
        code:
          type: string
          enum: [malformed_json, bad_request, invalid, unauthorized, not_found, no_route, method_not_allowed, conflict, not_acceptable, timeout, payload_too_large, uri_too_long, unsupported_media_type, queue_full, overloaded, unavailable, internal]
        message: {type: string}
        field: {type: string, nullable: true, description: "JSON path of the field at fault (`options.initial`, `track.center_line[3]`), or the query parameter or header."}
    Health:
      type: object
      additionalProperties: false
      required: [status, version, uptime_s, workers, running, queue_depth, database, log]
      properties:
        status: {type: string, enum: [ok, degraded, stopping], description: "`degraded`: the database does not take writes, or failed its start-up check, or the log cannot be written."}
        version: {type: string}
        uptime_s: {type: number}
        workers: {type: integer}
        running: {type: integer}
        queue_depth: {type: integer}
        database: {$ref: "#/components/schemas/DatabaseHealth"}
        log: {$ref: "#/components/schemas/LogHealth"}
    LogHealth:
      type: object
      additionalProperties: false
      required: [writable, dropped_lines]
      description: "The log (standard error), written by a thread of its own: a line it cannot write, or that finds its queue of 4096 lines full, is dropped and counted; no other thread waits for it."
      properties:
        writable: {type: boolean, description: "Whether the last line written reached the log."}
        dropped_lines: {type: integer, minimum: 0, description: "Lines dropped since the process started."}
    DatabaseHealth:
      type: object
      additionalProperties: false
      required: [writable, error, quick_check, unstored_job_ends]
      properties:
        writable: {type: boolean, description: "Whether the last write (or probe) succeeded."}
        error: {type: string, nullable: true, description: "Why the database does not take writes (locked, full, the file deleted or replaced)."}
        quick_check: {type: string, description: "`ok`, or the problems that `PRAGMA quick_check` found at start."}
        unstored_job_ends: {type: integer, minimum: 0, description: "Jobs that ended while the database did not take writes: served from memory, stored when it does."}
    JobStatus:
      type: string
      enum: [queued, running, done, failed, cancelled]
    XY:
      type: array
      description: "[x, y] (m)."
      items: {type: number}
      minItems: 2
      maxItems: 2
    Geometry:
      type: object
      additionalProperties: false
      required: [id, status, track, center_line, left_edge, right_edge, start, nodes, iterations, vehicle, links]
      properties:
        id: {type: string, format: uuid}
        status: {$ref: "#/components/schemas/JobStatus"}
        track: {type: string}
        center_line: {type: array, items: {$ref: "#/components/schemas/XY"}}
        left_edge: {type: array, description: "The center line moved left by the widths, point by point.", items: {$ref: "#/components/schemas/XY"}}
        right_edge: {type: array, items: {$ref: "#/components/schemas/XY"}}
        start:
          type: object
          additionalProperties: false
          required: [x_m, y_m, heading_rad]
          properties:
            x_m: {type: number}
            y_m: {type: number}
            heading_rad: {type: number, description: "Direction of travel at the start, atan2(dy, dx)."}
        nodes:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [index, center, left, right]
            properties:
              index: {type: integer, minimum: 0, description: "Center line index of the node."}
              center: {$ref: "#/components/schemas/XY"}
              left: {$ref: "#/components/schemas/XY"}
              right: {$ref: "#/components/schemas/XY"}
        iterations:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [after, evaluations, lap_time_s, w, node_points, line]
            properties:
              after: {type: integer, minimum: 0, description: "Iterations after the initial ones."}
              evaluations: {type: integer, minimum: 1, description: "Evaluations by then, the initial ones included."}
              lap_time_s: {type: number}
              w: {type: array, items: {type: number}}
              node_points: {type: array, items: {$ref: "#/components/schemas/XY"}}
              line: {type: array, items: {$ref: "#/components/schemas/XY"}}
        vehicle: {$ref: "#/components/schemas/Vehicle"}
        gg:
          type: object
          additionalProperties: false
          description: "Once the job has a result: the car's GG envelope (Vehicle::gg_envelope: downforce, drag, the friction ellipse, traction, drive, power and brake forces) at four speeds from the line's slowest to its fastest."
          required: [speed_range_mps, envelopes]
          properties:
            speed_range_mps: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
            envelopes:
              type: array
              items:
                type: object
                additionalProperties: false
                required: [speed_mps, points]
                properties:
                  speed_mps: {type: number}
                  points: {type: array, description: "A closed polygon of [lateral, longitudinal] accelerations (m/s^2).", items: {$ref: "#/components/schemas/XY"}}
        braking_points:
          type: array
          description: "Once the job has a result: where the line's braking zones start (runs of falling speed that lose at least 2 m/s or 5 %, 10 % below 10 m/s)."
          items:
            type: object
            additionalProperties: false
            required: [index, s_m, speed_mps]
            properties:
              index: {type: integer, minimum: 0, description: "Index into the racing line's points."}
              s_m: {type: number}
              speed_mps: {type: number}
        links:
          type: object
          additionalProperties: false
          required: [self, job, plots]
          properties:
            self: {type: string}
            job: {type: string}
            plots:
              type: object
              additionalProperties: {type: string}
    LineSide:
      type: object
      additionalProperties: false
      required: [id, track, vehicle, method, acquisition, margin_m, mode, lap_time_s, length_m, line]
      properties:
        id: {type: string, format: uuid}
        track: {type: string}
        vehicle: {type: string}
        method: {type: string, enum: [bo, mincurv, mintime, auto]}
        acquisition: {type: string, enum: [ei, nei, random]}
        margin_m: {type: number}
        mode: {type: string, enum: [standing, flying]}
        lap_time_s: {type: number, description: "Lap time along the line's own points (s)."}
        length_m: {type: number}
        line: {type: array, description: "The line's points in race order.", items: {$ref: "#/components/schemas/XY"}}
    LineComparison:
      type: object
      additionalProperties: false
      required: [track, track_length_m, distance_m, delta_s, speed_a_mps, speed_b_mps, lap_time_a_s, lap_time_b_s, sectors, a, b, links]
      properties:
        track: {type: string}
        track_length_m: {type: number, description: "Length of the center line's closed loop (m)."}
        distance_m: {type: array, description: "The common axis: 501 distances along the center line, 0 to track_length_m.", items: {type: number}}
        delta_s: {type: array, description: "Time of b minus time of a at each distance (s): positive where b is behind.", items: {type: number}}
        speed_a_mps: {type: array, items: {type: number}}
        speed_b_mps: {type: array, items: {type: number}}
        lap_time_a_s: {type: number}
        lap_time_b_s: {type: number}
        sectors:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [from_m, to_m, a_s, b_s, delta_s]
            properties:
              from_m: {type: number}
              to_m: {type: number}
              a_s: {type: number}
              b_s: {type: number}
              delta_s: {type: number}
        a: {$ref: "#/components/schemas/LineSide"}
        b: {$ref: "#/components/schemas/LineSide"}
        links:
          type: object
          additionalProperties: false
          required: [svg, a, b]
          properties:
            svg: {type: string}
            a: {type: string}
            b: {type: string}
    Defaults:
      type: object
      additionalProperties: false
      required: [method, methods]
      properties:
        method: {type: string, description: "The method of a job that names none."}
        methods:
          type: object
          description: "Per method (bo, auto, mincurv, mintime): its resolved options with `iterations` the budget and `evaluations` the most a run reports."
          additionalProperties:
            type: object
            required: [method, initial, iterations, seed, points, fine_points, lap, tolerance_s, evaluations]
            properties:
              method: {type: string}
              acquisition: {type: string}
              initial: {type: integer}
              iterations: {type: integer}
              evaluations: {type: integer}
              seed: {type: integer}
              nodes: {type: integer, nullable: true}
              points: {type: integer}
              fine_points: {type: integer}
              lap: {type: string}
              margin_m: {type: number}
              margin_source: {type: string}
              containment: {type: boolean}
              patience: {type: integer, nullable: true}
              tolerance_s: {type: number}
    Point:
      type: array
      description: "[x, y] (m), each within ±1e7 m."
      items: {type: number, minimum: -10000000, maximum: 10000000}
      minItems: 2
      maxItems: 2
    WidthPair:
      type: array
      description: "[left, right] distance from the center line to the edges (m)."
      items: {type: number, minimum: 0.001, maximum: 1000}
      minItems: 2
      maxItems: 2
    TrackSpec:
      type: object
      description: "An inline track. Give exactly one of `width` and `widths` (they exclude each other)."
      additionalProperties: false
      required: [center_line]
      not: {required: [width, widths]}
      properties:
        name: {type: string}
        closed: {type: boolean, nullable: true, description: "Must be true if given."}
        center_line: {type: array, items: {$ref: "#/components/schemas/Point"}, minItems: 4, maxItems: 10000, description: "At least 4 points and at most 10,000 (a real circuit has about 1,000; more get 422 naming `track.center_line`), race order; the loop closes implicitly."}
        width: {type: number, minimum: 0.001, maximum: 1000, description: "Constant total width (m); not with `widths`."}
        widths: {type: array, items: {$ref: "#/components/schemas/WidthPair"}, description: "[left, right] distances to the edges at every point (m); not with `width`."}
        nodes: {type: array, items: {type: integer, minimum: 0}, description: "Node indices into the center line, increasing; empty or absent to place them by curvature."}
        scale: {type: number, minimum: 0, exclusiveMinimum: true, maximum: 1, description: "Fraction of the half-width a node may move, in (0, 1]; default 0.95."}
        source: {type: string}
        vehicle: {type: string}
    Track:
      type: object
      additionalProperties: false
      required: [name, closed, center_line, widths, nodes, scale, source]
      properties:
        name: {type: string}
        closed: {type: boolean}
        center_line: {type: array, items: {$ref: "#/components/schemas/Point"}}
        widths: {type: array, items: {$ref: "#/components/schemas/WidthPair"}}
        nodes: {type: array, items: {type: integer}}
        scale: {type: number}
        source: {type: string}
    TrackSummary:
      type: object
      additionalProperties: false
      required: [name, length_m, points, nodes, nodes_placed, source, links]
      properties:
        name: {type: string}
        length_m: {type: number}
        points: {type: integer}
        nodes: {type: integer}
        nodes_placed: {type: boolean, description: "The track has no nodes of its own; they are placed by curvature."}
        source: {type: string}
        links: {$ref: "#/components/schemas/SelfLink"}
    SelfLink:
      type: object
      additionalProperties: false
      required: [self]
      properties:
        self: {type: string}
    TrackList:
      type: object
      additionalProperties: false
      required: [tracks]
      properties:
        tracks: {type: array, items: {$ref: "#/components/schemas/TrackSummary"}}
    Vehicle:
      type: object
      additionalProperties: false
      required: [mass, lf, lr]
      description: "A point-mass car on a friction circle. Ranges are those the solver handles: values outside are refused (422 naming the field)."
      properties:
        name: {type: string}
        mass: {type: number, minimum: 0.001, maximum: 100000, description: "Mass (kg), from 0.001 to 1e5."}
        lf: {type: number, minimum: 0.001, maximum: 100, description: "Centre of gravity to front axle (m)."}
        lr: {type: number, minimum: 0.001, maximum: 100, description: "Centre of gravity to rear axle (m)."}
        mu: {type: number, minimum: 0.01, maximum: 10, description: "Friction coefficient, default 1."}
        g: {type: number, minimum: 0.1, maximum: 100, description: "Gravity (m/s^2), default 9.81."}
        mu_long: {type: number, nullable: true, minimum: 0.01, maximum: 10, description: "Longitudinal friction coefficient of the friction ellipse, default mu."}
        mu_lat: {type: number, nullable: true, minimum: 0.01, maximum: 10, description: "Lateral friction coefficient of the friction ellipse, default mu."}
        v_max: {type: number, nullable: true, minimum: 0.01, maximum: 1000, description: "Top speed (m/s); default none."}
        c_d_a: {type: number, nullable: true, minimum: 0.0001, maximum: 100, description: "Drag coefficient times frontal area (m^2): drag 0.5 rho c_d_a v^2; default none."}
        c_l_a: {type: number, nullable: true, minimum: 0.0001, maximum: 100, description: "Lift (downforce) coefficient times area (m^2): normal force m g + 0.5 rho c_l_a v^2; default none."}
        rho: {type: number, nullable: true, minimum: 0.01, maximum: 100, description: "Air density (kg/m^3), default 1.225."}
        drive_force_max: {type: number, nullable: true, minimum: 0.001, maximum: 10000000, description: "Largest driving force at the wheels (N); default none."}
        brake_force_max: {type: number, nullable: true, minimum: 0.001, maximum: 10000000, description: "Largest braking force (N); default none (grip only)."}
        power_max: {type: number, nullable: true, minimum: 0.001, maximum: 1000000000, description: "Largest power at the wheels (W); default none. The lap time is then a short sequence of convex solves (`convex_solves`)."}
        width: {type: number, nullable: true, minimum: 0.001, maximum: 1000, description: "Overall width of the car (m); default none (a point). A job without `options.margin_m` keeps the line half the width plus 5 % of it from the edges."}
        source: {type: string, nullable: true, description: "Where the figures come from."}
        combined_grip: {type: string, enum: [ellipse, diamond], description: "How longitudinal and lateral grip combine: ellipse, the friction ellipse (default); diamond, |F_long| / mu_long + |F_lat| / mu_lat <= N (TU Munich's calculator with its default dyn_model_exp 1)."}
    ActiveLimit:
      type: string
      description: "The constraint that holds the car: friction ellipse (grip), the diamond of a `combined_grip: diamond` car (diamond), rear-axle grip (traction), engine force (drive), engine power (power), brake force (brake), top speed (top_speed), or none within 0.1 % (a transition)."
      enum: [grip, diamond, traction, drive, power, brake, top_speed, none]
    VehicleList:
      type: object
      additionalProperties: false
      required: [vehicles]
      properties:
        vehicles: {type: array, items: {$ref: "#/components/schemas/Vehicle"}}
    OptimizeOptions:
      type: object
      additionalProperties: false
      description: "Every field optional; defaults as `raceline optimize` (given in the descriptions, not as `default`, so that generated clients keep the fields optional). `fine_points` must be at least `points`."
      properties:
        method: {type: string, enum: [bo, mincurv, mintime, auto], description: "How the line is found. bo: the paper's Bayesian optimisation of node offsets; mincurv: the minimum-curvature line on offset lines; mintime: minimum lap time by L-BFGS with the exact gradient, then the joint polish (the line, on twice its control values where the cap of 600 leaves room, and its speeds as one nonlinear program, Newton's method); auto: mincurv then mintime on a flying lap; on a standing start bo (the track's own nodes, the paper's budget), then mintime from the faster of its line and the minimum-curvature line, returning the faster line. mincurv and mintime need lap flying. For the offset-line methods (auto included) `iterations` is the L-BFGS budget (default 300; for auto on a standing start 102 000 path points' worth, 125 to 270 iterations by the track's points; the joint polish after it takes at most 200 Newton iterations), `nodes` the number of B-spline control values (12 to 600), and the path points follow from the track (four per control value; eight in the polish, the last half of the budget). Default auto."}
        acquisition: {type: string, enum: [ei, nei, random], description: "Default ei."}
        initial: {type: integer, minimum: 1, maximum: 1000, description: "Default 10."}
        iterations: {type: integer, nullable: true, minimum: 0, maximum: 10000, description: "bo: candidates after the initial ones, default 100; the other methods: descent iterations, default 300 (for auto on a standing start, after bo's 100, 125 to 270 by the track: 102 000 path points over the iterations). A run's evaluations are bounded by the server's --max-evaluations (auto on a standing start counts 270 for its default). A stored job reports the value used; left to its default on auto with a standing start it stays null (the track's frame sets it), and the result's options report it."}
        seed: {type: integer, minimum: 0, description: "Default 0."}
        nodes: {type: integer, nullable: true, minimum: 3, maximum: 600, description: "bo: 3 to 60 nodes; offset-line methods: 12 to 600 control values."}
        points: {type: integer, minimum: 10, maximum: 5000, description: "Default 100."}
        fine_points: {type: integer, minimum: 10, maximum: 20000, description: "Points of the final re-evaluation; at least `points`; default 1000."}
        lap: {type: string, nullable: true, enum: [standing, flying, null], description: "Default standing for bo (the paper's), flying for the other methods. A stored job reports the value used."}
        margin_m: {type: number, minimum: 0, maximum: 1000, description: "Distance the line keeps from the edges (m); default half the vehicle's `width` plus 5 % of it (the whole car on the track), 0 for a vehicle without a width."}
        margin_source: {type: string, enum: [options, vehicle_width, none], readOnly: true, description: "Where margin_m comes from (set by the server, refused in a request): given in the options, the vehicle's width, or neither (0)."}
        containment: {type: boolean, description: "Default true."}
        patience: {type: integer, nullable: true, minimum: 1}
        tolerance_s: {type: number, minimum: 0, description: "Default 0.0001."}
        effort: {type: string, enum: [low, normal, high], description: "Time auto spends for a line closer to the optimum: low, one start (the minimum-curvature line; on a standing start also the paper's search's line); normal, several starts (besides those the center line, the shortest path and Latin-hypercube perturbations of the minimum-curvature line), each a short descent on the coarsest level, the fastest descended in full; high, more starts and longer coarse descents. The result's `search` reports the starts. Default normal."}
        trials: {type: integer, minimum: 1, maximum: 100, description: "Jobs only: makes the job a comparison of `arms` (default: the base options alone) over this many seeds: seed, seed + 1, ..."}
    Arm:
      type: object
      additionalProperties: false
      description: "One arm of a comparison: the options it changes from the job's (any but `seed` and `trials`), under a name."
      properties:
        name: {type: string, pattern: "^[A-Za-z0-9._=-]{1,64}$", description: "Its name in results and URLs, unique; default made from its options: `ei` for {acquisition: ei}, `nodes=8_acquisition=random` otherwise, `base` for none."}
        options: {$ref: "#/components/schemas/OptimizeOptions"}
    Comparison:
      type: object
      additionalProperties: false
      description: "What a comparison job runs: `trials` seeds of every arm."
      required: [trials, arms]
      properties:
        trials: {type: integer}
        arms: {type: array, items: {$ref: "#/components/schemas/Arm"}}
    TrialRun:
      type: object
      additionalProperties: false
      required: [seed, lap_time_s, lap_time_fine_s, min_edge_distance_m, evaluations, wall_time_s]
      properties:
        seed: {type: integer}
        lap_time_s: {type: number}
        lap_time_fine_s: {type: number}
        min_edge_distance_m: {type: number}
        evaluations: {type: integer}
        wall_time_s: {type: number}
    ConvergenceBand:
      type: object
      additionalProperties: false
      description: "One arm over its seeds. `mean`, `lower`, `upper`: index i is after the initial candidates and i more evaluations; null where a run had no feasible line yet."
      required: [arm, options, acquisition, mean, lower, upper, final_mean_s, final_ci95_s, final_fine_mean_s, mean_wall_time_s, runs, best_seed]
      properties:
        arm: {type: string}
        options: {$ref: "#/components/schemas/OptimizeOptions"}
        acquisition: {type: string, enum: [ei, nei, random]}
        mean: {type: array, items: {type: number, nullable: true}}
        lower: {type: array, items: {type: number, nullable: true}}
        upper: {type: array, items: {type: number, nullable: true}}
        final_mean_s: {type: number}
        final_ci95_s: {type: number, description: "Half-width of the t-based 95 % confidence interval of the mean."}
        final_fine_mean_s: {type: number}
        mean_wall_time_s: {type: number}
        runs: {type: array, items: {$ref: "#/components/schemas/TrialRun"}}
        best_seed: {type: integer}
        failures: {type: array, items: {type: string}, description: "Runs without a feasible line, left out of the statistics."}
    TrialsReport:
      type: object
      additionalProperties: false
      required: [track, trials, bands]
      properties:
        track: {type: string}
        trials: {type: integer}
        bands: {type: array, items: {$ref: "#/components/schemas/ConvergenceBand"}}
        links:
          type: object
          description: "On `/v1/jobs/{id}/comparison` only."
          properties:
            job: {type: string}
            arms: {type: string}
            convergence: {type: string}
    ArmList:
      type: object
      additionalProperties: false
      required: [id, arms]
      properties:
        id: {type: string, format: uuid}
        arms:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [name, options, trials, final_mean_s, final_ci95_s, best, links]
            properties:
              name: {type: string}
              options: {$ref: "#/components/schemas/OptimizeOptions"}
              trials: {type: integer, description: "Runs with a feasible line."}
              final_mean_s: {type: number}
              final_ci95_s: {type: number}
              best:
                type: object
                additionalProperties: false
                required: [seed, lap_time_s, lap_time_fine_s, min_edge_distance_m]
                properties:
                  seed: {type: integer}
                  lap_time_s: {type: number}
                  lap_time_fine_s: {type: number}
                  min_edge_distance_m: {type: number, nullable: true}
              links:
                type: object
                required: [raceline]
                properties:
                  raceline: {type: string}
    TrackRef:
      description: "A built-in track name (see `/v1/tracks`), an inline track, or the text of a track CSV."
      oneOf:
        - {type: string}
        - {$ref: "#/components/schemas/TrackSpec"}
        - {$ref: "#/components/schemas/TrackCsv"}
    TrackCsv:
      type: object
      additionalProperties: false
      required: [csv]
      description: "A track file's text as `raceline` reads it: TUM's columns x_m, y_m, w_tr_right_m, w_tr_left_m (by name where there is a header, with or without `#`; `,`, `;` or tab separated; a last row repeating the first point is left out). Stored as the inline track it makes."
      properties:
        name: {type: string}
        csv: {type: string}
    VehicleRef:
      description: "A built-in vehicle name (`orca`, `f110`, `fs`, `gt`, `openwheel`), or an inline vehicle."
      oneOf:
        - {type: string}
        - {$ref: "#/components/schemas/Vehicle"}
    JobRequest:
      type: object
      additionalProperties: false
      required: [track, vehicle]
      properties:
        track: {$ref: "#/components/schemas/TrackRef"}
        vehicle: {$ref: "#/components/schemas/VehicleRef"}
        options: {$ref: "#/components/schemas/OptimizeOptions"}
        arms:
          type: array
          minItems: 1
          maxItems: 16
          description: "The arms of a comparison (with `options.trials`)."
          items: {$ref: "#/components/schemas/Arm"}
    Links:
      type: object
      additionalProperties: false
      required: [self, events, raceline]
      properties:
        self: {type: string}
        events: {type: string}
        raceline: {type: string}
        comparison: {type: string, description: "Comparison jobs (on `GET /v1/jobs/{id}`)."}
        arms: {type: string, description: "Comparison jobs (on `GET /v1/jobs/{id}`)."}
    JobAccepted:
      type: object
      additionalProperties: false
      required: [id, status, links]
      properties:
        id: {type: string, format: uuid}
        status: {type: string, enum: [queued]}
        links: {$ref: "#/components/schemas/Links"}
    Progress:
      type: object
      additionalProperties: false
      required: [evaluations, total, best_lap_time_s]
      properties:
        evaluations: {type: integer}
        total: {type: integer}
        best_lap_time_s: {type: number, nullable: true, description: "The best lap of the evaluations so far; once the job has a result, the result line's lap time (a descent's coarse levels time their lines on their own samples, and their records can lie below it)."}
    Timings:
      type: object
      additionalProperties: false
      required: [created_at, started_at, finished_at, queued_s, run_s]
      properties:
        created_at: {type: string, format: date-time}
        started_at: {type: string, format: date-time, nullable: true}
        finished_at: {type: string, format: date-time, nullable: true}
        queued_s: {type: number, nullable: true}
        run_s: {type: number, nullable: true}
    JobError:
      type: object
      nullable: true
      additionalProperties: false
      required: [code, message]
      properties:
        code: {type: string, enum: [time_limit, no_feasible_line, invalid_job, storage, internal]}
        message: {type: string}
    JobSummary:
      type: object
      additionalProperties: false
      required: [id, status, track, vehicle, progress, timings, attempts, error, links]
      properties:
        id: {type: string, format: uuid}
        status: {$ref: "#/components/schemas/JobStatus"}
        track: {type: string}
        vehicle: {type: string}
        progress: {$ref: "#/components/schemas/Progress"}
        timings: {$ref: "#/components/schemas/Timings"}
        attempts: {type: integer, description: "Times a worker started the job (more than 1 after a restart)."}
        error: {$ref: "#/components/schemas/JobError"}
        links: {$ref: "#/components/schemas/Links"}
        summary: {$ref: "#/components/schemas/JobSummaryLine"}
    JobSummaryLine:
      type: object
      additionalProperties: false
      description: "What tells a job from its neighbours in a list."
      properties:
        method: {type: string, nullable: true, description: "Its method (of a comparison: the base options'; its arms may change it)."}
        acquisition: {type: string, nullable: true}
        margin_m: {type: number, nullable: true}
        arms: {type: array, nullable: true, description: "A comparison's arm names; null for a single run.", items: {type: string}}
        trials: {type: integer, nullable: true}
    Job:
      type: object
      additionalProperties: false
      required: [id, status, track, vehicle, progress, timings, attempts, error, links, options, result]
      properties:
        id: {type: string, format: uuid}
        status: {$ref: "#/components/schemas/JobStatus"}
        track: {type: string}
        vehicle: {type: string}
        progress: {$ref: "#/components/schemas/Progress"}
        timings: {$ref: "#/components/schemas/Timings"}
        attempts: {type: integer}
        error: {$ref: "#/components/schemas/JobError"}
        links: {$ref: "#/components/schemas/Links"}
        summary: {$ref: "#/components/schemas/JobSummaryLine"}
        options: {$ref: "#/components/schemas/OptimizeOptions"}
        comparison: {$ref: "#/components/schemas/Comparison"}
        result: {$ref: "#/components/schemas/JobResult"}
    JobList:
      type: object
      additionalProperties: false
      required: [jobs, total, limit, offset, next]
      properties:
        jobs: {type: array, items: {$ref: "#/components/schemas/JobSummary"}}
        total: {type: integer}
        limit: {type: integer}
        offset: {type: integer}
        next: {type: string, nullable: true, description: "The next page, null on the last."}
    Containment:
      type: object
      nullable: true
      description: "How the line sits in the track; null where there is no track to check against (a `path` without `track`)."
      required: [excursion_m, min_edge_distance_m, worst_point]
      properties:
        excursion_m: {type: number}
        min_edge_distance_m: {type: number}
        worst_point: {type: integer}
    SolveStatus:
      type: string
      enum: [optimal, optimal_inaccurate, max_iterations, max_time, numerical_error]
    SolveStatusOrNull:
      type: string
      nullable: true
      description: "The solver's status, null where the solver did not run."
      enum: [optimal, optimal_inaccurate, max_iterations, max_time, numerical_error, null]
    NodeMarker:
      type: object
      description: "The best offsets after a number of evaluations beyond the initial ones."
      required: [after, w, lap_time_s]
      properties:
        after: {type: integer}
        w: {type: array, items: {type: number}}
        lap_time_s: {type: number}
    JobResult:
      type: object
      nullable: true
      description: "The optimiser's result without `history` (the events) and `raceline` (its own route); present when done, and for cancelled or timed-out jobs that had found a line. For a comparison: the best run over all arms and seeds, with the report under `comparison`."
      required: [lap_time_s, lap_time_fine_s, fine_status, w, nodes, bounds, best_index, containment, node_markers, stop_reason, wall_time_s, options]
      properties:
        lap_time_s: {type: number}
        lap_time_fine_s: {type: number, description: "The best line re-timed at the points of the returned racing line: fine_points for bo; for the other methods at least 16 points per control value (twice the polish's), and 4x more while the time on a 4x finer grid differs by more than 0.1 % (up to 80000 points)."}
        lap_time_check_s: {type: number, nullable: true, description: "The same line on a grid 4x finer than the returned line's: how far lap_time_fine_s is from the continuous line's time. Null where that grid would exceed 80000 points. The job's `progress.best_lap_time_s` once done is this (else lap_time_fine_s): the lap time to show first."}
        warnings: {type: array, items: {type: string}, description: "Figures of the vehicle that are possible but unlikely for its class or the track's scale (a unit mistake: power in kW, speed in km/h, a car of another scale)."}
        fine_status: {$ref: "#/components/schemas/SolveStatus"}
        w: {type: array, items: {type: number}}
        nodes: {type: array, items: {type: integer}}
        bounds: {type: array, items: {type: array, items: {type: number}}}
        best_index: {type: integer}
        containment: {$ref: "#/components/schemas/Containment"}
        node_markers: {type: array, items: {$ref: "#/components/schemas/NodeMarker"}}
        stop_reason: {type: string, enum: [budget, converged, cancelled]}
        wall_time_s: {type: number}
        options: {$ref: "#/components/schemas/OptimizeOptions"}
        search_space: {type: string, enum: [nodes, offsets], description: "The space the run searched: `nodes`, the paper's lateral offsets at the track's nodes (`bo` where its center candidate stays on the track); `offsets`, control values of a cubic B-spline of the lateral offset from a reference curve (mincurv, mintime, auto; and `bo` on a track without the paper's nodes whose center candidate leaves it, e.g. a full-size circuit, searching around the minimum-curvature line)."}
        comparison: {$ref: "#/components/schemas/TrialsReport"}
        search: {$ref: "#/components/schemas/SearchReport"}
    SearchReport:
      type: object
      additionalProperties: false
      required: [starts, winner, controls, points]
      description: "The starts of auto's global layer (absent where the run had one start): each start's lap time after its short descent on one coarse grid (they compare among themselves, not with the run's lap time), and the start the full descent went on from."
      properties:
        starts:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [label, initial_lap_time_s, lap_time_s, evaluations]
            properties:
              label: {type: string, description: "mincurv, bo, center, shortest, lhs-1, lhs-2, ..., explorer (the paper's search over long-wave changes of the best start, each line descended briefly)"}
              initial_lap_time_s: {type: number, nullable: true, description: "Lap time of the start itself on the search's grid (s); null where Algorithm 1 found no optimum."}
              lap_time_s: {type: number, nullable: true, description: "Lap time after its short descent on the search's grid (s)."}
              evaluations: {type: integer, minimum: 1, description: "Evaluations it took: its start and its descent's iterations."}
        winner: {type: string, description: "Label of the start the full descent went on from."}
        controls: {type: integer, minimum: 1, description: "Control values of the coarse level the starts were descended on."}
        points: {type: integer, minimum: 1, description: "Path points of that level's grid."}
    Evaluation:
      type: object
      required: [index, w, lap_time_s, status, solver_status, excursion_m, min_edge_distance_m, best_lap_time_s, acquisition_value, wall_time_s]
      properties:
        index: {type: integer}
        w: {type: array, items: {type: number}}
        lap_time_s: {type: number, nullable: true}
        status: {type: string, enum: [ok, off_track, solver_not_optimal, failed]}
        solver_status: {$ref: "#/components/schemas/SolveStatusOrNull"}
        excursion_m: {type: number, description: "Distance past the edges less the margin (m), 0 inside."}
        min_edge_distance_m: {type: number, nullable: true, description: "Smallest distance of the line to either edge (m, negative outside); null where the line could not be built or containment is off."}
        best_lap_time_s: {type: number, nullable: true}
        acquisition_value: {type: number, nullable: true}
        wall_time_s: {type: number}
        message: {type: string}
        resume: {$ref: "#/components/schemas/ResumeState"}
        run: {$ref: "#/components/schemas/RunTag"}
    RunTag:
      type: object
      description: "The run of a comparison an evaluation belongs to; `index` counts within the run (the evaluation's own `index` over the comparison)."
      required: [arm, trial, seed, index]
      properties:
        arm: {type: string}
        trial: {type: integer}
        seed: {type: integer}
        index: {type: integer}
    ResumeState:
      type: object
      description: "The search's state after proposing the candidate (bo): a resumed job takes stored evaluations without proposing them again."
      required: [rng_word_pos, warm, warm_c]
      properties:
        rng_word_pos: {type: integer, minimum: 0}
        warm: {$ref: "#/components/schemas/HyperparametersOrNull"}
        warm_c: {$ref: "#/components/schemas/HyperparametersOrNull"}
        fitted_at: {type: integer, nullable: true, minimum: 0, description: "Training points of the lap-time GP's last hyperparameter fit (the models since extend its factorisation); null before the first fit, or in a job stored before fits were spaced out."}
        fitted_at_c: {type: integer, nullable: true, minimum: 0, description: "The same for the edge-distance GP."}
    HyperparametersOrNull:
      type: object
      nullable: true
      required: [log_lengthscales, log_outputscale, log_noise, mean]
      properties:
        log_lengthscales: {type: array, items: {type: number}}
        log_outputscale: {type: number}
        log_noise: {type: number}
        mean: {type: number}
    ProgressEvent:
      type: object
      description: "Data of an `evaluation` event."
      additionalProperties: false
      required: [seq, evaluation, lap_time_s, best_lap_time_s, elapsed_s]
      properties:
        seq: {type: integer, description: "Sequence number, the SSE id; the evaluation's index."}
        evaluation: {$ref: "#/components/schemas/Evaluation"}
        lap_time_s: {type: number, nullable: true}
        best_lap_time_s: {type: number, nullable: true}
        elapsed_s: {type: number, description: "Seconds since the job started (earlier runs of a resumed job included); in a comparison, since its run started."}
        arm: {type: string, description: "Comparison jobs: the arm of the evaluation's run."}
        trial: {type: integer, description: "Comparison jobs: its trial."}
        seed: {type: integer, description: "Comparison jobs: its seed."}
    StreamEvent:
      type: object
      description: "One Server-Sent Event of a job's stream, as an EventSource sees it."
      properties:
        event: {type: string, enum: [evaluation, done, failed, cancelled]}
        id: {type: string, description: "The evaluation's index; for the final event, one past the last evaluation's."}
        data: {type: string, description: "JSON: a `ProgressEvent` for `evaluation`, a `FinalEvent` for the final event."}
        retry: {type: integer, description: "Reconnection delay (ms), sent first."}
    FinalEvent:
      type: object
      description: "Data of the final `done`, `failed` or `cancelled` event; its SSE id is one past the last evaluation's."
      additionalProperties: false
      required: [status, evaluations, best_lap_time_s, error, links]
      properties:
        status: {type: string, enum: [done, failed, cancelled]}
        evaluations: {type: integer}
        best_lap_time_s: {type: number, nullable: true, description: "The result line's lap time where the job has a result, else the best lap of its evaluations."}
        error: {$ref: "#/components/schemas/JobError"}
        links: {$ref: "#/components/schemas/Links"}
    RacingLinePoint:
      type: object
      required: [s_m, x_m, y_m, heading_rad, curvature_radpm, speed_mps, time_s, accel_long_mps2, accel_lat_mps2]
      properties:
        active_limit: {$ref: "#/components/schemas/ActiveLimit"}
        s_m: {type: number}
        x_m: {type: number}
        y_m: {type: number}
        heading_rad: {type: number}
        curvature_radpm: {type: number}
        speed_mps: {type: number}
        time_s: {type: number}
        accel_long_mps2: {type: number}
        accel_lat_mps2: {type: number}
    RacingLine:
      type: object
      required: [mode, lap_time_s, points]
      properties:
        mode: {type: string, enum: [standing, flying]}
        lap_time_s: {type: number}
        length_m: {type: number, description: "Length of the line (m); for a flying lap the closed loop's."}
        points: {type: array, items: {$ref: "#/components/schemas/RacingLinePoint"}}
    LaptimeRequest:
      type: object
      additionalProperties: false
      required: [vehicle]
      description: "`path` and `offsets` exclude each other; `points` applies to `offsets` (and the center line). `offsets`, `path`, `points`, `lap` and `nodes` given as null count as absent."
      not: {required: [path, offsets]}
      properties:
        track:
          description: "Needed unless `path` is given; with `path`, used for the containment check."
          allOf:
            - {$ref: "#/components/schemas/TrackRef"}
        vehicle: {$ref: "#/components/schemas/VehicleRef"}
        offsets: {type: array, nullable: true, items: {type: number}, description: "One offset per node (m), positive to the left; not with `path`."}
        path: {type: array, nullable: true, items: {$ref: "#/components/schemas/Point"}, minItems: 4, maxItems: 2000, description: "The path's points: at least 4 (6 for a flying lap: the finite differences need them), at most 2000; not with `offsets`."}
        points: {type: integer, nullable: true, minimum: 10, maximum: 2000, description: "Default 100."}
        lap: {type: string, nullable: true, enum: [standing, flying, null], description: "Default standing."}
        nodes: {type: integer, nullable: true, minimum: 3, maximum: 60}
    LaptimeResponse:
      type: object
      required: [lap_time_s, status, iterations, convex_solves, solver, solver_fallbacks, mode, s_m, speed_mps, time_s, force_long_n, force_lat_n, accel_long_mps2, accel_lat_mps2, segment_time_s, segment_speed_mps, segment_curvature_radpm, active_limit, track, vehicle, w, x_m, y_m, containment]
      properties:
        lap_time_s: {type: number}
        status: {$ref: "#/components/schemas/SolveStatus"}
        iterations: {type: integer, description: "Interior-point iterations, summed over the convex solves."}
        convex_solves: {type: integer, description: "1, or with power_max the solve without the power limit plus one per tangent of it."}
        solver: {type: string, enum: [reduced, banded, clarabel], description: "The method that gave the (last) convex solve's answer: reduced (the default: an interior-point method in the squared speeds alone, its answer certified by the KKT conditions), or banded / clarabel (the conic program) where the methods before it gave no certified answer."}
        solver_fallbacks: {type: integer, minimum: 0, description: "Convex solves whose first method gave no certified answer (solved by a later one instead)."}
        active_limit: {type: array, items: {$ref: "#/components/schemas/ActiveLimit"}, description: "The limit at every point (that of the segment starting there)."}
        mode: {type: string, enum: [standing, flying]}
        s_m: {type: array, items: {type: number}}
        speed_mps: {type: array, items: {type: number}}
        time_s: {type: array, items: {type: number}}
        force_long_n: {type: array, items: {type: number}}
        force_lat_n: {type: array, items: {type: number}}
        accel_long_mps2: {type: array, items: {type: number}}
        accel_lat_mps2: {type: array, items: {type: number}}
        segment_time_s: {type: array, items: {type: number}}
        segment_speed_mps: {type: array, items: {type: number}}
        segment_curvature_radpm: {type: array, items: {type: number}}
        track: {type: string, nullable: true}
        vehicle: {$ref: "#/components/schemas/Vehicle"}
        w: {type: array, items: {type: number}, nullable: true}
        x_m: {type: array, items: {type: number}}
        y_m: {type: array, items: {type: number}}
        containment: {$ref: "#/components/schemas/Containment"}
        resolution:
          type: object
          description: "The points the path was timed at and why: given (the request's `points`, or a path's own), converged (chosen: within 0.05 % of half as many points), capped (chosen, at 32000 points)."
          required: [source, points]
          properties:
            source: {type: string, enum: [given, converged, capped]}
            points: {type: integer}
            change_from_half: {type: number}
