//! The `raceline` command: `laptime`, `optimize`, `tracks`, `serve`, `worker`.

mod cli;
mod report_json;

use clap::Parser;

fn main() {
    // Built for x86-64-v3 (.cargo/config.toml): refuse plainly on a CPU
    // without AVX2 rather than die on an illegal instruction later.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    if !std::arch::is_x86_feature_detected!("avx2") {
        eprintln!(
            "error: this raceline was built for x86-64-v3 (AVX2), which this CPU lacks; \
             rebuild with RUSTFLAGS=\"-C target-cpu=x86-64\""
        );
        std::process::exit(2);
    }
    let args = cli::Cli::parse();
    if let Err(e) = cli::run(args) {
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "error: {e}");
        std::process::exit(2);
    }
    if cli::stdout_failed() {
        std::process::exit(2);
    }
}
