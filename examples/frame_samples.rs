//! The reference frame of the offset-line methods at N equally spaced arc
//! lengths of a track's course, as CSV on stdout (for
//! `scripts/freepath_reference.py`, which solves the free-path NLP on it):
//! `s_m,x_m,y_m,nx,ny,w_left_m,w_right_m` per sample, the first line a
//! comment with the course's length and the offsets its standing course
//! starts and ends at.
//!
//! `cargo run --release --example frame_samples -- TRACK standing|flying N`
//! (TRACK a built-in name or a track file). A standing course is the
//! paper's (the center line's first point, one lap, on to the first node),
//! sampled with both ends; a flying lap without repeating the start.
//!
//! With a fourth argument `LINE.csv` (and optionally a fifth, K), the frame
//! is rebased on that closed line, re-sampled at K points (default 200) by
//! a periodic spline (`ReferenceFrame::rebase`: the same edges, the widths
//! measured along the new normals), as `auto` rebases on its
//! minimum-curvature line.
//!
//! `frame_samples fit TRACK standing|flying LINE.csv CONTROLS POINTS
//! [REBASE.csv K]` fits the line (e.g. the free-path reference's) into the
//! offset space with CONTROLS control values on that frame (least squares,
//! clamped into the space's bounds, as `auto` carries a line into its
//! space) and prints Algorithm 1's lap time of the fitted line at POINTS
//! samples of the space: what the space can hold of the line.
//!
//! `frame_samples edge TRACK PATH.csv` prints the smallest distance (m) of
//! the path's points to the edges of the track file, by brute force against
//! the edges alone (`TrackRegion::of_track`, as the circuits bench checks).

use raceline::laptime::LapMode;
use raceline::offset::{standing_course, OffsetSpace, ReferenceFrame, TrackRegion};
use raceline::track::Track;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: frame_samples TRACK standing|flying N";
    let (Some(track), Some(mode), Some(n)) = (args.get(1), args.get(2), args.get(3)) else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    if track == "edge" {
        let track = Track::resolve(mode).unwrap_or_else(|e| fail(e.to_string()));
        let text = std::fs::read_to_string(n).unwrap_or_else(|e| fail(format!("{n}: {e}")));
        let path = raceline::csv::read_path(&text).unwrap_or_else(|e| fail(e.to_string()));
        let d = TrackRegion::of_track(&track, 8).min_edge_distance(&path.points);
        println!("{d:.9}");
        return;
    }
    if track == "fit" {
        fit(&args[2..]);
        return;
    }
    let track = Track::resolve(track).unwrap_or_else(|e| fail(e.to_string()));
    let mode: LapMode = mode.parse().unwrap_or_else(|e: String| fail(e));
    let n: usize = n
        .parse()
        .ok()
        .filter(|&n| n >= 6)
        .unwrap_or_else(|| fail(format!("N must be an integer >= 6, got {n}")));
    let space = space_of(&track, mode, None, args.get(4), args.get(5));
    let course = space.course_m();
    let frame = space.frame();
    let [start, end] = space.ends();
    println!("# course_m={course:.17e} start_offset_m={start:.17e} end_offset_m={end:.17e}");
    println!("s_m,x_m,y_m,nx,ny,w_left_m,w_right_m");
    let step = match mode {
        LapMode::Standing => course / (n - 1) as f64,
        LapMode::Flying => course / n as f64,
    };
    for i in 0..n {
        let s = step * i as f64;
        let f = frame.at(s);
        let (wl, wr) = frame.widths(s);
        println!(
            "{s:.17e},{:.17e},{:.17e},{:.17e},{:.17e},{wl:.17e},{wr:.17e}",
            f.pos[0], f.pos[1], f.normal[0], f.normal[1]
        );
    }
}

fn fail(e: String) -> ! {
    eprintln!("frame_samples: {e}");
    std::process::exit(2)
}

fn read_points(file: &str) -> Vec<[f64; 2]> {
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| fail(format!("{file}: {e}")));
    raceline::csv::read_path(&text)
        .unwrap_or_else(|e| fail(e.to_string()))
        .points
}

/// The offset space of `track` (its own frame, or rebased on the closed
/// line of `rebase` at `k` points), with `controls` control values or the default.
fn space_of(
    track: &Track,
    mode: LapMode,
    controls: Option<usize>,
    rebase: Option<&String>,
    k: Option<&String>,
) -> OffsetSpace {
    match rebase {
        None => OffsetSpace::new(track, mode, controls, 0.0),
        Some(file) => {
            let line = read_points(file);
            let k: usize = k.map_or(200, |k| {
                k.parse().unwrap_or_else(|_| fail(format!("K: {k}")))
            });
            let points: Vec<[f64; 2]> = raceline::geometry::Spline2::periodic(&line)
                .resample_closed(k)
                .iter()
                .map(|p| p.pos)
                .collect();
            let own = ReferenceFrame::new(track, true);
            let frame = own.rebase(&points);
            match mode {
                LapMode::Flying => OffsetSpace::on_frame(frame, None, mode, controls, 0.0),
                LapMode::Standing => {
                    let (frame, first, ends) = standing_course(track, &frame, &own);
                    OffsetSpace::on_frame_with_ends(frame, first, mode, controls, 0.0, ends)
                }
            }
        }
    }
    .unwrap_or_else(|e| fail(e.to_string()))
}

/// `fit TRACK MODE LINE.csv CONTROLS POINTS [REBASE.csv K]` (module docs).
fn fit(args: &[String]) {
    let [track, mode, line, controls, points, rest @ ..] = args else {
        fail("usage: frame_samples fit TRACK standing|flying LINE.csv CONTROLS POINTS [REBASE.csv K]".into())
    };
    let track = Track::resolve(track).unwrap_or_else(|e| fail(e.to_string()));
    let mode: LapMode = mode.parse().unwrap_or_else(|e: String| fail(e));
    let number = |x: &String| -> usize {
        x.parse()
            .unwrap_or_else(|_| fail(format!("not a count: {x}")))
    };
    let space = space_of(
        &track,
        mode,
        Some(number(controls)),
        rest.first(),
        rest.get(1),
    );
    let line = read_points(line);
    let grid = space.grid(raceline::optimize::offset_line::SAMPLES_PER_CONTROL * space.dim());
    let z = space.fit(&grid, &space.offsets_of_line(&line, &grid.s));
    let path = space.grid(number(points)).path(&z);
    let vehicle_lap = |v: &str| {
        let car = raceline::vehicle::Vehicle::preset(v).unwrap_or_else(|| {
            let text = std::fs::read_to_string(v).unwrap_or_else(|e| fail(format!("{v}: {e}")));
            serde_json::from_str(&text).unwrap_or_else(|e| fail(format!("{v}: {e}")))
        });
        raceline::laptime::min_lap_time(&path, &car, mode).map(|p| p.lap_time_s)
    };
    let car = std::env::var("FIT_VEHICLE").unwrap_or_else(|_| "orca".into());
    match vehicle_lap(&car) {
        Ok(t) => println!("{t:.9}"),
        Err(e) => fail(e.to_string()),
    }
}
