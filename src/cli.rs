//! Command-line interface: argument parsing and the subcommands.

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use raceline::candidate::{default_nodes, DEFAULT_POINTS};
use raceline::geometry::Point;
use raceline::laptime::LapMode;
use raceline::optimize::{
    run_comparison, Acquisition, Arm, Comparison, Method, Optimization, OptimizeOptions,
};
use raceline::request::{LaptimeRequest, PathSource};
use raceline::track::Track;
use raceline::vehicle::{UnknownVehicle, Vehicle};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Racing lines by Bayesian optimisation (Jain & Morari, CDC 2020).
#[derive(Parser, Debug)]
#[command(name = "raceline", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Minimum lap time of one fixed path (Algorithm 1), as JSON on stdout.
    Laptime(LaptimeArgs),
    /// Search the racing line (Algorithm 2).
    Optimize(OptimizeArgs),
    /// List the built-in tracks.
    Tracks,
    /// Run the HTTP service (with its own workers, or none: `--workers 0`).
    #[cfg(feature = "server")]
    Serve(raceline::service::ServeArgs),
    /// Run workers on a shared PostgreSQL store, without HTTP.
    #[cfg(feature = "server")]
    Worker(raceline::service::WorkerArgs),
}

#[derive(Args, Debug)]
struct LaptimeArgs {
    /// Built-in track name (case-insensitive) or a track file (.json or
    /// .csv); with --path optional (then no containment check).
    #[arg(long, required_unless_present = "path")]
    track: Option<String>,
    /// Built-in vehicle (`orca`, `f110`, `fs`, `gt`, `openwheel`) or a vehicle JSON file.
    #[arg(long)]
    vehicle: String,
    /// JSON array of node offsets (m), one per node, positive to the left.
    #[arg(long, conflicts_with = "path")]
    offsets: Option<PathBuf>,
    /// CSV of path points `x_m,y_m` (a `#` header or comments allowed).
    #[arg(long)]
    path: Option<PathBuf>,
    /// Re-sampled points of a candidate line (not with --path: a path is
    /// timed at its own points).
    #[arg(long, default_value_t = DEFAULT_POINTS, conflicts_with = "path")]
    points: usize,
    /// `standing` (from standstill, the paper's) or `flying` (closed loop).
    #[arg(long, default_value = "standing")]
    lap: LapMode,
    /// Nodes, 3 to 60 (default: the track's own; on tracks without, placed by curvature and refined to stay on the track, at most this many, default 40).
    #[arg(long)]
    nodes: Option<usize>,
}

#[derive(Args, Debug)]
struct OptimizeArgs {
    /// Built-in track name (case-insensitive) or a track file (.json or .csv).
    #[arg(long)]
    track: String,
    /// Built-in vehicle (`orca`, `f110`, `fs`, `gt`, `openwheel`) or a vehicle JSON file.
    #[arg(long)]
    vehicle: String,
    /// `bo` (the paper's Bayesian optimisation), `mincurv`, `mintime` or
    /// `auto` (minimum curvature, then minimum time) on offset lines; `auto`
    /// with `--lap standing` runs `bo` first and descends from the faster
    /// line. Default `auto`; `bo` with --trials (which compares acquisitions).
    #[arg(long)]
    method: Option<Method>,
    /// `ei`, `nei` or `random`; with --trials a comma-separated list.
    #[arg(long, default_value = "ei")]
    acquisition: String,
    /// Random initial candidates.
    #[arg(long, default_value_t = OptimizeOptions::default().initial)]
    initial: usize,
    /// Candidates after the initial ones (`bo`, default 100), or descent
    /// iterations (the other methods, default 600; for `auto` with `--lap
    /// standing`, after `bo`'s 100, 204 000 path points' worth: 250 to 800
    /// by the track's points, e.g. 250 on ETHZ, 750 on UCB).
    #[arg(long)]
    iterations: Option<usize>,
    /// Seed of the random number generator.
    #[arg(long, default_value_t = OptimizeOptions::default().seed)]
    seed: u64,
    /// Independent runs (seeds seed, seed+1, ...) of every acquisition, or
    /// of every arm of --arms: prints the comparison table.
    #[arg(long)]
    trials: Option<usize>,
    /// The arms of a comparison (with --trials), as a JSON array or a JSON
    /// file: `[{"name": "n30", "options": {"nodes": 30}}, ...]`, each the
    /// options it changes from the others given here (as a job's options).
    #[arg(long, requires = "trials")]
    arms: Option<String>,
    /// Nodes, 3 to 60 (default: the track's own; on tracks without, placed by curvature and refined to stay on the track, at most this many, default 40).
    #[arg(long)]
    nodes: Option<usize>,
    /// Re-sampled points per evaluation.
    #[arg(long, default_value_t = OptimizeOptions::default().points)]
    points: usize,
    /// Points of the final re-evaluation and of the returned line.
    #[arg(long, default_value_t = OptimizeOptions::default().fine_points)]
    fine_points: usize,
    /// `standing` or `flying` (default: standing for `bo`, flying otherwise).
    #[arg(long)]
    lap: Option<LapMode>,
    /// Safety margin to the edges (m): half the car's width plus a buffer.
    #[arg(long, default_value_t = OptimizeOptions::default().margin_m)]
    margin: f64,
    /// Bound only the nodes, as the paper does (for parity runs).
    #[arg(long)]
    no_containment: bool,
    /// Stop when the best lap has not improved by --tolerance for this many evaluations.
    #[arg(long)]
    patience: Option<usize>,
    /// Improvement that counts for --patience (s).
    #[arg(long, default_value_t = OptimizeOptions::default().tolerance_s)]
    tolerance: f64,
    /// Write the full result (or trials report) as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the racing line as CSV (`s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2`) here;
    /// with --trials the comparison table (one row per arm).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write the plots (line, iterations, convergence, speed, gg .svg; with
    /// --trials the convergence bands) into this folder, made if missing.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// A line on standard output, as `println!`, but a write that fails does
/// not panic: a reader that has gone (`raceline tracks | head -1`) silences
/// the rest of the output, any other error (a full disk) is reported once
/// on standard error and makes the command's exit status 2
/// ([`stdout_failed`]). Either way the command goes on, so the files it was
/// asked to write (`--out`, `--csv`, `--plot`) are still written.
macro_rules! say {
    ($($arg:tt)*) => {
        emit(format_args!($($arg)*))
    };
}

/// Standard output has failed: nothing more is written to it.
static STDOUT_CLOSED: AtomicBool = AtomicBool::new(false);
/// It failed otherwise than by its reader going away.
static STDOUT_FAILED: AtomicBool = AtomicBool::new(false);

fn emit(line: std::fmt::Arguments) {
    use std::io::Write;
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = writeln!(out, "{line}").and_then(|()| out.flush()) {
        STDOUT_CLOSED.store(true, Ordering::Relaxed);
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            STDOUT_FAILED.store(true, Ordering::Relaxed);
            let _ = writeln!(std::io::stderr(), "error: writing to standard output: {e}");
        }
    }
}

/// Whether writing to standard output failed other than by a closed pipe.
pub fn stdout_failed() -> bool {
    STDOUT_FAILED.load(Ordering::Relaxed)
}

/// Runs a parsed command.
pub fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Laptime(a) => laptime(a),
        Command::Optimize(a) => optimize_cmd(a),
        #[cfg(feature = "server")]
        Command::Serve(a) => {
            raceline::service::logging::init();
            raceline::service::serve(a)
        }
        #[cfg(feature = "server")]
        Command::Worker(a) => {
            raceline::service::logging::init();
            raceline::service::worker::work(a)
        }
        Command::Tracks => {
            say!(
                "{:<12} {:>10} {:>6} {:>6}  source",
                "name",
                "length_m",
                "points",
                "nodes"
            );
            for t in Track::builtins() {
                let nodes = default_nodes(&t, None, LapMode::Standing).len();
                let mark = if t.nodes.is_empty() { "*" } else { " " };
                say!(
                    "{:<12} {:>10.2} {:>6} {:>5}{mark}  {}",
                    t.name,
                    t.length(),
                    t.center_line.len(),
                    nodes,
                    t.source
                );
            }
            say!("* nodes placed by curvature (the track comes without nodes)");
            Ok(())
        }
    }
}

fn load_vehicle(spec: &str) -> Result<Vehicle, String> {
    if let Some(v) = Vehicle::preset(spec) {
        return Ok(v);
    }
    let path = Path::new(spec);
    if !path.exists() {
        if looks_like_file(spec) {
            return Err(format!("vehicle file `{spec}` does not exist"));
        }
        return Err(format!("{}; or a JSON file", UnknownVehicle(spec.into())));
    }
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {spec}: {e}"))?;
    let v: Vehicle =
        serde_json::from_str(&text).map_err(|e| format!("vehicle file {spec}: {e}"))?;
    v.validate()
        .map_err(|e| format!("vehicle file {spec}: {e}"))?;
    Ok(v)
}

/// Whether a command-line value names a file rather than a built-in.
fn looks_like_file(spec: &str) -> bool {
    spec.contains(std::path::MAIN_SEPARATOR)
        || spec.contains('/')
        || Path::new(spec)
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json") || e.eq_ignore_ascii_case("csv"))
}

fn load_track(spec: &str) -> Result<Track, String> {
    if Track::builtin(spec).is_none() && looks_like_file(spec) && !Path::new(spec).exists() {
        return Err(format!("track file `{spec}` does not exist"));
    }
    Track::resolve(spec).map_err(|e| format!("track `{spec}`: {e}"))
}

/// Refuses an output file whose folder does not exist, before a long run.
fn check_writable_target(path: &Path, flag: &str) -> Result<(), String> {
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if parent.is_dir() {
        Ok(())
    } else {
        Err(format!(
            "{flag} {}: the folder {} does not exist",
            path.display(),
            parent.display()
        ))
    }
}

/// Reads `x_m,y_m` rows (comma or semicolon separated; `#` lines are comments).
fn read_path_csv(path: &Path) -> Result<Vec<Point>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut pts = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = line.split([',', ';']).map(str::trim).collect();
        let parse = |c: Option<&&str>| -> Result<f64, String> {
            c.and_then(|c| c.parse::<f64>().ok()).ok_or_else(|| {
                format!(
                    "{} line {}: expected numbers x_m,y_m",
                    path.display(),
                    i + 1
                )
            })
        };
        if i == 0 && cols.first().is_some_and(|c| c.parse::<f64>().is_err()) {
            continue; // a header line without '#'
        }
        pts.push([parse(cols.first())?, parse(cols.get(1))?]);
    }
    Ok(pts)
}

fn laptime(a: LaptimeArgs) -> Result<(), String> {
    let track = a.track.as_deref().map(load_track).transpose()?;
    let vehicle = load_vehicle(&a.vehicle)?;
    let path = match (&a.path, &a.offsets) {
        (Some(p), _) => {
            if !p.exists() {
                return Err(format!("path file `{}` does not exist", p.display()));
            }
            PathSource::Points(read_path_csv(p)?)
        }
        (None, Some(f)) => {
            if !f.exists() {
                return Err(format!("offsets file `{}` does not exist", f.display()));
            }
            let text = std::fs::read_to_string(f)
                .map_err(|e| format!("cannot read {}: {e}", f.display()))?;
            PathSource::Offsets(Some(serde_json::from_str(&text).map_err(|e| {
                format!(
                    "offsets file {}: expected a JSON array of numbers: {e}",
                    f.display()
                )
            })?))
        }
        (None, None) => PathSource::Offsets(None),
    };
    let request = LaptimeRequest {
        track,
        vehicle,
        path,
        points: a.points,
        lap: a.lap,
        nodes: a.nodes,
    };
    let answer = request.run().map_err(|e| {
        // The request's fields are the CLI's flags, but for the track file's
        // own nodes and the vehicle file's fields.
        let root = e.field.split(['.', '[']).next().unwrap_or_default();
        match root {
            "offsets" | "path" | "points" | "nodes" | "track" => {
                format!("--{root}: {}", e.message)
            }
            _ => e.to_string(),
        }
    })?;
    say!(
        "{}",
        serde_json::to_string_pretty(&request.report(&answer)).map_err(|e| e.to_string())?
    );
    Ok(())
}

fn parse_acquisitions(s: &str) -> Result<Vec<Acquisition>, String> {
    s.split(',')
        .map(|a| a.parse().map_err(|e| format!("--acquisition: {e}")))
        .collect()
}

/// The arms of `--arms`: inline JSON, or the path of a JSON file.
fn read_arms(spec: &str) -> Result<Vec<Arm>, String> {
    let text = if spec.trim_start().starts_with('[') {
        spec.to_string()
    } else {
        std::fs::read_to_string(spec).map_err(|e| format!("--arms {spec}: cannot read: {e}"))?
    };
    serde_json::from_str(&text).map_err(|e| format!("--arms: expected a JSON array of arms: {e}"))
}

fn write_file(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn optimize_cmd(a: OptimizeArgs) -> Result<(), String> {
    if let Some(out) = &a.out {
        check_writable_target(out, "--out")?;
    }
    if let Some(csv) = &a.csv {
        check_writable_target(csv, "--csv")?;
    }
    if let Some(dir) = &a.plot {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("--plot {}: cannot make the folder: {e}", dir.display()))?;
    }
    let track = load_track(&a.track)?;
    let vehicle = load_vehicle(&a.vehicle)?;
    let acquisitions = parse_acquisitions(&a.acquisition)?;
    let options = OptimizeOptions {
        method: a.method.unwrap_or(if a.trials.is_some() {
            Method::Bo
        } else {
            Method::Auto
        }),
        acquisition: acquisitions[0],
        initial: a.initial,
        iterations: a.iterations,
        seed: a.seed,
        nodes: a.nodes,
        points: a.points,
        fine_points: a.fine_points,
        lap: a.lap,
        margin_m: a.margin,
        containment: !a.no_containment,
        patience: a.patience,
        tolerance_s: a.tolerance,
    };
    options.validate().map_err(|e| e.to_string())?;
    if let Some(k) = a.trials {
        let comparison = match &a.arms {
            Some(arms) => Comparison {
                trials: k,
                arms: read_arms(arms)?,
            },
            None => Comparison::of_acquisitions(&acquisitions, k),
        };
        comparison
            .validate(&options)
            .map_err(|e| format!("--{e}"))?;
        let bar = ProgressBar::new((k * comparison.arms.len()) as u64);
        bar.set_style(
            ProgressStyle::with_template("{bar:30} {pos}/{len} runs {msg}").expect("template"),
        );
        let report = run_comparison(
            &track,
            &vehicle,
            &options,
            &comparison,
            None,
            &|arm, run| {
                bar.inc(1);
                bar.set_message(format!("{arm} seed {}: {:.4} s", run.seed, run.lap_time_s));
            },
        )
        .map_err(|e| e.to_string())?;
        bar.finish_and_clear();
        say!(
            "{:<10} {:<7} {:>6} {:>12} {:>10} {:>12} {:>12} {:>12}",
            "track",
            "method",
            "trials",
            "mean_best_s",
            "ci95_s",
            "fine_mean_s",
            "min_edge_mm",
            "wall_s/run"
        );
        for b in &report.bands {
            say!(
                "{:<10} {:<7} {:>6} {:>12.4} {:>10.4} {:>12.4} {:>12.1} {:>12.3}",
                report.track,
                b.arm,
                k,
                b.final_mean_s,
                b.final_ci95_s,
                b.final_fine_mean_s,
                1e3 * b
                    .runs
                    .iter()
                    .map(|r| r.min_edge_distance_m)
                    .fold(f64::INFINITY, f64::min),
                b.mean_wall_time_s
            );
        }
        if let Some(out) = &a.out {
            write_file(
                out,
                &serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?,
            )?;
        }
        if let Some(csv) = &a.csv {
            write_file(csv, &report.to_csv())?;
        }
        if let Some(dir) = &a.plot {
            let svg = raceline::plot::convergence_bands_svg(&report).map_err(|e| e.to_string())?;
            write_file(&dir.join("convergence.svg"), &svg)?;
        }
        return Ok(());
    }
    let options = options.resolved();
    let total = options.evaluation_budget() as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} evaluations  best {msg}  {per_sec}  eta {eta}",
        )
        .expect("template"),
    );
    let result = Optimization::new(&track, &vehicle, &options)
        .observer(|e| {
            bar.set_position(e.index as u64 + 1);
            if let Some(b) = e.best_lap_time_s {
                bar.set_message(format!("{b:.4} s"));
            }
        })
        .run()
        .map_err(|e| e.to_string())?;
    bar.finish_and_clear();
    let check = result
        .lap_time_check_s
        .map(|t| format!(", {t:.4} s at 4x"))
        .unwrap_or_default();
    say!(
        "{}: best lap {:.4} s ({:.4} s at {} points{check}) after {} evaluations, {:.3} m to the nearest edge, {:.2} s",
        track.name,
        result.lap_time_s,
        result.lap_time_fine_s,
        result.raceline.points.len(),
        result.history.len(),
        result.containment.min_edge_distance_m,
        result.wall_time_s
    );
    if let Some(out) = &a.out {
        let mut v = serde_json::to_value(&result).map_err(|e| e.to_string())?;
        v.as_object_mut()
            .expect("object")
            .insert("track".into(), json!(track.name));
        v.as_object_mut()
            .expect("object")
            .insert("vehicle".into(), json!(vehicle));
        write_file(
            out,
            &serde_json::to_string_pretty(&v).map_err(|e| e.to_string())?,
        )?;
    }
    if let Some(csv) = &a.csv {
        write_file(csv, &result.raceline.to_csv())?;
    }
    if let Some(dir) = &a.plot {
        for kind in raceline::plot::PlotKind::ALL {
            let svg = kind
                .render(&track, &vehicle, &result)
                .map_err(|e| e.to_string())?;
            write_file(&dir.join(format!("{}.svg", kind.name())), &svg)?;
        }
    }
    Ok(())
}
