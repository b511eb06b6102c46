//! Flying laps of the GT and open-wheel presets on the center lines of the
//! six full-size circuits: lap time, top speed, convex solves of the power
//! sequence and the share of the lap time at each active limit (the README's
//! table).
//!
//! `cargo bench --bench vehicles`

use raceline::laptime::{min_lap_time, ActiveLimit, LapMode};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use std::time::Instant;

fn main() {
    // The presets are ellipse cars: no diamond column.
    let shown: Vec<ActiveLimit> = ActiveLimit::ALL
        .into_iter()
        .filter(|l| *l != ActiveLimit::Diamond)
        .collect();
    let names: Vec<String> = shown.iter().map(|l| format!("{} %", l.as_str())).collect();
    println!(
        "| circuit | vehicle | points | lap (s) | top speed (km/h) | convex solves | {} | wall time (s) |",
        names.join(" | ")
    );
    println!(
        "|---|---|---|---|---|---|{}---|",
        "---|".repeat(shown.len())
    );
    // The full-size circuits (the TUM ones), not the paper's 1:43 and 1:10 tracks.
    for track in Track::builtins()
        .into_iter()
        .filter(|t| t.length() > 1000.0)
    {
        let circuit = track.name.clone();
        for preset in ["gt", "openwheel"] {
            let vehicle = Vehicle::preset(preset).expect("preset");
            let start = Instant::now();
            let p = min_lap_time(&track.center_line, &vehicle, LapMode::Flying)
                .unwrap_or_else(|e| panic!("{circuit} {preset}: {e}"));
            let wall = start.elapsed().as_secs_f64();
            let top = p.speed_mps.iter().copied().fold(0.0, f64::max) * 3.6;
            let shares: Vec<String> = p
                .limit_shares()
                .iter()
                .filter(|(l, _)| shown.contains(l))
                .map(|(_, s)| format!("{:.1}", 100.0 * s + 0.0))
                .collect();
            println!(
                "| {} | {} | {} | {:.3} | {:.1} | {} | {} | {:.2} |",
                track.name,
                vehicle.name,
                track.center_line.len(),
                p.lap_time_s,
                top,
                p.convex_solves,
                shares.join(" | "),
                wall
            );
        }
    }
}
