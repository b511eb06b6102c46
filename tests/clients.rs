//! Clients generated from `openapi.yaml` as a team's dashboard or CI would
//! generate them, used against the real server: one in Python
//! (openapi-python-client) and one in TypeScript (openapi-typescript types
//! with their default settings, openapi-fetch). Each submits a job on UCB
//! with a small budget, polls it to its end and fetches its racing line.
//!
//! Needs the packages that `scripts/setup-tests.sh` installs (the tests run
//! it: `prerequisites::ensure`): `tests/contract/requirements.txt` (in
//! `target/contract-venv`, or the Python of `RACELINE_PYTHON`) and
//! `tests/clients/ts/node_modules`.

mod api_support;

use api_support::*;
use raceline::vehicle::Vehicle;
use serde_json::{json, Value};
use std::path::Path;
use std::process::Command;

fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{what} failed: {}{stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// What a client printed matches the server's own JSON and the library's run.
fn assert_client_saw_the_job(s: &Server, printed: &str, seed: u64) {
    let seen: Value = serde_json::from_str(printed.trim().lines().last().unwrap_or(""))
        .unwrap_or_else(|_| panic!("client output is not JSON: {printed}"));
    assert_eq!(seen["status"], "done", "{seen}");
    let id = seen["id"].as_str().expect("id");
    let job = get_json(s, &format!("/v1/jobs/{id}"), 200);
    assert_eq!(seen["lap_time_s"], job["result"]["lap_time_s"]);
    // As numbers: a JavaScript client prints 0.0 as 0.
    let numbers = |v: &Value| -> Vec<f64> { serde_json::from_value(v.clone()).expect("w") };
    assert_eq!(numbers(&seen["w"]), numbers(&job["result"]["w"]));
    let options = json!({"method": "bo", "acquisition": "random", "initial": 3, "iterations": 5, "seed": seed, "fine_points": 200});
    let expected = library_result("UCB", Vehicle::f110(), &options);
    assert_same_result(&job, &expected);
    assert_eq!(
        seen["line_lap_time_s"].as_f64(),
        Some(expected.lap_time_fine_s)
    );
    assert_eq!(seen["line_points"].as_u64(), Some(200));
    assert!(seen["polls"].as_u64().unwrap_or(0) >= 1);
}

#[test]
fn a_generated_python_client_submits_polls_and_fetches_a_line() {
    let s = Server::own(&["--workers", "1"], &[]);
    let root = env!("CARGO_MANIFEST_DIR");
    let out = temp_dir();
    run(
        Command::new(python())
            .args([
                "-m",
                "openapi_python_client",
                "generate",
                "--meta",
                "none",
                "--overwrite",
            ])
            .arg("--path")
            .arg(format!("{root}/openapi.yaml"))
            .arg("--config")
            .arg(format!("{root}/tests/clients/python/config.yaml"))
            .arg("--output-path")
            .arg(out.join("raceline_client")),
        "openapi-python-client generate",
    );
    let printed = run(
        Command::new(python())
            .arg(format!("{root}/tests/clients/python/use_client.py"))
            .arg(&s.url)
            .arg(&out)
            .arg("61"),
        "the Python client",
    );
    assert_client_saw_the_job(&s, &printed, 61);
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn a_generated_typescript_client_submits_polls_and_fetches_a_line() {
    let s = Server::own(&["--workers", "1"], &[]);
    prerequisites::ensure();
    let ts = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/clients/ts");
    assert!(
        ts.join("node_modules/.bin/openapi-typescript").exists(),
        "run `npm ci --prefix tests/clients/ts` first (scripts/setup-tests.sh does)"
    );
    run(
        Command::new(ts.join("node_modules/.bin/openapi-typescript"))
            .current_dir(&ts)
            .args(["../../../openapi.yaml", "-o", "generated/schema.d.ts"]),
        "openapi-typescript",
    );
    // The types check: the client code compiles against the generated schema.
    run(
        Command::new(ts.join("node_modules/.bin/tsc"))
            .current_dir(&ts)
            .args(["-p", "."]),
        "tsc",
    );
    let printed = run(
        Command::new("node")
            .current_dir(&ts)
            .args(["dist/src/use_client.js", &s.url, "62"]),
        "the TypeScript client",
    );
    assert_client_saw_the_job(&s, &printed, 62);
}
