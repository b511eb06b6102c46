//! Command-line interface: argument parsing and the subcommands.

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use raceline::candidate::default_nodes;
use raceline::geometry::Point;
use raceline::laptime::LapMode;
use raceline::optimize::{
    run_comparison, Acquisition, Arm, Comparison, CsvExport, CsvLayout, Effort, MarginSource,
    Method, Optimization, OptimizeOptions, MIN_STEP_M,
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
    /// CSV of path points: columns `x_m`/`y_m` (or `x`/`y`) by name where
    /// there is a header (with or without `#`), else the first two; `,`,
    /// `;` or tab separated, so a racing-line CSV this tool wrote reads back.
    /// A last point equal to the first closes the loop of a flying lap and
    /// is the finish of a standing start.
    #[arg(long)]
    path: Option<PathBuf>,
    /// Re-sampled points of a candidate line (not with --path: a path is
    /// timed at its own points). Default: chosen from the line, doubling
    /// from 250 until the lap time changes by less than 0.05 % (at most
    /// 32 000); the report's `resolution` says which.
    #[arg(long, conflicts_with = "path")]
    points: Option<usize>,
    /// `standing` (from standstill, the paper's) or `flying` (closed loop).
    #[arg(long, default_value = "standing")]
    lap: LapMode,
    /// Nodes, 3 to 60 (default: the track's own; on tracks without, placed by curvature and refined to stay on the track, at most this many, default 40).
    #[arg(long)]
    nodes: Option<usize>,
    #[command(flatten)]
    ggv: GgvArgs,
}

#[derive(Args, Debug)]
struct GgvArgs {
    /// TU Munich's ggv diagram (`ggv.csv`: v_mps, ax_max_mps2,
    /// ay_max_mps2) as the car's grip, with --ax-max-machines; the vehicle
    /// gives the mass, axles, drag, top speed and width.
    #[arg(long, requires = "ax_max_machines")]
    ggv: Option<PathBuf>,
    /// TU Munich's `ax_max_machines.csv` (v_mps, ax_max_machines_mps2) as
    /// the car's driving limit (a force, then a power), with --ggv.
    #[arg(long, requires = "ggv")]
    ax_max_machines: Option<PathBuf>,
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
    /// iterations (the other methods, default 300; for `auto` with `--lap
    /// standing`, after `bo`'s 100, 102 000 path points' worth: 125 to 270
    /// by the track's points, e.g. 125 on ETHZ, 270 on UCB), then the joint
    /// polish (at most 200 Newton iterations).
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
    /// Safety margin to the edges (m). Default: half the vehicle's `width`
    /// plus 5 % of it (the whole car on the track), 0 for a vehicle
    /// without a width.
    #[arg(long)]
    margin: Option<f64>,
    /// Bound only the nodes, as the paper does (for parity runs).
    #[arg(long)]
    no_containment: bool,
    /// Stop when the best lap has not improved by --tolerance for this many evaluations.
    #[arg(long)]
    patience: Option<usize>,
    /// Improvement that counts for --patience (s).
    #[arg(long, default_value_t = OptimizeOptions::default().tolerance_s)]
    tolerance: f64,
    /// Time traded for quality by the offset-line methods: `low` (half the
    /// default descent budget), `normal` (the default) or `high` (twice the
    /// budget and, for `auto`, several starts, each a short coarse descent,
    /// the fastest descended in full; the summary reports them).
    #[arg(long, default_value = "normal")]
    effort: Effort,
    #[command(flatten)]
    ggv: GgvArgs,
    /// Write the full result (or trials report) as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Write the racing line as CSV here (see --csv-format); with --trials
    /// the comparison table (one row per arm).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Columns of --csv: `tum` (TUM's traj_race_cl:
    /// `s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2`, psi 0 = north) or
    /// `f1tenth` (waypoints `x_m,y_m,yaw_rad,v_mps`, yaw 0 = east).
    #[arg(long, default_value = "tum")]
    csv_format: CsvLayout,
    /// Write --csv at this fixed arc-length step (m) instead of the line's
    /// own points.
    #[arg(long)]
    step: Option<f64>,
    /// Add the limit that holds the car at each point as a last column
    /// `active_limit` of a `tum` --csv (grip, diamond, traction, drive, power,
    /// brake, top_speed).
    #[arg(long)]
    csv_active_limit: bool,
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

/// Progress of a run on stderr: a bar on a terminal; elsewhere (a log file,
/// CI) a line every [`Progress::EVERY`] (or every `RACELINE_PROGRESS_SECONDS`
/// seconds, 0: every evaluation). The remaining time is estimated
/// from the recent pace (the last [`Progress::WINDOW`]), since a
/// descent's later evaluations cost more than its first.
struct Progress {
    bar: Option<ProgressBar>,
    total: usize,
    every: std::time::Duration,
    start: std::time::Instant,
    last_line: std::time::Instant,
    /// (time since start, evaluations done) samples of the recent pace.
    pace: std::collections::VecDeque<(f64, usize)>,
    best: Option<f64>,
}

impl Progress {
    const EVERY: std::time::Duration = std::time::Duration::from_secs(5);
    const WINDOW: f64 = 15.0;

    fn new(total: usize) -> Progress {
        let bar = std::io::IsTerminal::is_terminal(&std::io::stderr()).then(|| {
            let bar = ProgressBar::new(total as u64);
            bar.set_style(
                ProgressStyle::with_template("{bar:30} {pos}/{len} evaluations  {msg}")
                    .expect("template"),
            );
            bar
        });
        let now = std::time::Instant::now();
        let every = std::env::var("RACELINE_PROGRESS_SECONDS")
            .ok()
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s >= 0.0)
            .map_or(Self::EVERY, std::time::Duration::from_secs_f64);
        Progress {
            bar,
            total,
            every,
            start: now,
            last_line: now,
            pace: std::collections::VecDeque::new(),
            best: None,
        }
    }

    /// The seconds left at the recent pace, if there is one.
    fn eta_s(&self, done: usize) -> Option<f64> {
        let (&(t0, n0), &(t1, n1)) = (self.pace.front()?, self.pace.back()?);
        (n1 > n0 && t1 > t0)
            .then(|| (self.total.saturating_sub(done)) as f64 * (t1 - t0) / (n1 - n0) as f64)
    }

    fn update(&mut self, done: usize, best: Option<f64>) {
        let t = self.start.elapsed().as_secs_f64();
        self.pace.push_back((t, done));
        while self.pace.len() > 2 && self.pace.front().is_some_and(|p| t - p.0 > Self::WINDOW) {
            self.pace.pop_front();
        }
        if best.is_some() {
            self.best = best;
        }
        let best = self.best.map_or("-".to_string(), |b| format!("{b:.4} s"));
        let eta = self
            .eta_s(done)
            .map_or(String::new(), |s| format!(", about {s:.0} s left"));
        match &self.bar {
            Some(bar) => {
                bar.set_position(done as u64);
                bar.set_message(format!("best {best}{eta}"));
            }
            None if self.last_line.elapsed() >= self.every => {
                self.last_line = std::time::Instant::now();
                eprintln!(
                    "progress: {done}/{} evaluations, best {best}, {t:.0} s{eta}",
                    self.total
                );
            }
            None => {}
        }
    }

    /// The run ended after `done` evaluations (fewer than the budget when
    /// it converged): the bar ends full.
    fn finish(&mut self, done: usize) {
        if let Some(bar) = &self.bar {
            bar.set_length(done as u64);
            bar.set_position(done as u64);
            bar.finish_and_clear();
        } else {
            eprintln!(
                "progress: done, {done} evaluations in {:.1} s",
                self.start.elapsed().as_secs_f64()
            );
        }
    }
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
    // By name, not by parsing the built-in track (resolve parses it once).
    let builtin = Track::builtin_names()
        .iter()
        .any(|n| n.eq_ignore_ascii_case(spec));
    if !builtin && looks_like_file(spec) && !Path::new(spec).exists() {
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

/// Reads a path CSV with the tool's one reader ([`raceline::csv::read_path`]);
/// a closing point equal to the first is the finish of a standing start.
fn read_path_csv(path: &Path, lap: LapMode) -> Result<Vec<Point>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let read = raceline::csv::read_path(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut points = read.points;
    if read.closed && lap == LapMode::Standing {
        points.push(points[0]);
    }
    Ok(points)
}

/// The vehicle of `--vehicle`, with `--ggv` and `--ax-max-machines` (where
/// given) as its grip and driving limit.
fn load_vehicle_with(name: &str, g: &GgvArgs) -> Result<Vehicle, String> {
    let mut vehicle = load_vehicle(name)?;
    if let (Some(ggv), Some(machines)) = (&g.ggv, &g.ax_max_machines) {
        let read = |p: &PathBuf, flag: &str| {
            std::fs::read_to_string(p).map_err(|e| format!("{flag} {}: {e}", p.display()))
        };
        let (v, fit) = vehicle
            .with_ggv(&read(ggv, "--ggv")?, &read(machines, "--ax-max-machines")?)
            .map_err(|e| match e.field {
                "ggv" => format!("--ggv {}: a row of three non-negative numbers (v_mps, ax_max_mps2, ay_max_mps2), at least two rows", ggv.display()),
                "ax_max_machines" => format!("--ax-max-machines {}: a row of two non-negative numbers (v_mps, ax_max_machines_mps2), at least two rows", machines.display()),
                _ => e.to_string(),
            })?;
        eprintln!(
            "ggv vehicle: {}; worst error up to {:.1} m/s ax {:.3}, ay {:.3}, machine {:.3} m/s^2",
            v.source.as_deref().unwrap_or_default(),
            fit.top_speed_mps,
            fit.ax_error_mps2,
            fit.ay_error_mps2,
            fit.machine_error_mps2
        );
        vehicle = v;
    }
    Ok(vehicle)
}

fn laptime(a: LaptimeArgs) -> Result<(), String> {
    let track = a.track.as_deref().map(load_track).transpose()?;
    let vehicle = load_vehicle_with(&a.vehicle, &a.ggv)?;
    let path = match (&a.path, &a.offsets) {
        (Some(p), _) => {
            if !p.exists() {
                return Err(format!("path file `{}` does not exist", p.display()));
            }
            PathSource::Points(read_path_csv(p, a.lap)?)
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
        crate::report_json::to_string(&request.report(&answer)).map_err(|e| e.to_string())?
    );
    Ok(())
}

/// One line on the starts of `auto`'s global layer: their lap times on the
/// search's grid, spread and winner.
fn search_summary(search: &raceline::optimize::SearchReport) -> String {
    let times: Vec<f64> = search.starts.iter().filter_map(|s| s.lap_time_s).collect();
    let (lo, hi) = times
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
            (a.min(t), b.max(t))
        });
    let each: Vec<String> = search
        .starts
        .iter()
        .map(|s| match s.lap_time_s {
            Some(t) => format!("{} {t:.4}", s.label),
            None => format!("{} -", s.label),
        })
        .collect();
    format!(
        "search: {} starts on {} control values ({} points), {:.4} to {:.4} s, won by {}: {}",
        search.starts.len(),
        search.controls,
        search.points,
        lo,
        hi,
        search.winner,
        each.join(", ")
    )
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
    let vehicle = load_vehicle_with(&a.vehicle, &a.ggv)?;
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
        margin_m: a.margin.unwrap_or(0.0),
        margin_source: MarginSource::Options,
        containment: !a.no_containment,
        patience: a.patience,
        tolerance_s: a.tolerance,
        effort: a.effort,
    };
    let options = if a.margin.is_none() {
        options.margin_for(&vehicle)
    } else {
        options
    };
    if let Some(step) = a.step {
        if !(step.is_finite() && step >= MIN_STEP_M) {
            return Err(format!(
                "--step: must be a number of metres of at least {MIN_STEP_M}, got {step}"
            ));
        }
    }
    let export = CsvExport {
        layout: a.csv_format,
        step_m: a.step,
        active_limit: a.csv_active_limit,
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
                &crate::report_json::to_string(&report).map_err(|e| e.to_string())?,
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
    let warnings = raceline::vehicle::plausibility(&vehicle, &track);
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let mut progress = Progress::new(options.evaluation_budget());
    let result = Optimization::new(&track, &vehicle, &options)
        .observer(|e| progress.update(e.index + 1, e.best_lap_time_s))
        .run()
        .map_err(|e| e.to_string())?;
    progress.finish(result.history.len());
    let lap = result.lap_time();
    say!(
        "{}: lap {:.4} s ({} points{}; {:.4} s on the search's grid) after {} evaluations, {:.3} m to the nearest edge (margin {:.3} m{}), {:.2} s",
        track.name,
        lap.lap_time_s,
        lap.points,
        if lap.converged { ", converged" } else { "" },
        result.lap_time_s,
        result.history.len(),
        result.containment.min_edge_distance_m,
        options.margin_m,
        match options.margin_source {
            MarginSource::VehicleWidth => " from the car's width",
            MarginSource::None => ": the vehicle has no width",
            MarginSource::Options => "",
        },
        result.wall_time_s
    );
    if let Some(search) = &result.search {
        say!("{}", search_summary(search));
    }
    if let Some(out) = &a.out {
        let mut v = serde_json::to_value(&result).map_err(|e| e.to_string())?;
        v.as_object_mut()
            .expect("object")
            .insert("track".into(), json!(track.name));
        v.as_object_mut()
            .expect("object")
            .insert("vehicle".into(), json!(vehicle));
        v.as_object_mut()
            .expect("object")
            .insert("warnings".into(), json!(warnings));
        write_file(
            out,
            &crate::report_json::to_string(&v).map_err(|e| e.to_string())?,
        )?;
    }
    if let Some(csv) = &a.csv {
        write_file(csv, &result.raceline.to_csv_with(&export))?;
    }
    if let Some(dir) = &a.plot {
        for kind in raceline::plot::PlotKind::ALL {
            if !kind.applies_to(&result) {
                continue;
            }
            let svg = kind
                .render(&track, &vehicle, &result)
                .map_err(|e| e.to_string())?;
            write_file(&dir.join(format!("{}.svg", kind.name())), &svg)?;
        }
    }
    Ok(())
}
