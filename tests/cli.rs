//! The `raceline` command as a user runs it: real binary, real files.

use serde_json::Value;
use std::process::Command;

fn raceline(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(args)
        .output()
        .expect("run raceline");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn reference(id: &str) -> Value {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/alg1.json"))
            .unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["id"] == id)
        .unwrap()
        .clone()
}

fn tmp(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("raceline-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn laptime_of_the_center_candidate_matches_the_papers_code() {
    // The paper's code times its lines at 100 points.
    let (code, out, _) = raceline(&[
        "laptime",
        "--track",
        "ethz",
        "--vehicle",
        "orca",
        "--points",
        "100",
    ]);
    assert_eq!(code, 0);
    let v: Value = serde_json::from_str(&out).unwrap();
    let want = reference("ETHZ-nodes-zero")["lap_time_s"].as_f64().unwrap();
    let got = v["lap_time_s"].as_f64().unwrap();
    assert!((got - want).abs() < 5e-4 * want, "{got} vs {want}");
    assert_eq!(v["status"], "optimal");
    assert_eq!(v["speed_mps"].as_array().unwrap().len(), 100);
}

#[test]
fn laptime_of_given_offsets_and_of_a_given_path_match_the_papers_code() {
    let case = reference("UCB-random-1");
    let want = case["lap_time_s"].as_f64().unwrap();
    let w = tmp("w.json", &case["w"].to_string());
    let (code, out, err) = raceline(&[
        "laptime",
        "--track",
        "UCB",
        "--vehicle",
        "f110",
        "--offsets",
        w.to_str().unwrap(),
        "--points",
        "100",
    ]);
    assert_eq!(code, 0, "{err}");
    let got = serde_json::from_str::<Value>(&out).unwrap()["lap_time_s"]
        .as_f64()
        .unwrap();
    assert!((got - want).abs() < 5e-4 * want);
    let xs = case["path_x"].as_array().unwrap();
    let ys = case["path_y"].as_array().unwrap();
    let mut csv = String::from("# x_m,y_m\n");
    for (x, y) in xs.iter().zip(ys) {
        csv.push_str(&format!("{x},{y}\n"));
    }
    let p = tmp("path.csv", &csv);
    let (code, out, err) = raceline(&[
        "laptime",
        "--track",
        "UCB",
        "--vehicle",
        "f110",
        "--path",
        p.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let got = serde_json::from_str::<Value>(&out).unwrap()["lap_time_s"]
        .as_f64()
        .unwrap();
    assert!((got - want).abs() < 5e-4 * want);
}

#[test]
fn bad_input_gives_a_message_and_a_non_zero_exit() {
    let bad_w = tmp("bad_w.json", "[0.0, 0.1]");
    let oob_w = tmp(
        "oob_w.json",
        &serde_json::to_string(&vec![0.5; 12]).unwrap(),
    );
    let not_json = tmp("nj.json", "[0.0, oops]");
    let bad_track = tmp(
        "bad_track.json",
        r#"{"center_line": [[0,0],[1,0],[1,1]], "width": 1}"#,
    );
    let bad_vehicle = tmp("bad_vehicle.json", r#"{"mass": -2, "lf": 0.1, "lr": 0.1}"#);
    let bad_grip = tmp(
        "bad_grip.json",
        r#"{"mass": 2, "lf": 0.1, "lr": 0.1, "combined_grip": "circle"}"#,
    );
    let bad_power = tmp(
        "bad_power.json",
        r#"{"mass": 2, "lf": 0.1, "lr": 0.1, "power_max": 0}"#,
    );
    let no_widths = tmp(
        "no_widths.csv",
        "# s_m;x_m;y_m\n0;0;0\n10;10;0\n20;10;10\n30;0;10\n",
    );
    let missing_dir =
        std::env::temp_dir().join(format!("raceline-cli-nowhere-{}", std::process::id()));
    let csv_out = missing_dir.join("line.csv");
    let json_out = missing_dir.join("result.json");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["laptime", "--track", "nowhere", "--vehicle", "orca"],
            "unknown track",
        ),
        (
            vec!["laptime", "--track", "ethz", "--vehicle", "bus"],
            "built-in: orca, f110, fs, gt, openwheel",
        ),
        (
            vec![
                "laptime",
                "--track",
                "ethz",
                "--vehicle",
                bad_power.to_str().unwrap(),
            ],
            "vehicle field `power_max` must be a positive finite number",
        ),
        (
            vec![
                "laptime",
                "--track",
                "ethz",
                "--vehicle",
                "orca",
                "--offsets",
                bad_w.to_str().unwrap(),
            ],
            "expected 21 offsets",
        ),
        (
            vec![
                "laptime",
                "--track",
                "ucb",
                "--vehicle",
                "f110",
                "--offsets",
                oob_w.to_str().unwrap(),
            ],
            "outside its bounds",
        ),
        (
            vec![
                "laptime",
                "--track",
                "ucb",
                "--vehicle",
                "f110",
                "--offsets",
                not_json.to_str().unwrap(),
            ],
            "JSON array",
        ),
        (
            vec![
                "laptime",
                "--track",
                bad_track.to_str().unwrap(),
                "--vehicle",
                "orca",
            ],
            "at least 4",
        ),
        (
            vec![
                "laptime",
                "--track",
                "ucb",
                "--vehicle",
                bad_vehicle.to_str().unwrap(),
            ],
            "mass",
        ),
        (
            vec![
                "laptime",
                "--track",
                "ucb",
                "--vehicle",
                bad_grip.to_str().unwrap(),
            ],
            "vehicle field `combined_grip` must be \"ellipse\" or \"diamond\"",
        ),
        (
            vec![
                "laptime",
                "--track",
                "ucb",
                "--vehicle",
                "f110",
                "--lap",
                "rolling",
            ],
            "standing",
        ),
        (
            vec![
                "optimize",
                "--track",
                "ucb",
                "--vehicle",
                "f110",
                "--points",
                "3",
            ],
            "points",
        ),
        (
            vec![
                "optimize",
                "--track",
                "ucb",
                "--vehicle",
                "f110",
                "--acquisition",
                "pi",
            ],
            "ei, nei, random",
        ),
        // A missing file is said to be missing, a track file without width
        // columns is refused naming them, and an output folder that does not exist is found before
        // the run.
        (
            vec!["laptime", "--track", "nope.csv", "--vehicle", "orca"],
            "track file `nope.csv` does not exist",
        ),
        (
            vec!["laptime", "--track", "ucb", "--vehicle", "car.json"],
            "vehicle file `car.json` does not exist",
        ),
        (
            vec!["laptime", "--vehicle", "orca", "--path", "gone.csv"],
            "path file `gone.csv` does not exist",
        ),
        (
            vec![
                "laptime",
                "--track",
                no_widths.to_str().unwrap(),
                "--vehicle",
                "orca",
            ],
            "no column `w_tr_right_m`",
        ),
        (
            vec![
                "optimize",
                "--track",
                "ucb",
                "--vehicle",
                "f110",
                "--iterations",
                "1000",
                "--csv",
                csv_out.to_str().unwrap(),
            ],
            "does not exist",
        ),
        (
            vec![
                "optimize",
                "--track",
                "ucb",
                "--vehicle",
                "f110",
                "--iterations",
                "1000",
                "--out",
                json_out.to_str().unwrap(),
            ],
            "does not exist",
        ),
    ];
    for (args, needle) in cases {
        let (code, out, err) = raceline(&args);
        assert_eq!(code, 2, "{args:?}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        // Refused before any run: no summary line.
        assert!(out.is_empty(), "{args:?}: {out}");
    }
    assert!(!missing_dir.exists());
}

#[test]
fn a_preset_with_power_reports_its_convex_solves_and_active_limits() {
    let (code, out, err) = raceline(&[
        "laptime",
        "--track",
        "monza",
        "--path",
        concat!(env!("CARGO_MANIFEST_DIR"), "/tracks/tumftm/Monza.csv"),
        "--vehicle",
        "GT",
        "--lap",
        "flying",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    // The README's table: GT on the Monza center line.
    assert!((v["lap_time_s"].as_f64().unwrap() - 116.387).abs() < 0.01);
    assert!(v["convex_solves"].as_u64().unwrap() > 1);
    // Every solve of the sequence certified by the default method.
    assert_eq!(v["solver"], "reduced");
    assert_eq!(v["solver_fallbacks"], 0);
    assert_eq!(v["vehicle"]["name"], "GT");
    let limits = v["active_limit"].as_array().unwrap();
    assert!(limits.contains(&Value::from("power")));
}

#[test]
fn tracks_lists_every_built_in_track() {
    let (code, out, _) = raceline(&["tracks"]);
    assert_eq!(code, 0);
    for name in [
        "ETHZ",
        "ETHZMobil",
        "UCB",
        "Monza",
        "Silverstone",
        "Spielberg",
        "Hockenheim",
        "Norisring",
        "BrandsHatch",
    ] {
        assert!(out.lines().any(|l| l.starts_with(name)), "{name}");
    }
    // The paper's table: ETHZ 17.84 m, 21 nodes.
    let ethz = out.lines().find(|l| l.starts_with("ETHZ ")).unwrap();
    assert!(ethz.contains("17.84") && ethz.contains(" 21 "), "{ethz}");
}

#[test]
fn optimize_writes_a_result_and_a_csv_line_inside_the_track() {
    let out = tmp("r.json", "");
    let csv = tmp("r.csv", "");
    let (code, stdout, err) = raceline(&[
        "optimize",
        "--track",
        "ucb",
        "--vehicle",
        "f110",
        "--method",
        "bo",
        "--initial",
        "5",
        "--iterations",
        "5",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    // The headline is the returned line at 4x its points, the search's
    // grid's time a diagnostic beside it.
    assert!(stdout.contains("UCB: lap "), "{stdout}");
    assert!(stdout.contains("on the search's grid"), "{stdout}");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(r["history"].as_array().unwrap().len(), 10);
    assert!(r["containment"]["min_edge_distance_m"].as_f64().unwrap() >= 0.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2"));
    assert_eq!(text.lines().count(), 1001);
    // The best lap in the file is the minimum over its feasible history.
    let best = r["history"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["status"] == "ok")
        .map(|e| e["lap_time_s"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(r["lap_time_s"].as_f64().unwrap(), best);
}

#[test]
fn a_path_needs_no_track_and_takes_no_points() {
    // A path: the UCB center candidate's own points.
    let (code, out, err) = raceline(&["laptime", "--track", "ucb", "--vehicle", "f110"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).unwrap();
    let rows: Vec<String> = v["x_m"]
        .as_array()
        .unwrap()
        .iter()
        .zip(v["y_m"].as_array().unwrap())
        .map(|(x, y)| format!("{x},{y}"))
        .collect();
    let path = tmp("ucb_path.csv", &format!("# x_m,y_m\n{}\n", rows.join("\n")));
    let path = path.to_str().unwrap();
    let (code, out, err) = raceline(&["laptime", "--vehicle", "f110", "--path", path]);
    assert_eq!(code, 0, "{err}");
    let alone: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(alone["lap_time_s"], v["lap_time_s"]);
    assert!(alone["containment"].is_null());
    // --points would be ignored with a path: refused instead.
    let (code, _, err) = raceline(&[
        "laptime",
        "--track",
        "ucb",
        "--vehicle",
        "f110",
        "--path",
        path,
        "--points",
        "300",
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("--points"), "{err}");
    // Without either, the message says what is missing.
    let (code, _, err) = raceline(&["laptime", "--vehicle", "f110"]);
    assert_ne!(code, 0);
    assert!(err.contains("--track"), "{err}");
}

#[test]
fn a_reader_that_goes_away_ends_the_command_quietly() {
    // `raceline laptime ... | head -c 100`: the reader closes the pipe
    // before the JSON is written.
    for args in [
        &["laptime", "--track", "ethz", "--vehicle", "orca"][..],
        &["tracks"][..],
    ] {
        let out = with_stdout(args, std::process::Stdio::piped(), true);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn a_failing_standard_output_still_writes_the_files_asked_for() {
    let dir = std::env::temp_dir().join(format!("raceline-cli-out-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let result = dir.join("result.json");
    let run = |stdout: std::process::Stdio, close: bool| {
        let _ = std::fs::remove_file(&result);
        let mut args: Vec<&str> =
            "optimize --track ucb --vehicle f110 --method bo --initial 2 --iterations 1 \
             --fine-points 200 --out"
                .split_whitespace()
                .collect();
        args.push(result.to_str().unwrap());
        let out = with_stdout(&args, stdout, close);
        let written: Value = serde_json::from_str(&std::fs::read_to_string(&result).unwrap())
            .expect("the result file");
        assert!(written["lap_time_s"].as_f64().is_some(), "{written}");
        out
    };
    // `raceline optimize ... --out r.json | head -1`: quiet, status 0.
    let out = run(std::process::Stdio::piped(), true);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // A full device: a message and status 2, the file written all the same.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let out = run(full.into(), false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("error: writing to standard output"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Runs raceline with `stdout`; with `close` the read end of a piped
/// stdout is closed before the command writes.
fn with_stdout(args: &[&str], stdout: std::process::Stdio, close: bool) -> std::process::Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_raceline"))
        .args(args)
        .stdout(stdout)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run raceline");
    if close {
        drop(child.stdout.take());
    }
    child.wait_with_output().expect("wait for raceline")
}

/// `laptime` takes a team's ggv car as `optimize` does (`--ggv`,
/// `--ax-max-machines`), so that a line is re-timed under the limits it was
/// optimised for: a constant ggv of 12 m/s^2 (more than the car's own
/// mu g = 9.81) makes the same line faster, the report names the ggv source
/// and the method that answered; one of the two files alone is refused.
#[test]
fn laptime_times_a_line_with_a_ggv_car() {
    let car = tmp(
        "ggv_car.json",
        r#"{"name": "car", "mass": 1250, "lf": 1.4, "lr": 1.6}"#,
    );
    let ggv = tmp("ggv.csv", "0,12,12\n90,12,12\n");
    let machines = tmp("ax_max_machines.csv", "0,6\n90,6\n");
    let track = concat!(env!("CARGO_MANIFEST_DIR"), "/tracks/tumftm/Norisring.csv");
    let base = [
        "laptime",
        "--track",
        track,
        "--vehicle",
        car.to_str().unwrap(),
        "--lap",
        "flying",
        "--points",
        "2000",
    ];
    let (code, out, err) = raceline(&base);
    assert_eq!(code, 0, "{err}");
    let plain: Value = serde_json::from_str(&out).unwrap();
    let mut args = base.to_vec();
    args.extend([
        "--ggv",
        ggv.to_str().unwrap(),
        "--ax-max-machines",
        machines.to_str().unwrap(),
    ]);
    let (code, out, err) = raceline(&args);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("ggv vehicle"), "{err}");
    let with_ggv: Value = serde_json::from_str(&out).unwrap();
    let (t_plain, t_ggv) = (
        plain["lap_time_s"].as_f64().unwrap(),
        with_ggv["lap_time_s"].as_f64().unwrap(),
    );
    assert!(t_ggv < 0.97 * t_plain, "{t_ggv} against {t_plain}");
    assert!(
        with_ggv["vehicle"]["source"]
            .as_str()
            .is_some_and(|s| s.contains("ggv")),
        "{}",
        with_ggv["vehicle"]
    );
    assert_eq!(with_ggv["solver"], "reduced");
    let mut alone = base.to_vec();
    alone.extend(["--ggv", ggv.to_str().unwrap()]);
    let (code, _, err) = raceline(&alone);
    assert_ne!(code, 0);
    assert!(err.contains("--ax-max-machines"), "{err}");
}
