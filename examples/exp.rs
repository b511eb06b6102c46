use raceline::geometry::Spline2;
use raceline::laptime::{min_lap_time, LapMode};
use raceline::offset::{OffsetSpace, TrackRegion};
use raceline::optimize::{mincurv, mintime};
use raceline::track::Track;
use raceline::vehicle::Vehicle;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let spacing: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(5.0);
    let iters: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(200);
    let veh = Vehicle {
        name: "car".into(),
        mass: 1250.0,
        lf: 1.4,
        lr: 1.6,
        mu: 1.0,
        g: 9.81,
    };
    let only = args.get(3).cloned();
    for name in [
        "Monza",
        "Silverstone",
        "Spielberg",
        "Hockenheim",
        "Norisring",
        "BrandsHatch",
    ] {
        if let Some(o) = &only {
            if o != name {
                continue;
            }
        }
        let t0 = Instant::now();
        let track = Track::builtin(name).unwrap();
        let space = OffsetSpace::new(&track, LapMode::Flying, None, 0.6).unwrap();
        let n = (space.dim() as f64 * spacing).round() as usize;
        let grid = space.grid(n);
        let zero = vec![0.0; space.dim()];
        let mut mci = 0;
        let zc = mincurv::min_curvature(&space, &grid, &zero, 30, &mut |_, _, _| {
            mci += 1;
            true
        })
        .unwrap();
        eprint!("mc iters {mci} ");
        let t_mc = t0.elapsed().as_secs_f64();
        let lap = |z: &[f64], m: usize| {
            min_lap_time(&space.grid(m).path(z), &veh, LapMode::Flying)
                .unwrap()
                .lap_time_s
        };
        let mc = lap(&zc, n);
        let mut count = 0;
        let r = mintime::min_time(&space, &grid, &veh, &zc, iters, &mut |_, _, _| {
            count += 1;
            true
        });
        let t_all = t0.elapsed().as_secs_f64();
        let mt = lap(&r.x, n);
        let mt4 = lap(&r.x, 4 * n);
        let text =
            std::fs::read_to_string(format!("tracks/tumftm/racelines/{name}_mincurv.csv")).unwrap();
        let pts: Vec<[f64; 2]> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| {
                let v: Vec<f64> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
                [v[0], v[1]]
            })
            .collect();
        let sp = Spline2::periodic(&pts);
        let tum = |m: usize| {
            let p: Vec<[f64; 2]> = sp.resample_closed(m).iter().map(|q| q.pos).collect();
            min_lap_time(&p, &veh, LapMode::Flying).unwrap().lap_time_s
        };
        let (tn, t4) = (tum(n), tum(4 * n));
        let region =
            TrackRegion::from_edge_points(space.frame().left_edge(), space.frame().right_edge(), 8);
        let dist = region.min_edge_distance(&space.grid(10 * n).path(&r.x));
        println!("{name:12} n={n:5} ctl={:4} mc={mc:.3} mt={mt:.3} mt4={mt4:.3} tum={tn:.3} tum4={t4:.3} ratio4={:.4} iters={count} edge={dist:.3} t_mc={t_mc:.1}s t={t_all:.1}s",
            space.dim(), mt4 / t4);
    }
}
