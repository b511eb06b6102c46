//! What the tests need besides Rust (the OpenAPI validator's Python
//! packages, the generated clients' npm packages, Chromium for the dashboard,
//! the PostgreSQL server binaries): `scripts/setup-tests.sh` installs what is
//! missing, and [`ensure`] runs it once per test binary before the first
//! use, so that `cargo test --profile tests` in a fresh clone is the whole set-up.
//! A second run changes nothing and reaches no network. If it cannot install
//! something (no network, not root), the test that needed it fails with the
//! script's message: no test skips.

use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

/// Runs `scripts/setup-tests.sh` once per test binary; panics with its
/// output if it fails.
pub fn ensure() {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    let outcome = DONE.get_or_init(|| {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/setup-tests.sh");
        let out = Command::new("bash")
            .arg(&script)
            .output()
            .map_err(|e| format!("cannot run bash {}: {e}", script.display()))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "{} failed ({}), so the tests that need what it installs cannot run:\n{}{}",
                script.display(),
                out.status,
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            ))
        }
    });
    if let Err(e) = outcome {
        panic!("{e}");
    }
}
