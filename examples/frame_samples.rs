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
    let fail = |e: String| -> ! {
        eprintln!("frame_samples: {e}");
        std::process::exit(2)
    };
    if track == "edge" {
        let track = Track::resolve(mode).unwrap_or_else(|e| fail(e.to_string()));
        let text = std::fs::read_to_string(n).unwrap_or_else(|e| fail(format!("{n}: {e}")));
        let path = raceline::csv::read_path(&text).unwrap_or_else(|e| fail(e.to_string()));
        let d = TrackRegion::of_track(&track, 8).min_edge_distance(&path.points);
        println!("{d:.9}");
        return;
    }
    let track = Track::resolve(track).unwrap_or_else(|e| fail(e.to_string()));
    let mode: LapMode = mode.parse().unwrap_or_else(|e: String| fail(e));
    let n: usize = n
        .parse()
        .ok()
        .filter(|&n| n >= 6)
        .unwrap_or_else(|| fail(format!("N must be an integer >= 6, got {n}")));
    let space = match args.get(4) {
        None => OffsetSpace::new(&track, mode, None, 0.0),
        Some(file) => {
            let text =
                std::fs::read_to_string(file).unwrap_or_else(|e| fail(format!("{file}: {e}")));
            let line = raceline::csv::read_path(&text).unwrap_or_else(|e| fail(e.to_string()));
            let k: usize = args.get(5).map_or(200, |k| {
                k.parse().unwrap_or_else(|_| fail(format!("K: {k}")))
            });
            let points: Vec<[f64; 2]> = raceline::geometry::Spline2::periodic(&line.points)
                .resample_closed(k)
                .iter()
                .map(|p| p.pos)
                .collect();
            let own = ReferenceFrame::new(&track, true);
            let frame = own.rebase(&points);
            match mode {
                LapMode::Flying => OffsetSpace::on_frame(frame, None, mode, None, 0.0),
                LapMode::Standing => {
                    let (frame, first, ends) = standing_course(&track, &frame, &own);
                    OffsetSpace::on_frame_with_ends(frame, first, mode, None, 0.0, ends)
                }
            }
        }
    }
    .unwrap_or_else(|e| fail(e.to_string()));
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
