//! Comparison jobs over HTTP: `options.trials` seeds of several arms as one
//! job, against the CLI's comparison (`--acquisition ei,random --trials 3`)
//! and the library's, through a kill -9 in the middle, with the per-arm
//! routes and the refusals that name the field at fault.

mod api_support;

use api_support::*;
use raceline::laptime::{min_lap_time, LapMode};
use raceline::optimize::{run_comparison, Arm, Comparison, Method, OptimizeOptions};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::process::Command;
use std::time::Duration;

/// Initial candidates and iterations per run: small, so that 6 runs take seconds.
const INITIAL: usize = 5;
const ITERATIONS: usize = 15;
const PER_RUN: u64 = (INITIAL + ITERATIONS) as u64;

/// EI against random search on UCB, 3 seeds from `seed`, `iterations` after
/// the initial candidates.
fn ei_vs_random(seed: u64, iterations: usize) -> Value {
    json!({
        "track": "UCB",
        "vehicle": "f110",
        "options": {"trials": 3, "initial": INITIAL, "iterations": iterations, "seed": seed, "fine_points": 200},
        "arms": [{"options": {"acquisition": "ei"}}, {"options": {"acquisition": "random"}}],
    })
}

/// The CSV table without its last column (wall seconds per run).
fn without_wall_column(csv: &str) -> Vec<String> {
    csv.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_string())
        .collect()
}

#[test]
fn a_comparison_job_gives_the_clis_numbers_bit_for_bit() {
    let server = Server::own(&["--workers", "1"], &[]);
    let id = submit(&server, &ei_vs_random(3, ITERATIONS));
    let job = wait_terminal(&server, &id, Duration::from_secs(300));
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["progress"]["total"], 6 * PER_RUN);
    assert_eq!(job["comparison"]["trials"], 3);
    assert_eq!(job["links"]["arms"], format!("/v1/jobs/{id}/arms"));

    // The CLI, with the same options, in its own process.
    let dir = temp_dir();
    let (out, csv) = (dir.join("report.json"), dir.join("table.csv"));
    let run = Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(["optimize", "--track", "UCB", "--vehicle", "f110"])
        .args(["--acquisition", "ei,random", "--trials", "3", "--seed", "3"])
        .args(["--initial", &INITIAL.to_string()])
        .args(["--iterations", &ITERATIONS.to_string()])
        .args(["--fine-points", "200"])
        .arg("--out")
        .arg(&out)
        .arg("--csv")
        .arg(&csv)
        .output()
        .expect("run the CLI");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let cli: Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("report")).expect("report JSON");

    let served = get_json(&server, &format!("/v1/jobs/{id}/comparison"), 200);
    assert_eq!(
        served["links"]["convergence"],
        format!("/v1/jobs/{id}/plots/convergence.svg")
    );
    assert_eq!(without_wall_times(served.clone()), without_wall_times(cli));
    // The job's result carries the same report.
    assert_eq!(
        without_wall_times(job["result"]["comparison"].clone()),
        without_wall_times(served.clone())
    );

    // The table as CSV, row for row the CLI's but for the wall times.
    let (status, ct, text) = get_text(&server, &format!("/v1/jobs/{id}/comparison?format=csv"));
    assert_eq!(status, 200);
    assert!(ct.starts_with("text/csv"), "{ct}");
    let cli_csv = std::fs::read_to_string(&csv).expect("table");
    assert_eq!(without_wall_column(&text), without_wall_column(&cli_csv));
    assert_eq!(text.lines().count(), 3, "a header and one row per arm");
    let _ = std::fs::remove_dir_all(&dir);

    // One event per evaluation, run after run, each naming its run.
    let evs = events_of(&follow(&server, &id, None));
    assert_eq!(evs.len() as u64, 6 * PER_RUN);
    for (k, e) in evs.iter().enumerate() {
        let run = k as u64 / PER_RUN;
        let (arm, trial) = (["ei", "random"][run as usize / 3], run % 3);
        assert_eq!(e["seq"], k as u64);
        assert_eq!(e["arm"], arm, "event {k}");
        assert_eq!(e["trial"], trial);
        assert_eq!(e["seed"], 3 + trial);
        assert_eq!(e["evaluation"]["run"]["index"], k as u64 % PER_RUN);
        check_schema("ProgressEvent", e);
    }
    // The band after the last evaluation is the mean of the runs' last best.
    let bands = served["bands"].as_array().expect("bands");
    for (b, arm) in bands.iter().zip(["ei", "random"]) {
        let last: Vec<f64> = evs
            .iter()
            .filter(|e| e["arm"] == arm && e["evaluation"]["run"]["index"] == PER_RUN - 1)
            .map(|e| e["best_lap_time_s"].as_f64().expect("best"))
            .collect();
        assert_eq!(last.len(), 3);
        let mean = last.iter().sum::<f64>() / 3.0;
        let band_last = b["mean"].as_array().expect("mean").last().expect("last");
        assert!((band_last.as_f64().expect("mean") - mean).abs() < 1e-12);
    }

    // Each arm's best line over its seeds, timed afresh by Algorithm 1.
    let arms = get_json(&server, &format!("/v1/jobs/{id}/arms"), 200);
    let list = arms["arms"].as_array().expect("arms");
    assert_eq!(list.len(), 2);
    let mut fastest = (f64::INFINITY, String::new());
    for (a, band) in list.iter().zip(bands) {
        assert_eq!(a["best"]["seed"], band["best_seed"]);
        let best_run = band["runs"]
            .as_array()
            .expect("runs")
            .iter()
            .map(|r| r["lap_time_s"].as_f64().expect("lap"))
            .fold(f64::INFINITY, f64::min);
        assert_eq!(a["best"]["lap_time_s"].as_f64(), Some(best_run));
        let name = a["name"].as_str().expect("name");
        let line = get_json(&server, &format!("/v1/jobs/{id}/arms/{name}/raceline"), 200);
        let path: Vec<[f64; 2]> = line["points"]
            .as_array()
            .expect("points")
            .iter()
            .map(|p| [p["x_m"].as_f64().unwrap(), p["y_m"].as_f64().unwrap()])
            .collect();
        assert_eq!(path.len(), 200);
        let again = min_lap_time(&path, &Vehicle::f110(), LapMode::Standing).expect("laptime");
        let fine = a["best"]["lap_time_fine_s"].as_f64().expect("fine");
        assert!(
            (again.lap_time_s - fine).abs() < 1e-6 * fine,
            "{name}: {} vs {fine}",
            again.lap_time_s
        );
        if best_run < fastest.0 {
            fastest = (best_run, name.to_string());
        }
        let (status, ct, text) = get_text(
            &server,
            &format!("/v1/jobs/{id}/arms/{name}/raceline?format=csv"),
        );
        assert_eq!(status, 200);
        assert!(ct.starts_with("text/csv"));
        assert_eq!(text.lines().count(), 201, "a header and 200 points");
    }
    // The job's own line is the fastest arm's.
    let overall = get_json(&server, &format!("/v1/jobs/{id}/raceline"), 200);
    let of_arm = get_json(
        &server,
        &format!("/v1/jobs/{id}/arms/{}/raceline", fastest.1),
        200,
    );
    assert_eq!(overall, of_arm);
    assert_eq!(job["result"]["lap_time_s"].as_f64(), Some(fastest.0));

    // The convergence plot draws a band per arm.
    let (status, ct, svg) = get_text(&server, &format!("/v1/jobs/{id}/plots/convergence.svg"));
    assert_eq!(status, 200);
    assert!(ct.starts_with("image/svg+xml"));
    let doc = roxmltree::Document::parse(&svg).expect("SVG parses");
    let texts: Vec<&str> = doc.descendants().filter_map(|n| n.text()).collect();
    for arm in ["ei", "random"] {
        assert!(
            texts
                .iter()
                .any(|t| t.trim().starts_with(&format!("{arm}: "))),
            "no legend entry {arm}"
        );
    }

    // Routes of a comparison on a job of one run, and unknown arms.
    let single = submit(
        &server,
        &json!({"track": "UCB", "vehicle": "f110", "options": small_options(1)}),
    );
    wait_terminal(&server, &single, Duration::from_secs(60));
    let e = get_json(&server, &format!("/v1/jobs/{single}/comparison"), 404);
    assert!(e["error"]["message"]
        .as_str()
        .unwrap()
        .contains("not a comparison"));
    get_json(&server, &format!("/v1/jobs/{single}/arms"), 404);
    let e = get_json(&server, &format!("/v1/jobs/{id}/arms/nei/raceline"), 404);
    assert!(e["error"]["message"]
        .as_str()
        .unwrap()
        .contains("ei, random"));
}

#[test]
fn a_comparison_killed_mid_way_resumes_and_loses_nothing() {
    let dir = temp_dir();
    let mut first = Server::spawn(&dir, &["--workers", "1"], &[]);
    first.dir = None; // the second server owns the directory
                      // Longer runs than above, so that the kill comes well before the end.
    let iterations = 45;
    let per_run = (INITIAL + iterations) as u64;
    let id = submit(&first, &ei_vs_random(11, iterations));
    let follower = follow_in_background(&first, &id);
    // In the third run (EI, seed 13): two runs done, one half way.
    let kill_after = 2 * per_run + per_run / 2;
    wait_evaluations(&first, &id, kill_after, Duration::from_secs(120));
    first.kill();
    let before = events_of(&follower.join().expect("follower"));
    assert!(
        before.len() as u64 >= kill_after,
        "streamed before the kill"
    );

    let second = Server::spawn(&dir, &["--workers", "1"], &[]);
    let job = wait_terminal(&second, &id, Duration::from_secs(300));
    assert_eq!(job["status"], "done", "{job}");
    assert_eq!(job["attempts"], 2, "killed mid-job, resumed once");
    assert!(second.log().contains("resuming job"), "{}", second.log());

    // The library's comparison of the same seeds, uninterrupted.
    // The server's margin: the F1TENTH car's width.
    let base = OptimizeOptions {
        method: Method::Bo,
        initial: INITIAL,
        iterations: Some(iterations),
        seed: 11,
        fine_points: 200,
        ..OptimizeOptions::default()
    }
    .margin_for(&Vehicle::f110());
    let arms: Vec<Arm> = serde_json::from_value(
        json!([{"options": {"acquisition": "ei"}}, {"options": {"acquisition": "random"}}]),
    )
    .expect("arms");
    let comparison = Comparison { trials: 3, arms };
    let track = Track::builtin("UCB").expect("UCB");
    let expected = run_comparison(
        &track,
        &Vehicle::f110(),
        &base,
        &comparison,
        Some(2),
        &|_, _| {},
    )
    .expect("library comparison");
    let served = get_json(&second, &format!("/v1/jobs/{id}/comparison"), 200);
    assert_eq!(
        without_wall_times(served),
        without_wall_times(serde_json::to_value(&expected).expect("report"))
    );

    // Every event exactly once, and those streamed before the kill as they were.
    let evs = events_of(&follow(&second, &id, None));
    let seqs: Vec<u64> = evs
        .iter()
        .map(|e| e["seq"].as_u64().expect("seq"))
        .collect();
    assert_eq!(seqs, (0..6 * per_run).collect::<Vec<u64>>());
    for e in &before {
        let seq = e["seq"].as_u64().expect("seq") as usize;
        assert_eq!(e, &evs[seq], "event {seq} changed across the restart");
    }
}

#[test]
fn a_bad_comparison_is_refused_naming_the_field() {
    let server = Server::own(&["--workers", "1", "--max-evaluations", "200"], &[]);
    let refused = |body: Value| -> String {
        let r = client()
            .post(server.at("/v1/jobs"))
            .json(&body)
            .send()
            .expect("post");
        let (status, text) = checked("post", "/v1/jobs", r);
        assert_eq!(status, 422, "{text}");
        let v: Value = serde_json::from_str(&text).expect("json");
        v["error"]["field"].as_str().expect("field").to_string()
    };
    let with = |options: Value, arms: Value| json!({"track": "UCB", "vehicle": "f110", "options": options, "arms": arms});
    let ei = json!([{"options": {"acquisition": "ei"}}]);
    assert_eq!(
        refused(with(json!({"trials": 0}), ei.clone())),
        "options.trials"
    );
    assert_eq!(
        refused(with(json!({"trials": "x"}), ei.clone())),
        "options.trials"
    );
    assert_eq!(refused(with(json!({}), ei.clone())), "options.trials");
    assert_eq!(
        refused(with(
            json!({"trials": 2}),
            json!([{"name": "a"}, {"name": "b", "options": {"nodes": 1000}}])
        )),
        "arms[1].options.nodes"
    );
    assert_eq!(
        refused(with(
            json!({"trials": 2}),
            json!([{"options": {"seed": 4}}])
        )),
        "arms[0].options.seed"
    );
    assert_eq!(
        refused(with(
            json!({"trials": 2}),
            json!([{"options": {"nodez": 4}}])
        )),
        "arms[0].options.nodez"
    );
    assert_eq!(
        refused(with(
            json!({"trials": 2}),
            json!([{"name": "x"}, {"name": "x", "options": {"acquisition": "nei"}}])
        )),
        "arms[1].name"
    );
    // Each run within the server's limit on evaluations per job.
    assert_eq!(
        refused(with(
            json!({"trials": 2, "initial": 10}),
            json!([{"options": {"iterations": 500}}])
        )),
        "arms[0].options.iterations"
    );
    // An arm's method that cannot run on the base's standing lap.
    assert_eq!(
        refused(with(
            json!({"trials": 1, "lap": "standing"}),
            json!([{"options": {"method": "mincurv"}}])
        )),
        "arms[0].options.lap"
    );
}

#[test]
fn a_cancelled_comparison_stops_at_once_and_has_no_report() {
    let server = Server::own(&["--workers", "1"], &[]);
    // Long random-search runs (1000 points a line: 15-30 s a run, so that
    // the first cannot end before the cancel even on an idle machine): the
    // cancel comes in the first of them.
    let body = json!({
        "track": "UCB", "vehicle": "f110",
        "options": {"trials": 3, "initial": 3, "iterations": 900, "seed": 2, "points": 1000, "fine_points": 1000},
        "arms": [{"options": {"acquisition": "random"}}, {"options": {"acquisition": "ei"}}],
    });
    let id = submit(&server, &body);
    wait_evaluations(&server, &id, 20, Duration::from_secs(60));
    let r = client()
        .delete(server.at(&format!("/v1/jobs/{id}")))
        .send()
        .expect("cancel");
    let (status, _) = checked("delete", &format!("/v1/jobs/{id}"), r);
    assert_eq!(status, 202);
    let job = wait_terminal(&server, &id, Duration::from_secs(60));
    assert_eq!(job["status"], "cancelled", "{job}");
    assert!(job["result"].is_null(), "{job}");
    // Stopped within the first run: the other five never started.
    let made = job["progress"]["evaluations"]
        .as_u64()
        .expect("evaluations");
    assert!(made < 903, "{made} evaluations");
    let e = get_json(&server, &format!("/v1/jobs/{id}/comparison"), 409);
    assert!(e["error"]["message"]
        .as_str()
        .unwrap()
        .contains("without the comparison"));
    // The stream ends with the `cancelled` event after every stored evaluation.
    let evs = follow(&server, &id, None);
    assert_eq!(events_of(&evs).len() as u64, made);
    assert_eq!(evs.last().map(|e| e.event.as_str()), Some("cancelled"));
}
