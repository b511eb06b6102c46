//! A team's first afternoon with the tool, as a race engineer would go
//! through it: their car with its width, the line, the files their stack
//! reads (TUM's trajectory CSV, F1TENTH waypoints), read back and timed
//! again, one lap time, progress in a log; over the CLI and over HTTP.

mod api_support;

use api_support::{client, get_json, get_text, submit, wait_terminal, Server};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn raceline(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(args)
        .envs(env.iter().copied())
        .output()
        .expect("run raceline");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("raceline-team-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn laptime_of(path: &Path, vehicle: &str, lap: &str) -> f64 {
    let (code, out, err) = raceline(
        &[
            "laptime",
            "--vehicle",
            vehicle,
            "--path",
            path.to_str().unwrap(),
            "--lap",
            lap,
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    serde_json::from_str::<Value>(&out).unwrap()["lap_time_s"]
        .as_f64()
        .unwrap()
}

/// The edges of a TUM track file, computed here from its rows alone: the
/// center point moved by each width along the normal of the chord through
/// its neighbours.
fn edges_of_tum_csv(path: &str) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let text = std::fs::read_to_string(path).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| l.split(',').map(|c| c.trim().parse().unwrap()).collect())
        .collect();
    let n = rows.len();
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for i in 0..n {
        let (a, b) = (&rows[(i + n - 1) % n], &rows[(i + 1) % n]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        let normal = [-dy / len, dx / len];
        let (x, y, wr, wl) = (rows[i][0], rows[i][1], rows[i][2], rows[i][3]);
        left.push([x + wl * normal[0], y + wl * normal[1]]);
        right.push([x - wr * normal[0], y - wr * normal[1]]);
    }
    (left, right)
}

/// Distance from `p` to the closed polyline `edge` (brute force).
fn distance_to(edge: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = edge.len();
    (0..n)
        .map(|i| {
            let (a, b) = (edge[i], edge[(i + 1) % n]);
            let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
            let t =
                (((p[0] - a[0]) * ux + (p[1] - a[1]) * uy) / (ux * ux + uy * uy)).clamp(0.0, 1.0);
            (p[0] - a[0] - t * ux).hypot(p[1] - a[1] - t * uy)
        })
        .fold(f64::INFINITY, f64::min)
}

fn csv_rows(text: &str) -> Vec<Vec<String>> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split([';', ',']).map(str::to_string).collect())
        .collect()
}

#[test]
fn a_full_size_car_keeps_its_width_off_the_edges_and_its_files_read_back() {
    let d = dir();
    let (out, csv, f1, stepped) = (
        d.join("nor.json"),
        d.join("nor.csv"),
        d.join("nor_f1tenth.csv"),
        d.join("nor_half_m.csv"),
    );
    // The GT preset is 2.0 m wide: no --margin, so 1.1 m from the edges
    // (half the width and 5 % of it).
    let base = [
        "optimize",
        "--track",
        "norisring",
        "--vehicle",
        "gt",
        "--method",
        "mincurv",
    ];
    let run = |extra: &[&str]| {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let (code, stdout, err) = raceline(&args, &[]);
        assert_eq!(code, 0, "{err}");
        stdout
    };
    let stdout = run(&[
        "--out",
        out.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    run(&["--csv", f1.to_str().unwrap(), "--csv-format", "f1tenth"]);
    run(&[
        "--csv",
        stepped.to_str().unwrap(),
        "--step",
        "0.5",
        "--csv-active-limit",
    ]);
    let r = read_json(&out);
    assert!((r["options"]["margin_m"].as_f64().unwrap() - 1.1).abs() < 1e-12);
    assert_eq!(r["options"]["margin_source"], "vehicle_width");
    assert!(
        stdout.contains("margin 1.100 m from the car's width"),
        "{stdout}"
    );
    // The summary's lap is the line at 4x its points, the result's check.
    let lap = r["lap_time_check_s"].as_f64().unwrap();
    assert!(stdout.contains(&format!("lap {lap:.4} s")), "{stdout}");

    // An independent check of the width: every point of the written line
    // at least the margin from both edges of the track file.
    let (left, right) = edges_of_tum_csv(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tracks/tumftm/Norisring.csv"
    ));
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows = csv_rows(&text);
    let closest = rows
        .iter()
        .step_by(3)
        .map(|r| {
            let p = [r[1].parse().unwrap(), r[2].parse().unwrap()];
            distance_to(&left, p).min(distance_to(&right, p))
        })
        .fold(f64::INFINITY, f64::min);
    // (The edges here are chords between the file's points: within a few
    // mm of the tool's own.)
    assert!(closest >= 1.05, "closest to an edge {closest} m");

    // Each file reads back as a path of the same lap, to 0.3 %.
    for (file, what) in [(&csv, "tum"), (&f1, "f1tenth"), (&stepped, "tum at 0.5 m")] {
        let again = laptime_of(file, "gt", "flying");
        assert!(
            (again - lap).abs() <= 3e-3 * lap,
            "{what}: {again} s against the job's {lap} s"
        );
    }
    // TUM's layout closes a flying lap with its first point again; F1TENTH
    // waypoints do not; the 0.5 m file has its steps and the limit column.
    let first = &rows[0];
    let last = &rows[rows.len() - 1];
    assert_eq!((&first[1], &first[2]), (&last[1], &last[2]));
    let f1_text = std::fs::read_to_string(&f1).unwrap();
    assert!(f1_text.starts_with("# x_m,y_m,yaw_rad,v_mps\n"));
    let f1_rows = csv_rows(&f1_text);
    assert_eq!(f1_rows.len() + 1, rows.len());
    // yaw 0 = east, psi 0 = north: psi = yaw - pi/2 (wrapped).
    let (yaw, psi): (f64, f64) = (
        f1_rows[10][2].parse().unwrap(),
        rows[10][3].parse().unwrap(),
    );
    let d = (yaw - std::f64::consts::FRAC_PI_2 - psi).rem_euclid(std::f64::consts::TAU);
    assert!(
        d.min(std::f64::consts::TAU - d) < 1e-5,
        "yaw {yaw}, psi {psi}"
    );
    let stepped_text = std::fs::read_to_string(&stepped).unwrap();
    assert!(
        stepped_text.starts_with("# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2;active_limit\n")
    );
    let s: Vec<f64> = csv_rows(&stepped_text)
        .iter()
        .map(|r| r[0].parse().unwrap())
        .collect();
    // Every step 0.5 m but the last, which closes the lap at its length.
    let length = r["raceline"]["length_m"].as_f64().unwrap();
    for (k, w) in s.windows(2).enumerate().take(s.len() - 2) {
        assert!((w[1] - w[0] - 0.5).abs() < 1e-6, "step {k}: {w:?}");
    }
    assert!(
        (s[s.len() - 1] - length).abs() < 1e-6,
        "{} vs {length}",
        s[s.len() - 1]
    );
}

#[test]
fn a_standing_line_reads_back_and_a_given_margin_wins() {
    let d = dir();
    let (out, csv) = (d.join("ucb.json"), d.join("ucb.csv"));
    let (code, _, err) = raceline(
        &[
            "optimize",
            "--track",
            "ucb",
            "--vehicle",
            "f110",
            "--method",
            "bo",
            "--initial",
            "4",
            "--iterations",
            "4",
            "--margin",
            "0.05",
            "--out",
            out.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    let r = read_json(&out);
    assert_eq!(r["options"]["margin_m"].as_f64(), Some(0.05));
    assert_eq!(r["options"]["margin_source"], "options");
    let lap = r["lap_time_check_s"].as_f64().unwrap();
    let again = laptime_of(&csv, "f110", "standing");
    assert!((again - lap).abs() <= 3e-3 * lap, "{again} vs {lap}");
    // Without the header's `#`, and `,`-separated: the same path.
    let text = std::fs::read_to_string(&csv).unwrap();
    let plain = d.join("ucb_plain.csv");
    std::fs::write(&plain, text.trim_start_matches("# ").replace(';', ",")).unwrap();
    assert_eq!(laptime_of(&plain, "f110", "standing"), again);
}

#[test]
fn a_circuits_center_line_is_timed_at_a_resolution_that_has_converged() {
    let lap_at = |extra: &[&str]| {
        let mut args = vec![
            "laptime",
            "--track",
            "norisring",
            "--vehicle",
            "gt",
            "--lap",
            "flying",
        ];
        args.extend_from_slice(extra);
        let (code, out, err) = raceline(&args, &[]);
        assert_eq!(code, 0, "{err}");
        serde_json::from_str::<Value>(&out).unwrap()
    };
    let auto = lap_at(&[]);
    let fine = lap_at(&["--points", "20000"]);
    let coarse = lap_at(&["--points", "100"]);
    let (a, f, c) = (
        auto["lap_time_s"].as_f64().unwrap(),
        fine["lap_time_s"].as_f64().unwrap(),
        coarse["lap_time_s"].as_f64().unwrap(),
    );
    assert_eq!(
        auto["resolution"]["source"], "converged",
        "{}",
        auto["resolution"]
    );
    assert_eq!(fine["resolution"]["source"], "given");
    assert!((a - f).abs() <= 3e-3 * f, "auto {a} s, 20000 points {f} s");
    // The old default of 100 points is far off on a circuit.
    assert!(
        (c - f).abs() > 3e-3 * f,
        "100 points {c} s, 20000 points {f} s"
    );
}

#[test]
fn progress_goes_to_a_log_and_the_best_lap_shown_never_rises() {
    let d = dir();
    let out = d.join("spielberg_auto.json");
    let (code, _, err) = raceline(
        &[
            "optimize",
            "--track",
            "norisring",
            "--vehicle",
            "gt",
            "--iterations",
            "120",
            "--out",
            out.to_str().unwrap(),
        ],
        &[("RACELINE_PROGRESS_SECONDS", "0")],
    );
    assert_eq!(code, 0, "{err}");
    let r = read_json(&out);
    let history = r["history"].as_array().unwrap();
    // stderr is a pipe here: progress lines, then the end with the count.
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("progress:")).collect();
    assert!(
        lines.len() + 5 >= history.len(),
        "{} lines for {}",
        lines.len(),
        history.len()
    );
    assert!(lines
        .last()
        .unwrap()
        .starts_with(&format!("progress: done, {} evaluations in", history.len())));
    // The best lap of every evaluation never rises, across the levels of
    // the descent, and the last one is close to the reported lap.
    let bests: Vec<f64> = history
        .iter()
        .filter_map(|e| e["best_lap_time_s"].as_f64())
        .collect();
    for w in bests.windows(2) {
        assert!(w[1] <= w[0], "best rose from {} to {}", w[0], w[1]);
    }
    let reported = r["lap_time_check_s"].as_f64().unwrap();
    let last = bests[bests.len() - 1];
    assert!(
        (last - reported).abs() <= 2e-3 * reported,
        "last best {last}, reported {reported}"
    );
}

#[test]
fn unlikely_units_warn_and_impossible_ones_are_refused() {
    let d = dir();
    let car = d.join("kw_car.json");
    std::fs::write(
        &car,
        json!({"name": "kW", "mass": 1250, "lf": 1.4, "lr": 1.6, "mu": 1.4, "width": 1.9, "power_max": 400})
            .to_string(),
    )
    .unwrap();
    let out = d.join("kw.json");
    let (code, _, err) = raceline(
        &[
            "optimize",
            "--track",
            "norisring",
            "--vehicle",
            car.to_str().unwrap(),
            "--method",
            "mincurv",
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning: power_max is 400 W for a 1250 kg car"),
        "{err}"
    );
    let r = read_json(&out);
    assert!(
        r["warnings"][0].as_str().unwrap().contains("power_max"),
        "{}",
        r["warnings"]
    );
    // A negative width is no car: exit 2 naming the field.
    std::fs::write(
        &car,
        json!({"mass": 1250, "lf": 1.4, "lr": 1.6, "width": -1}).to_string(),
    )
    .unwrap();
    let (code, _, err) = raceline(
        &[
            "optimize",
            "--track",
            "norisring",
            "--vehicle",
            car.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(code, 2);
    assert!(err.contains("width"), "{err}");
}

#[test]
fn the_service_takes_a_width_a_track_csv_and_serves_each_file_layout() {
    let s = Server::shared();
    let csv_text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tracks/paper/UCB.json"
    ))
    .unwrap();
    // UCB as a CSV a team would write: `;`, a header without `#`, the
    // closing point repeated.
    let ucb: Value = serde_json::from_str(&csv_text).unwrap();
    let w = ucb["width"].as_f64().unwrap();
    let mut text = String::from("x_m;y_m;w_tr_right_m;w_tr_left_m\n");
    let pts = ucb["center_line"].as_array().unwrap();
    for p in pts.iter().chain(std::iter::once(&pts[0])) {
        text.push_str(&format!("{};{};{};{}\n", p[0], p[1], w / 2.0, w / 2.0));
    }
    let car = json!({"name": "f1tenth", "mass": 3.74, "lf": 0.15875, "lr": 0.17145, "width": 0.3});
    let options = json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 3, "fine_points": 200});
    let id = submit(
        &s,
        &json!({"track": {"name": "ucb-csv", "csv": text}, "vehicle": car, "options": options}),
    );
    let job = wait_terminal(&s, &id, Duration::from_secs(120));
    assert_eq!(job["status"], "done", "{job}");
    let r = &job["result"];
    assert!((r["options"]["margin_m"].as_f64().unwrap() - 0.3 * 0.55).abs() < 1e-12);
    assert_eq!(r["options"]["margin_source"], "vehicle_width");
    assert!(r["containment"]["min_edge_distance_m"].as_f64().unwrap() >= 0.165 - 1e-9);
    // The job's best lap is the line's time at 4x its points.
    assert_eq!(job["progress"]["best_lap_time_s"], r["lap_time_check_s"]);

    let (code, ct, body) = get_text(&s, &format!("/v1/jobs/{id}/raceline?format=f1tenth"));
    assert_eq!(code, 200);
    assert!(ct.starts_with("text/csv"));
    assert!(
        body.starts_with("# x_m,y_m,yaw_rad,v_mps\n"),
        "{}",
        &body[..80]
    );
    assert_eq!(body.lines().count(), 201, "{}", &body[..200]);
    let (code, _, body) = get_text(
        &s,
        &format!("/v1/jobs/{id}/raceline?format=tum&step=0.5&active_limit=true"),
    );
    assert_eq!(code, 200);
    assert!(body.starts_with("# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2;active_limit\n"));
    let rows = csv_rows(&body);
    assert!(rows.iter().all(|r| r.len() == 8));
    assert_eq!(rows[1][0], "0.500000");
    let (code, _, body) = get_text(&s, &format!("/v1/jobs/{id}/raceline?format=tum&step=0"));
    assert_eq!(code, 400, "{body}");
    assert!(body.contains("step"));
    // The JSON at a step: the same points as the CSV's.
    let stepped = get_json(&s, &format!("/v1/jobs/{id}/raceline?step=0.5"), 200);
    let points = stepped["points"].as_array().unwrap();
    assert_eq!(points.len(), rows.len());
    assert_eq!(points[1]["s_m"].as_f64(), Some(0.5));

    // The server refuses what it sets itself, naming the field.
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(&json!({"track": "UCB", "vehicle": "f110", "options": {"margin_source": "options"}}))
        .send()
        .unwrap();
    assert_eq!(r.status().as_u16(), 422);
    let v: Value = r.json().unwrap();
    assert_eq!(v["error"]["field"], "options.margin_source", "{v}");
    // A track CSV with a bad row names the line.
    let r = client()
        .post(s.at("/v1/jobs"))
        .json(&json!({"track": {"csv": "x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,1\n1,x,1,1\n"}, "vehicle": "f110"}))
        .send()
        .unwrap();
    assert_eq!(r.status().as_u16(), 422);
    let v: Value = r.json().unwrap();
    assert_eq!(v["error"]["field"], "track.csv", "{v}");
    assert!(
        v["error"]["message"].as_str().unwrap().contains("line 3"),
        "{v}"
    );
    let _ = get_json(&s, "/v1/vehicles", 200);
}
