//! The Python client that openapi-python-client generates from
//! `openapi.yaml` follows a job's event stream and reads its line as CSV
//! (issue 31: the stream was declared with an object schema, so
//! `job_events` raised on every 200; and an operation's answer is parsed
//! as its first media type, so the CSV of `getRaceline` was parsed as JSON).
//! Needs openapi-python-client (`tests/contract/requirements.txt`).

mod api_support;

use api_support::*;
use std::process::Command;

fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    assert!(
        out.status.success(),
        "{what} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Uses the generated client: the stream of a finished job, and its line as CSV.
const USE: &str = r#"
import sys
sys.path.insert(0, sys.argv[2])
from raceline_client import Client
from raceline_client.api.default import job_events, get_raceline_csv
client = Client(base_url=sys.argv[1], raise_on_unexpected_status=True, timeout=60.0)
stream = job_events.sync(sys.argv[3], client=client)
csv = get_raceline_csv.sync(sys.argv[3], client=client)
assert isinstance(stream, str), type(stream)
assert isinstance(csv, str), type(csv)
sys.stdout.write(stream + "\n=====\n" + csv)
"#;

#[test]
fn the_generated_python_client_follows_the_stream_and_reads_the_csv() {
    let s = Server::own(&["--workers", "1"], &[]);
    let id = submit(
        &s,
        &serde_json::json!({"track": "UCB", "vehicle": "f110", "options": small_options(62)}),
    );
    wait_terminal(&s, &id, std::time::Duration::from_secs(60));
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
            .args(["-c", USE])
            .arg(&s.url)
            .arg(&out)
            .arg(&id),
        "the generated client",
    );
    let (stream, csv) = printed.split_once("\n=====\n").expect("two parts");
    // The stream the client read is the server's: 8 evaluations, then `done`.
    let events = read_sse(stream.as_bytes());
    assert_eq!(events_of(&events).len(), 8, "{stream}");
    assert_eq!(events.last().map(|e| e.event.as_str()), Some("done"));
    // The CSV is the one of `?format=csv`.
    let served = client()
        .get(s.at(&format!("/v1/jobs/{id}/raceline?format=csv")))
        .send()
        .expect("csv")
        .text()
        .expect("text");
    assert_eq!(csv, served);
    assert!(csv.starts_with("# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2"));
    let _ = std::fs::remove_dir_all(out);
}
