use super::driver::REFIT_ALWAYS;
use super::*;
use crate::laptime::LapMode;
use crate::optimize::bayesopt::acquisition::Acquisition;
use crate::optimize::bayesopt::acquisition::{self, AcquisitionStrategy, Models};
use crate::optimize::optimize;
use crate::optimize::result::*;
use crate::optimize::Method;
use crate::optimize::OptimizeOptions;
use crate::track::Track;
use crate::vehicle::Vehicle;
use std::sync::atomic::{AtomicBool, Ordering};

fn quick(acq: Acquisition, seed: u64) -> OptimizeOptions {
    OptimizeOptions {
        method: Method::Bo,
        acquisition: acq,
        initial: 5,
        iterations: Some(10),
        seed,
        ..OptimizeOptions::default()
    }
}

fn run(track: &Track, vehicle: &Vehicle, opts: &OptimizeOptions) -> OptimizeResult {
    optimize(
        track,
        vehicle,
        opts,
        &mut |_| {},
        &AtomicBool::new(false),
        &[],
    )
    .unwrap()
}

#[test]
fn same_seed_gives_the_same_result_and_another_seed_does_not() {
    let t = Track::builtin("UCB").unwrap();
    let v = Vehicle::f110();
    let a = run(&t, &v, &quick(Acquisition::Random, 3));
    let b = run(&t, &v, &quick(Acquisition::Random, 3));
    let c = run(&t, &v, &quick(Acquisition::Random, 4));
    assert_eq!(a.w, b.w);
    assert_eq!(a.lap_time_s, b.lap_time_s);
    assert_ne!(a.history[0].w, c.history[0].w);
}

#[test]
fn best_so_far_never_increases_and_is_the_minimum_of_feasible_times() {
    let t = Track::builtin("ETHZ").unwrap();
    let r = run(&t, &Vehicle::orca(), &quick(Acquisition::Random, 1));
    let mut best = f64::INFINITY;
    for e in &r.history {
        if e.is_feasible() {
            best = best.min(e.lap_time_s.unwrap());
        }
        if best.is_finite() {
            assert_eq!(e.best_lap_time_s, Some(best));
        }
    }
    assert_eq!(r.lap_time_s, best);
    assert!(r.history[r.best_index].is_feasible());
}

#[test]
fn returned_lines_stay_inside_the_edges_less_the_margin() {
    let t = Track::builtin("ETHZMobil").unwrap();
    let orca = Vehicle::orca();
    for margin in [0.0, 0.03] {
        let opts = OptimizeOptions {
            method: Method::Bo,
            margin_m: margin,
            ..quick(Acquisition::Random, 7)
        };
        let r = run(&t, &orca, &opts);
        // Check independently, by brute-force projection, both the line at the
        // evaluation's resolution and the returned (fine) racing line.
        let eval = Evaluator::new(&t, &orca, &opts).unwrap();
        let line = eval
            .space()
            .line(&r.w, opts.points, LapMode::Standing)
            .unwrap();
        let fine: Vec<[f64; 2]> = r.raceline.points.iter().map(|p| [p.x_m, p.y_m]).collect();
        assert_eq!(fine.len(), opts.fine_points);
        let center = t.center_polyline();
        for p in line.path().into_iter().chain(fine) {
            let proj = center.project_closed(p);
            let (wl, wr) = t.widths_at(proj.segment, proj.fraction);
            assert!(proj.lateral <= wl - margin + 1e-12 && proj.lateral >= -wr + margin - 1e-12);
        }
        assert!(r.containment.min_edge_distance_m >= margin);
        // Off-track candidates never become the incumbent.
        for e in &r.history {
            if e.status == EvalStatus::OffTrack {
                assert!(e.excursion_m > 0.0);
                assert_ne!(e.index, r.best_index);
            }
        }
    }
}

#[test]
fn cancellation_stops_between_evaluations() {
    let t = Track::builtin("UCB").unwrap();
    let cancel = AtomicBool::new(false);
    let mut seen = 0;
    let r = optimize(
        &t,
        &Vehicle::f110(),
        &quick(Acquisition::Random, 2),
        &mut |e| {
            seen += 1;
            if e.index == 7 {
                cancel.store(true, Ordering::Relaxed);
            }
        },
        &cancel,
        &[],
    )
    .unwrap();
    assert_eq!(seen, 8);
    assert_eq!(r.history.len(), 8);
    assert_eq!(r.stop_reason, StopReason::Cancelled);
}

#[test]
fn a_resumed_run_ends_with_the_result_of_an_uninterrupted_one() {
    let t = Track::builtin("ETHZ").unwrap();
    let v = Vehicle::orca();
    let opts = quick(Acquisition::Ei, 5);
    let full = run(&t, &v, &opts);
    let stored: Vec<Evaluation> = full.history[..9].to_vec();
    let mut new = Vec::new();
    let resumed = optimize(
        &t,
        &v,
        &opts,
        &mut |e| new.push(e.index),
        &AtomicBool::new(false),
        &stored,
    )
    .unwrap();
    assert_eq!(resumed.w, full.w);
    assert_eq!(resumed.lap_time_s, full.lap_time_s);
    assert_eq!(new, (9..15).collect::<Vec<_>>());
    for (a, b) in resumed.history.iter().zip(&full.history) {
        assert_eq!(a.w, b.w);
        assert_eq!(a.lap_time_s, b.lap_time_s);
    }
}

#[test]
fn a_resume_takes_stored_evaluations_with_their_state_without_proposing_them_again() {
    // Stored after the JSON round trip they make through the job store.
    let t = Track::builtin("ETHZ").unwrap();
    let v = Vehicle::orca();
    let opts = quick(Acquisition::Ei, 8);
    let full = run(&t, &v, &opts);
    let text = serde_json::to_string(&full.history[..14]).unwrap();
    let mut stored: Vec<Evaluation> = serde_json::from_str(&text).unwrap();
    assert!(stored.iter().all(|e| e.resume.is_some()));
    let resumed = optimize(&t, &v, &opts, &mut |_| {}, &AtomicBool::new(false), &stored).unwrap();
    assert_eq!(resumed.w, full.w);
    assert_eq!(resumed.lap_time_s.to_bits(), full.lap_time_s.to_bits());
    // A replayed evaluation is taken as stored, not proposed again: one
    // whose offsets were altered (still with its state) is kept as it is,
    // where re-proposing would have found the original offsets.
    let marker = stored[12].w[0] * 0.5;
    stored[12].w[0] = marker;
    let taken = optimize(&t, &v, &opts, &mut |_| {}, &AtomicBool::new(false), &stored).unwrap();
    assert_eq!(taken.history[12].w[0], marker);
    // Without the state (events of older versions), replay proposes again
    // and stops taking stored evaluations at the first that differs.
    for e in &mut stored {
        e.resume = None;
    }
    let old = optimize(&t, &v, &opts, &mut |_| {}, &AtomicBool::new(false), &stored).unwrap();
    assert_eq!(old.history[12].w, full.history[12].w);
}

#[test]
fn patience_stops_a_run_that_no_longer_improves() {
    let t = Track::builtin("UCB").unwrap();
    let opts = OptimizeOptions {
        method: Method::Bo,
        iterations: Some(200),
        patience: Some(5),
        tolerance_s: 10.0,
        ..quick(Acquisition::Random, 1)
    };
    let r = run(&t, &Vehicle::f110(), &opts);
    // Nothing improves by 10 s: the run stops 5 evaluations after the initial ones.
    assert_eq!(r.stop_reason, StopReason::Converged);
    assert_eq!(r.history.len(), opts.initial + 5);
}

#[test]
fn fine_lap_time_is_the_same_line_at_more_points() {
    let t = Track::builtin("UCB").unwrap();
    let r = run(&t, &Vehicle::f110(), &quick(Acquisition::Random, 9));
    assert_eq!(r.raceline.points.len(), 1000);
    // The returned points, timed afresh by Algorithm 1, give the fine lap time.
    let path: Vec<[f64; 2]> = r.raceline.points.iter().map(|p| [p.x_m, p.y_m]).collect();
    let again = crate::laptime::min_lap_time(&path, &Vehicle::f110(), LapMode::Standing).unwrap();
    assert!((again.lap_time_s - r.lap_time_fine_s).abs() < 1e-6 * r.lap_time_fine_s);
    // The same line at 100 and 1000 points: the two resolutions agree to a
    // few per cent (the paper's code differs by up to 3.5 % in hairpins).
    assert!((r.lap_time_fine_s - r.lap_time_s).abs() < 0.05 * r.lap_time_s);
    assert_eq!(r.node_markers[0].after, 0);
}

/// A smooth 10-dimensional test function on the unit box with its minimum 0
/// at x* (a rotated, anisotropic bowl plus a ripple), no constraint.
struct Synthetic;

impl Problem for Synthetic {
    fn dim(&self) -> usize {
        10
    }
    fn params_of_unit(&self, x: &[f64]) -> Vec<f64> {
        x.to_vec()
    }
    fn unit_of_params(&self, w: &[f64]) -> Vec<f64> {
        w.to_vec()
    }
    fn evaluate(&self, w: &[f64]) -> Outcome {
        let f: f64 = w
            .iter()
            .enumerate()
            .map(|(i, &x)| {
                let d = x - (0.2 + 0.06 * i as f64);
                (1.0 + i as f64 / 3.0) * d * d + 0.05 * (1.0 - (6.0 * d).cos())
            })
            .sum();
        Outcome::unconstrained(Some(f), None)
    }
    fn constrained(&self) -> bool {
        false
    }
    fn margin(&self) -> f64 {
        0.0
    }
    fn constraint_scale(&self) -> f64 {
        1.0
    }
}

#[test]
fn bayesian_optimisation_beats_random_search_on_a_10d_function() {
    let budget = |acq, seed| OptimizeOptions {
        method: Method::Bo,
        acquisition: acq,
        initial: 10,
        iterations: Some(40),
        seed,
        ..OptimizeOptions::default()
    };
    let best = |acq, seed| {
        let r = search(
            &Synthetic,
            &budget(acq, seed),
            &mut |_| {},
            &AtomicBool::new(false),
            &[],
        );
        r.best.unwrap().1
    };
    for seed in 0..3 {
        let (bo, rs) = (best(Acquisition::Ei, seed), best(Acquisition::Random, seed));
        // Same seed, same 10 initial points: BO must do better with its 40 picks.
        assert!(bo < 0.5 * rs, "seed {seed}: EI {bo} vs random {rs}");
    }
}

/// Feasible only where x_0 > 0.9 (a narrow band of the box); objective sum x_i^2.
struct NarrowFeasible;

impl Problem for NarrowFeasible {
    fn dim(&self) -> usize {
        3
    }
    fn params_of_unit(&self, x: &[f64]) -> Vec<f64> {
        x.to_vec()
    }
    fn unit_of_params(&self, w: &[f64]) -> Vec<f64> {
        w.to_vec()
    }
    fn evaluate(&self, w: &[f64]) -> Outcome {
        let edge = w[0] - 0.9;
        Outcome {
            lap_time_s: Some(w.iter().map(|x| x * x).sum()),
            status: if edge >= 0.0 {
                EvalStatus::Ok
            } else {
                EvalStatus::OffTrack
            },
            solver_status: None,
            excursion_m: (-edge).max(0.0),
            min_edge_distance_m: Some(edge),
            message: None,
        }
    }
    fn constrained(&self) -> bool {
        true
    }
    fn margin(&self) -> f64 {
        0.0
    }
    fn constraint_scale(&self) -> f64 {
        1.0
    }
}

#[test]
fn patience_waits_for_a_feasible_line_and_the_constrained_search_finds_one() {
    let opts = |seed| OptimizeOptions {
        method: Method::Bo,
        initial: 3,
        iterations: Some(30),
        patience: Some(2),
        seed,
        ..OptimizeOptions::default()
    };
    // A seed whose initial draws all miss the feasible band.
    let seed = (0..100)
        .find(|&s| {
            let o = OptimizeOptions {
                method: Method::Bo,
                iterations: Some(0),
                ..opts(s)
            };
            search(
                &NarrowFeasible,
                &o,
                &mut |_| {},
                &AtomicBool::new(false),
                &[],
            )
            .best
            .is_none()
        })
        .expect("a seed with an infeasible initial design");
    let r = search(
        &NarrowFeasible,
        &opts(seed),
        &mut |_| {},
        &AtomicBool::new(false),
        &[],
    );
    // Counting patience from the initial design would have stopped after 5
    // evaluations with nothing to show; the search goes on and finds the band.
    let (best, _) = r.best.expect("the constrained search finds the band");
    assert!(r.history[best].is_feasible());
    let first_feasible = r.history.iter().position(Evaluation::is_feasible).unwrap();
    assert!(first_feasible >= 3);
    if r.stop_reason == StopReason::Converged {
        assert!(r.history.len() >= first_feasible + 1 + 2);
    }
}

#[test]
fn replay_is_matched_by_evaluation_index_not_position() {
    let t = Track::builtin("UCB").unwrap();
    let v = Vehicle::f110();
    let opts = quick(Acquisition::Ei, 8);
    let full = run(&t, &v, &opts);
    // Stored events out of order and with a gap (event 4 lost): 0..4 are
    // replayed, the rest recomputed. Matching by position would replay none.
    let mut stored: Vec<Evaluation> = full.history[..9]
        .iter()
        .filter(|e| e.index != 4)
        .cloned()
        .collect();
    stored.reverse();
    let mut new = Vec::new();
    let resumed = optimize(
        &t,
        &v,
        &opts,
        &mut |e| new.push(e.index),
        &AtomicBool::new(false),
        &stored,
    )
    .unwrap();
    assert_eq!(new, (4..15).collect::<Vec<_>>());
    assert_eq!(resumed.w, full.w);
    assert_eq!(resumed.lap_time_s, full.lap_time_s);
}

#[test]
fn without_a_feasible_initial_line_the_center_candidate_is_tried_next() {
    // Monza with enough nodes for its center candidate to stay on the track;
    // random offsets in 47 dimensions all leave it.
    let t = Track::builtin("Monza").unwrap();
    let car = Vehicle::new("car", 750.0, 1.6, 1.4).unwrap();
    let opts = OptimizeOptions {
        method: Method::Bo,
        initial: 4,
        iterations: Some(2),
        nodes: Some(60),
        acquisition: Acquisition::Random,
        ..OptimizeOptions::default()
    };
    let r = run(&t, &car, &opts);
    assert!(r.history[..4].iter().all(|e| !e.is_feasible()));
    assert!(
        r.history[4].w.iter().all(|&w| w.abs() < 1e-12),
        "{:?}",
        r.history[4].w
    );
    assert!(r.history[4].is_feasible());
    assert_eq!(r.best_index, 4);
    assert!(r.containment.inside());
}

#[test]
fn a_run_resumed_between_hyperparameter_fits_ends_as_the_uninterrupted_one() {
    // Between fits (every few points from 21 on, and past REFIT_ALWAYS at
    // 20 % growth) the models extend the factor of the last fit; the run is
    // cut where the last fit is a few points back, inside the paper's
    // budget and past it.
    let opts = OptimizeOptions {
        method: Method::Bo,
        initial: 10,
        iterations: Some(REFIT_ALWAYS + 15),
        seed: 4,
        ..OptimizeOptions::default()
    };
    let never = AtomicBool::new(false);
    let full = search(&Synthetic, &opts, &mut |_| {}, &never, &[]);
    let fitted_at = |i: usize| full.history[i].resume.as_ref().unwrap().fitted_at;
    for range in [25..REFIT_ALWAYS, REFIT_ALWAYS..full.history.len() - 2] {
        let cut = range
            .clone()
            .find(|&i| fitted_at(i).is_some_and(|f| f + 2 <= i))
            .expect("an evaluation between fits");
        let stored: Vec<Evaluation> = full.history[..=cut].to_vec();
        let resumed = search(&Synthetic, &opts, &mut |_| {}, &never, &stored);
        assert_eq!(resumed.history.len(), full.history.len());
        for (a, b) in resumed.history.iter().zip(&full.history) {
            assert_eq!(a.w, b.w, "cut at {cut}: evaluation {}", a.index);
        }
        assert_eq!(resumed.best, full.best);
    }
}

/// EI as a user outside the crate would write it, from the public pieces.
struct UserLogEi<'a> {
    gp: &'a crate::optimize::bayesopt::gp::Gp,
    best: f64,
}

impl acquisition::AcquisitionFunction for UserLogEi<'_> {
    fn forward(&self, x: &[f64]) -> f64 {
        let (m, v) = self.gp.predict(x);
        acquisition::log_expected_improvement(m, v.sqrt().max(1e-12), self.best)
    }

    fn forward_with_gradient(&self, x: &[f64]) -> Option<(f64, Vec<f64>)> {
        let (m, s, dm, ds) = acquisition::mean_std_with_gradient(self.gp, x);
        let (v, dv_dm, dv_ds) =
            acquisition::log_expected_improvement_with_gradient(m, s, self.best);
        Some((
            v,
            dm.iter()
                .zip(&ds)
                .map(|(a, b)| dv_dm * a + dv_ds * b)
                .collect(),
        ))
    }

    fn value(&self, x: &[f64]) -> f64 {
        let (m, v) = self.gp.predict(x);
        acquisition::expected_improvement(m, v.sqrt().max(1e-12), self.best)
    }
}

struct UserEi;

impl AcquisitionStrategy for UserEi {
    fn build<'a>(&self, models: &Models<'a>) -> Box<dyn acquisition::AcquisitionFunction + 'a> {
        models.constrained(Box::new(UserLogEi {
            gp: models.objective,
            best: models.best,
        }))
    }
}

#[test]
fn a_user_strategy_equal_to_ei_reproduces_the_builtin_ei_run_bit_for_bit() {
    let t = Track::builtin("UCB").unwrap();
    let v = Vehicle::f110();
    let opts = OptimizeOptions {
        iterations: Some(20),
        ..quick(Acquisition::Ei, 2)
    };
    let builtin = run(&t, &v, &opts);
    let user = crate::optimize::Optimization::new(&t, &v, &opts)
        .acquisition_strategy(UserEi)
        .run()
        .unwrap();
    assert_eq!(user.history.len(), builtin.history.len());
    for (a, b) in user.history.iter().zip(&builtin.history) {
        assert_eq!(a.w, b.w, "evaluation {}", a.index);
        assert_eq!(
            a.acquisition_value.map(f64::to_bits),
            b.acquisition_value.map(f64::to_bits)
        );
    }
    assert_eq!(user.lap_time_s.to_bits(), builtin.lap_time_s.to_bits());
    // And a different acquisition does change the run.
    let nei = run(&t, &v, &quick(Acquisition::Nei, 2));
    assert_ne!(
        nei.history[6..].iter().map(|e| &e.w).collect::<Vec<_>>(),
        builtin.history[6..15]
            .iter()
            .map(|e| &e.w)
            .collect::<Vec<_>>()
    );
}
