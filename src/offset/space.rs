//! Offset lines: p(s) = c(s) + d(s) n(s) on the reference frame, with the
//! lateral offset d a cubic B-spline of control values z placed by
//! curvature (dense in corners). Because d is a convex combination of four
//! control values, bounding each control value by the narrowest room over
//! its support keeps the whole line inside the edges less the margin, at
//! every s and not only at sample points; the bounds also keep d kappa_c
//! below 1, so the line never folds over the reference.

use super::bspline::{Basis, CubicBSpline, KnotSpline};
use super::frame::{FramePoint, ReferenceFrame};
use crate::geometry::Point;
use crate::laptime::{JointSample, LapMode};
use crate::track::Track;

/// Control values per metre on a straight, as a multiple of 1 / track width.
const STRAIGHT_SPACING_WIDTHS: f64 = 3.0;
/// Heading change (rad) per control value in corners.
const CORNER_TURN_RAD: f64 = 0.12;
/// Fraction of the radius of curvature an offset may reach towards the
/// center of a bend (d kappa_c <= this). Closer to 1 the line's own
/// curvature, kappa_c / (1 - d kappa_c), grows so fast between samples that
/// the descent finds lines that are fast only at the sampled points: with
/// 0.9, `auto` on ETHZ (flying) gave 6.36 s at the optimised points and
/// 6.85 s at 4x the points; with 0.5, 6.13 s and 6.32 s. On the full-size
/// circuits the limit does not bind but on Norisring's hairpin.
const MAX_FOLD: f64 = 0.5;
/// Share of its largest weight from which a sample counts as beside a
/// control value's peak (for [`OffsetSpace::relaxed`]).
const PEAK_SHARE: f64 = 0.9;
/// Share of its largest weight from which a sample counts towards a
/// control value's loose bound (for [`OffsetSpace::loosened`]): the
/// samples of about the middle two of its four spans.
const LOOSE_SHARE: f64 = 0.5;
/// How far inside the room [`OffsetSpace::tighten`] puts a line that left
/// it (m).
pub const TIGHTEN_SLACK_M: f64 = 1e-4;
/// Fewest and most control values.
const MIN_CONTROLS: usize = 12;
/// Most control values.
pub const MAX_CONTROLS: usize = 600;

/// What stops an offset space from being built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OffsetError {
    /// The track is narrower than twice the margin somewhere.
    #[error("the track is narrower than twice the margin ({margin_m} m) near s = {s_m:.1} m")]
    TooNarrow {
        /// Arc length of the reference where it is (m).
        s_m: f64,
        /// The margin asked for (m).
        margin_m: f64,
    },
    /// A control count outside the supported range.
    #[error("the offset line takes between {MIN_CONTROLS} and {MAX_CONTROLS} nodes, got {0}")]
    Controls(usize),
}

/// The space of offset lines of one track and lap mode.
#[derive(Clone, Debug)]
pub struct OffsetSpace {
    frame: ReferenceFrame,
    mode: LapMode,
    /// Arc length of the course: the lap for a flying lap; for a standing
    /// start the course of the paper's construction (from the start to the
    /// first node, around and to the first node again) where the track has
    /// nodes, else one lap.
    course_m: f64,
    spline: Spline,
    /// u(s) on a uniform grid of the course: the integral of the control
    /// density, which is piecewise linear between the grid points, so that
    /// u(s) is piecewise quadratic and its slope continuous. (With u(s)
    /// piecewise linear the line has a tiny kink at every grid point, and
    /// its lap time grows without bound as the line is sampled finer.)
    warp: Vec<f64>,
    /// du/ds times the grid spacing at every grid point.
    rate: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// The bounds that keep the whole line inside by the convex hull
    /// property (the narrowest room over each control value's support):
    /// `lower`/`upper` unless the space is [`OffsetSpace::relaxed`], and
    /// never tightened past them.
    hull: [Vec<f64>; 2],
    /// The room beside each control value's peak (the samples where its
    /// weight is at least [`PEAK_SHARE`] of its largest): the bounds of a
    /// relaxed space.
    peak: [Vec<f64>; 2],
    /// The widest room over the samples where each control value has at
    /// least [`LOOSE_SHARE`] of its largest weight: the bounds of a
    /// [`OffsetSpace::loosened`] space.
    loose: [Vec<f64>; 2],
    margin_m: f64,
    /// Offsets the standing course starts and ends at (m).
    ends: [f64; 2],
}

/// The B-spline of a space's offsets: on uniform knots (every space a
/// constructor builds) or on knots split where a line needs freedom
/// ([`OffsetSpace::split_where`]).
#[derive(Clone, Debug)]
enum Spline {
    Uniform(CubicBSpline),
    Knots(KnotSpline),
}

impl Spline {
    fn basis(&self, u: f64) -> Basis {
        match self {
            Spline::Uniform(b) => b.basis(u),
            Spline::Knots(k) => k.basis(u),
        }
    }

    /// The range of u.
    fn range(&self) -> f64 {
        match self {
            Spline::Uniform(b) => b.spans() as f64,
            Spline::Knots(k) => k.range(),
        }
    }

    /// Where control value m peaks, in u.
    fn peak(&self, m: usize) -> f64 {
        match self {
            // Periodic: control m's basis is centred on u = m.
            Spline::Uniform(b) if b.spans() == b.controls() => m as f64,
            // Clamped: Greville-like position.
            Spline::Uniform(b) => (m as f64 - 1.0).clamp(0.0, b.spans() as f64),
            Spline::Knots(k) => k.greville(m),
        }
    }

    fn knots(&self) -> KnotSpline {
        match self {
            Spline::Uniform(b) => KnotSpline::of_uniform(b),
            Spline::Knots(k) => k.clone(),
        }
    }
}

/// The samples of an offset line at fixed arc lengths, with everything an
/// evaluation needs precomputed.
#[derive(Clone, Debug)]
pub struct OffsetGrid {
    /// Arc length of every sample on the reference (m).
    pub s: Vec<f64>,
    /// Reference point of every sample.
    pub frame: Vec<FramePoint>,
    /// B-spline basis of every sample.
    pub basis: Vec<Basis>,
}

impl OffsetSpace {
    /// The offset space of `track` for `mode` with `controls` control values
    /// (`None`: from the track's length and curvature) and a margin to the edges (m).
    pub fn new(
        track: &Track,
        mode: LapMode,
        controls: Option<usize>,
        margin_m: f64,
    ) -> Result<OffsetSpace, OffsetError> {
        // Smoothed on every track: even the paper's generated center lines
        // have kinks that an offset multiplies (UCB, flying lap, auto: 4.31 s
        // unsmoothed, 3.74 s smoothed, at 4x the points).
        let frame = ReferenceFrame::new(track, true);
        if mode == LapMode::Flying {
            return OffsetSpace::on_frame(frame, None, mode, controls, margin_m);
        }
        let (frame, first, ends) = standing_course(track, &frame, &frame);
        OffsetSpace::on_frame_with_ends(frame, first, mode, controls, margin_m, ends)
    }

    /// The offset space on a given frame; `first_node_m`, for a standing
    /// start, extends the course past the lap to that arc length (the
    /// paper's construction).
    pub fn on_frame(
        frame: ReferenceFrame,
        first_node_m: Option<f64>,
        mode: LapMode,
        controls: Option<usize>,
        margin_m: f64,
    ) -> Result<OffsetSpace, OffsetError> {
        OffsetSpace::on_frame_with_ends(frame, first_node_m, mode, controls, margin_m, [0.0, 0.0])
    }

    /// [`OffsetSpace::on_frame`] with a standing course that starts and
    /// ends at the offsets `ends` (m) instead of on the reference (for a
    /// frame whose reference is not the track's center line), each taken
    /// into its control value's bounds.
    pub fn on_frame_with_ends(
        frame: ReferenceFrame,
        first_node_m: Option<f64>,
        mode: LapMode,
        controls: Option<usize>,
        margin_m: f64,
        ends: [f64; 2],
    ) -> Result<OffsetSpace, OffsetError> {
        let length = frame.length();
        let course_m = match (mode, first_node_m) {
            (LapMode::Standing, Some(first)) => length + first,
            _ => length,
        };
        // Control density: one per few track widths on straights, one per
        // CORNER_TURN_RAD of heading in bends (curvature smoothed over a width).
        let grid = (16 * frame.knots().len()).max(20_000);
        let ds = course_m / grid as f64;
        let mean_width = frame.mean_width();
        let kappa: Vec<f64> = (0..=grid)
            .map(|i| frame.at(i as f64 * ds).curvature.abs())
            .collect();
        // Two box filters over a width each: a smooth density, so that the
        // samples' spacing has no kinks that would show as curvature.
        let half = ((mean_width / ds).round() as usize).max(1);
        // On a flying lap the window wraps around the closure (its last
        // grid point is its first), or the density, and the spacing of the
        // samples, would jump there: a discretisation error at the start
        // line that the descent learns to exploit.
        let periodic = mode == LapMode::Flying;
        let boxed = |v: &[f64]| -> Vec<f64> {
            let n = if periodic { v.len() - 1 } else { v.len() };
            let mut prefix = vec![0.0; n + 1];
            for i in 0..n {
                prefix[i + 1] = prefix[i] + v[i];
            }
            let sum = |lo: isize, hi: isize| -> f64 {
                // Sum of v[lo..=hi], indices taken modulo n.
                let (n_i, total) = (n as isize, prefix[n]);
                let at = |k: isize| -> f64 {
                    let laps = k.div_euclid(n_i) as f64;
                    laps * total + prefix[k.rem_euclid(n_i) as usize]
                };
                at(hi + 1) - at(lo)
            };
            let mut out: Vec<f64> = (0..n)
                .map(|i| {
                    let (lo, hi) = if periodic {
                        (i as isize - half as isize, (i + half) as isize)
                    } else {
                        (
                            i.saturating_sub(half) as isize,
                            (i + half).min(n - 1) as isize,
                        )
                    };
                    sum(lo, hi) / (hi - lo + 1) as f64
                })
                .collect();
            if periodic {
                out.push(out[0]);
            }
            out
        };
        let density: Vec<f64> = boxed(&boxed(&kappa))
            .iter()
            .map(|k| 1.0 / (STRAIGHT_SPACING_WIDTHS * mean_width) + k / CORNER_TURN_RAD)
            .collect();
        let mut cumulative = vec![0.0; grid + 1];
        for i in 1..=grid {
            cumulative[i] = cumulative[i - 1] + 0.5 * (density[i - 1] + density[i]) * ds;
        }
        let natural = cumulative[grid].round() as usize;
        let count = match controls {
            Some(c) if !(MIN_CONTROLS..=MAX_CONTROLS).contains(&c) => {
                return Err(OffsetError::Controls(c))
            }
            Some(c) => c,
            None => natural.clamp(MIN_CONTROLS, MAX_CONTROLS),
        };
        let spline = match mode {
            LapMode::Flying => CubicBSpline::periodic(count),
            LapMode::Standing => CubicBSpline::clamped(count),
        };
        let spans = spline.spans() as f64;
        let warp: Vec<f64> = cumulative
            .iter()
            .map(|c| spans * c / cumulative[grid])
            .collect();
        let rate: Vec<f64> = density
            .iter()
            .map(|r| spans * r * ds / cumulative[grid])
            .collect();
        let mut space = OffsetSpace {
            frame,
            mode,
            course_m,
            spline: Spline::Uniform(spline),
            warp,
            rate,
            lower: vec![f64::NEG_INFINITY; count],
            upper: vec![f64::INFINITY; count],
            hull: [Vec::new(), Vec::new()],
            peak: [vec![f64::NEG_INFINITY; count], vec![f64::INFINITY; count]],
            loose: [vec![f64::INFINITY; count], vec![f64::NEG_INFINITY; count]],
            margin_m,
            ends,
        };
        space.bound(grid)?;
        Ok(space)
    }

    /// The space with a knot inserted in the middle of the `count` knot
    /// spans (at least one; at most every span, and as many as
    /// [`MAX_CONTROLS`] leaves) whose samples of `grid` (a grid of this
    /// space) carry the most `weight` (one a sample, e.g. the size of the
    /// lap time's gradient there): more freedom where moving the line pays
    /// (the apexes, the braking zones), none added on the straights, and
    /// every line of this space a line of the new one (knot insertion), so
    /// that a line carried over by [`OffsetSpace::fit`] is the same line.
    /// The new control values are bounded as a constructor bounds them (by
    /// the room over their supports, the standing course's ends pinned);
    /// the spaces' grids of the same points sample the same arc lengths.
    pub fn split_where(
        &self,
        grid: &OffsetGrid,
        weight: &[f64],
        count: usize,
    ) -> Result<OffsetSpace, OffsetError> {
        let knots = self.spline.knots();
        let spans = knots.spans();
        let mut score = vec![0.0; spans];
        for (&s, &w) in grid.s.iter().zip(weight) {
            score[knots.span_of(self.u(s))] += w.max(0.0);
        }
        let mut order: Vec<usize> = (0..spans).collect();
        order.sort_by(|&a, &b| score[b].total_cmp(&score[a]).then(a.cmp(&b)));
        let room = MAX_CONTROLS.saturating_sub(self.dim());
        let count = count.clamp(1, spans).min(room);
        let mut split = vec![false; spans];
        for &k in order.iter().take(count) {
            split[k] = true;
        }
        let spline = knots.split(&split);
        let n = spline.controls();
        let mut space = OffsetSpace {
            spline: Spline::Knots(spline),
            lower: vec![f64::NEG_INFINITY; n],
            upper: vec![f64::INFINITY; n],
            hull: [Vec::new(), Vec::new()],
            peak: [vec![f64::NEG_INFINITY; n], vec![f64::INFINITY; n]],
            loose: [vec![f64::INFINITY; n], vec![f64::NEG_INFINITY; n]],
            ..self.clone()
        };
        space.bound(self.warp.len() - 1)?;
        Ok(space)
    }

    /// The bounds of every control value: the tightest room over the samples
    /// where it has weight.
    fn bound(&mut self, grid: usize) -> Result<(), OffsetError> {
        let ds = self.course_m / grid as f64;
        // The largest weight of every control value over the samples.
        let mut most = vec![0.0f64; self.lower.len()];
        for i in 0..=grid {
            let b = self.spline.basis(self.u(i as f64 * ds));
            for j in 0..4 {
                most[b.index[j]] = most[b.index[j]].max(b.weight[j]);
            }
        }
        let sample = |s: f64, space: &mut OffsetSpace| {
            let (lo, hi) = space.room(s, space.frame.at(s).curvature);
            let b = space.spline.basis(space.u(s));
            for j in 0..4 {
                if b.weight[j] > 0.0 {
                    let m = b.index[j];
                    space.upper[m] = space.upper[m].min(hi);
                    space.lower[m] = space.lower[m].max(lo);
                    if b.weight[j] >= PEAK_SHARE * most[m] {
                        space.peak[1][m] = space.peak[1][m].min(hi);
                        space.peak[0][m] = space.peak[0][m].max(lo);
                    }
                    if b.weight[j] >= LOOSE_SHARE * most[m] {
                        space.loose[1][m] = space.loose[1][m].max(hi);
                        space.loose[0][m] = space.loose[0][m].min(lo);
                    }
                }
            }
        };
        for i in 0..=grid {
            sample(i as f64 * ds, self);
        }
        // The knots of the widths, where their piecewise-linear minimum sits.
        let length = self.frame.length();
        let knots: Vec<f64> = self.frame.knots().to_vec();
        for lap in 0..2 {
            for &k in &knots {
                let s = k + lap as f64 * length;
                if s <= self.course_m {
                    sample(s, self);
                }
            }
        }
        if self.mode == LapMode::Standing {
            // The paper's course starts and ends on the center line (the
            // clamped B-spline's ends are its end control values).
            let last = self.lower.len() - 1;
            for (m, end) in [(0, self.ends[0]), (last, self.ends[1])] {
                if self.lower[m] <= self.upper[m] {
                    let pin = end.clamp(self.lower[m], self.upper[m]);
                    self.lower[m] = pin;
                    self.upper[m] = pin;
                }
            }
        }
        for m in 0..self.lower.len() {
            // The peak's room contains the support's (and the pinned ends).
            self.peak[0][m] = self.peak[0][m].min(self.lower[m]);
            self.peak[1][m] = self.peak[1][m].max(self.upper[m]);
            self.loose[0][m] = self.loose[0][m].min(self.peak[0][m]);
            self.loose[1][m] = self.loose[1][m].max(self.peak[1][m]);
            if self.mode == LapMode::Standing && (m == 0 || m == self.lower.len() - 1) {
                self.peak[0][m] = self.lower[m];
                self.peak[1][m] = self.upper[m];
                self.loose[0][m] = self.lower[m];
                self.loose[1][m] = self.upper[m];
            }
        }
        self.hull = [self.lower.clone(), self.upper.clone()];
        if let Some(m) = (0..self.lower.len()).find(|&m| self.lower[m] > self.upper[m]) {
            let u = match &self.spline {
                Spline::Uniform(b) => m as f64 / self.lower.len() as f64 * b.spans() as f64,
                Spline::Knots(k) => k.greville(m),
            };
            let i = self.warp.partition_point(|&w| w < u).min(grid);
            return Err(OffsetError::TooNarrow {
                s_m: (i as f64 * ds) % length,
                margin_m: self.margin_m,
            });
        }
        Ok(())
    }

    /// The room for the offset at arc length s where the reference's
    /// curvature is `kappa`: (lowest, highest) offset, the edges less the
    /// margin and no closer to the center of curvature than [`MAX_FOLD`]
    /// of its radius.
    fn room(&self, s: f64, kappa: f64) -> (f64, f64) {
        let (wl, wr) = self.frame.widths(s);
        let mut hi = wl - self.margin_m;
        let mut lo = -(wr - self.margin_m);
        if kappa > 0.0 {
            hi = hi.min(MAX_FOLD / kappa);
        } else if kappa < 0.0 {
            lo = lo.max(MAX_FOLD / kappa);
        }
        (lo, hi)
    }

    /// The same space with each control value bounded only by the room
    /// beside its peak: looser than the convex-hull bounds (which take the
    /// narrowest room over the whole support, four spans, so that near an
    /// apex the reference touches, every control value whose support
    /// reaches the apex is held to its room), and so no longer a guarantee
    /// that the line stays inside: [`OffsetSpace::tighten`] restores it
    /// where a line leaves the room.
    pub fn relaxed(&self) -> OffsetSpace {
        let mut space = self.clone();
        space.lower = self.peak[0].clone();
        space.upper = self.peak[1].clone();
        space
    }

    /// The same space with each control value bounded by the widest room
    /// over the middle of its support (`LOOSE_SHARE`, 0.5, of its largest
    /// weight): looser than [`OffsetSpace::relaxed`], so that a control
    /// value can pass the room at its own peak, which a B-spline needs to
    /// touch an edge at an apex (the line there is a weighted mean of four
    /// control values, so at most as far out as the farthest). Such bounds
    /// keep nothing inside: the descent on them penalises the line's
    /// excursion out of the room at dense samples and tightens the bounds
    /// where it still leaves it ([`OffsetSpace::tighten`]).
    pub fn loosened(&self) -> OffsetSpace {
        let mut space = self.clone();
        space.lower = self.loose[0].clone();
        space.upper = self.loose[1].clone();
        space
    }

    /// Tightens the bounds where the line of z leaves the room at the
    /// samples of `grid` (a grid of this space): the control values with
    /// weight at such a sample get bounds that put the line there just
    /// inside (by `TIGHTEN_SLACK_M`) once z is clamped into them, never
    /// tighter than the convex-hull bounds (where those stop a control
    /// value, the line is inside after a few tightenings); with `to_hull` they get the convex-hull bounds themselves
    /// (after which the line can leave the room there no more). Returns the
    /// number of samples where the line was outside.
    pub fn tighten(&mut self, z: &[f64], grid: &OffsetGrid, to_hull: bool) -> usize {
        let mut outside = 0;
        for ((&s, f), b) in grid.s.iter().zip(&grid.frame).zip(&grid.basis) {
            let (lo, hi) = self.room(s, f.curvature);
            let d: f64 = (0..4).map(|j| b.weight[j] * z[b.index[j]]).sum();
            let over = d - hi;
            let under = lo - d;
            if over <= 0.0 && under <= 0.0 {
                continue;
            }
            outside += 1;
            // The step each control value takes: the line's excess over the
            // weight of those that can still move (a pinned end or one at
            // the hull's bound cannot), so that the line is inside there
            // once they have all taken it.
            let movable = |can: &dyn Fn(usize) -> bool| -> f64 {
                (0..4)
                    .filter(|&j| b.weight[j] > 0.0 && can(b.index[j]))
                    .map(|j| b.weight[j])
                    .sum::<f64>()
                    .max(1e-3)
            };
            let down = (over + TIGHTEN_SLACK_M) / movable(&|m| z[m] > self.hull[1][m]);
            let up = (under + TIGHTEN_SLACK_M) / movable(&|m| z[m] < self.hull[0][m]);
            for j in 0..4 {
                let m = b.index[j];
                if b.weight[j] <= 0.0 {
                    continue;
                }
                if over > 0.0 {
                    let cap = if to_hull {
                        self.hull[1][m]
                    } else {
                        z[m] - down
                    };
                    self.upper[m] = self.upper[m].min(cap).max(self.hull[1][m]);
                }
                if under > 0.0 {
                    let cap = if to_hull { self.hull[0][m] } else { z[m] + up };
                    self.lower[m] = self.lower[m].max(cap).min(self.hull[0][m]);
                }
            }
        }
        outside
    }

    /// The room (lowest, highest offset) at every sample of `grid` (a grid
    /// of this space): the edges less the margin and the fold limit.
    pub fn room_at(&self, grid: &OffsetGrid) -> Vec<(f64, f64)> {
        grid.s
            .iter()
            .zip(&grid.frame)
            .map(|(&s, f)| self.room(s, f.curvature))
            .collect()
    }

    /// The samples of `grid` (a grid of this space) as the joint program
    /// takes them: the frame's point and normal, the basis and the room.
    pub fn joint_samples(&self, grid: &OffsetGrid) -> Vec<JointSample> {
        grid.frame
            .iter()
            .zip(&grid.basis)
            .zip(self.room_at(grid))
            .map(|((f, b), room)| JointSample {
                pos: f.pos,
                normal: f.normal,
                index: b.index,
                weight: b.weight,
                room,
            })
            .collect()
    }

    /// Whether the bounds hold each control value at one value (a standing
    /// course's ends).
    pub fn held_controls(&self) -> Vec<bool> {
        (0..self.dim())
            .map(|m| self.upper[m] - self.lower[m] < 1e-12)
            .collect()
    }

    /// z clamped into the bounds.
    pub fn clamp(&self, z: &[f64]) -> Vec<f64> {
        (0..self.dim())
            .map(|m| z[m].clamp(self.lower[m], self.upper[m]))
            .collect()
    }

    /// The B-spline parameter of arc length s on the course.
    fn u(&self, s: f64) -> f64 {
        let grid = self.warp.len() - 1;
        let x = (s / self.course_m * grid as f64).clamp(0.0, grid as f64);
        let i = (x.floor() as usize).min(grid - 1);
        let f = x - i as f64;
        let (q0, q1) = (self.rate[i], self.rate[i + 1]);
        self.warp[i] + f * (q0 + 0.5 * (q1 - q0) * f)
    }

    /// Number of control values (the dimension of z).
    pub fn dim(&self) -> usize {
        self.lower.len()
    }

    /// Lower bounds of the control values (m, negative: to the right).
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper bounds of the control values (m).
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// The lap mode.
    pub fn mode(&self) -> LapMode {
        self.mode
    }

    /// The reference frame.
    pub fn frame(&self) -> &ReferenceFrame {
        &self.frame
    }

    /// The margin the bounds keep to the edges (m).
    pub fn margin_m(&self) -> f64 {
        self.margin_m
    }

    /// Offsets the standing course starts and ends at (m).
    pub fn ends(&self) -> [f64; 2] {
        self.ends
    }

    /// Arc length of the course on the reference (m).
    pub fn course_m(&self) -> f64 {
        self.course_m
    }

    /// The lateral offset d of control values z at arc lengths `s` of the
    /// reference (m): where a line of this space runs at another space's samples.
    pub fn offsets_at(&self, z: &[f64], s: &[f64]) -> Vec<f64> {
        s.iter()
            .map(|&si| {
                let b = self.spline.basis(self.u(si));
                (0..4).map(|j| b.weight[j] * z[b.index[j]]).sum()
            })
            .collect()
    }

    /// The control values whose line is closest to the offsets `d` at the
    /// samples of `grid` (a grid of this space) in the least-squares sense,
    /// clamped to the bounds: a line of another space (e.g. one with fewer
    /// control values on the same frame) carried into this one.
    pub fn fit(&self, grid: &OffsetGrid, d: &[f64]) -> Vec<f64> {
        let n = self.dim();
        let mut normal = nalgebra::DMatrix::<f64>::zeros(n, n);
        let mut rhs = nalgebra::DVector::<f64>::zeros(n);
        for (b, di) in grid.basis.iter().zip(d) {
            for j in 0..4 {
                rhs[b.index[j]] += b.weight[j] * di;
                for k in 0..4 {
                    normal[(b.index[j], b.index[k])] += b.weight[j] * b.weight[k];
                }
            }
        }
        // A ridge far below the samples' weight keeps controls that no
        // sample sees at zero.
        for m in 0..n {
            normal[(m, m)] += 1e-9;
        }
        let z = match normal.cholesky() {
            Some(c) => c.solve(&rhs),
            None => nalgebra::DVector::zeros(n),
        };
        (0..n)
            .map(|m| z[m].clamp(self.lower[m], self.upper[m]))
            .collect()
    }

    /// The lateral offset of a polyline that runs along the course in order
    /// (another method's line, e.g. the paper's construction's: from the
    /// start around the course) at the arc lengths `s` of the course (m).
    /// Each point of `line` is located on the reference
    /// ([`ReferenceFrame::locate`]) nearest the previous point's position
    /// (so that a course that passes its start twice, as the paper's
    /// standing course does, is followed in order); the offsets are
    /// interpolated linearly in arc length between the points.
    pub fn offsets_of_line(&self, line: &[Point], s: &[f64]) -> Vec<f64> {
        let reach = 4.0 * self.frame.mean_width();
        let mut located: Vec<(f64, f64)> = Vec::with_capacity(line.len());
        for &p in line {
            let last = located.last().map_or(0.0, |l| l.0);
            let (sk, d) = self.frame.locate(p, last, reach);
            located.push((sk.clamp(last, self.course_m), d));
        }
        s.iter()
            .map(|&si| {
                let j = located.partition_point(|&(sk, _)| sk <= si);
                match j {
                    0 => located[0].1,
                    j if j >= located.len() => located[located.len() - 1].1,
                    j => {
                        let ((s0, d0), (s1, d1)) = (located[j - 1], located[j]);
                        if s1 > s0 {
                            d0 + (si - s0) / (s1 - s0) * (d1 - d0)
                        } else {
                            d1
                        }
                    }
                }
            })
            .collect()
    }

    /// The reference arc length of every control value's peak (m), for plots.
    pub fn control_positions(&self) -> Vec<f64> {
        let grid = self.warp.len() - 1;
        (0..self.dim())
            .map(|m| {
                let u = self.spline.peak(m);
                let i = self.warp.partition_point(|&w| w < u).min(grid);
                i as f64 * self.course_m / grid as f64
            })
            .collect()
    }

    /// The arc length where the B-spline parameter is u (inverse of the warp).
    fn s_of_u(&self, u: f64) -> f64 {
        let grid = self.warp.len() - 1;
        let i = self.warp.partition_point(|&w| w <= u).clamp(1, grid) - 1;
        // The root in [0, 1] of q0 f + (q1 - q0) f^2 / 2 = u - warp[i].
        let (q0, q1) = (self.rate[i], self.rate[i + 1]);
        let r = (u - self.warp[i]).max(0.0);
        let disc = (q0 * q0 + 2.0 * (q1 - q0) * r).max(0.0);
        let denom = q0 + disc.sqrt();
        let f = if denom > 0.0 {
            (2.0 * r / denom).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (i as f64 + f) * self.course_m / grid as f64
    }

    /// The grid of `points` samples, uniform in the B-spline parameter (so
    /// dense where the control values are: in corners), over the closed lap
    /// (flying) or the open course with both ends (standing). The samples
    /// per control value stay the same everywhere, so a line cannot bend
    /// between samples more than the B-spline allows.
    pub fn grid(&self, points: usize) -> OffsetGrid {
        let spans = self.spline.range();
        let s: Vec<f64> = match self.mode {
            LapMode::Flying => (0..points)
                .map(|i| self.s_of_u(spans * i as f64 / points as f64))
                .collect(),
            LapMode::Standing => (0..points)
                .map(|i| self.s_of_u(spans * i as f64 / (points - 1) as f64))
                .collect(),
        };
        let frame = s.iter().map(|&si| self.frame.at(si)).collect();
        let basis = s.iter().map(|&si| self.spline.basis(self.u(si))).collect();
        OffsetGrid { s, frame, basis }
    }
}

/// The paper's standing course of `track` on `frame` (rebased from `base`,
/// or `base` itself): the frame with its
/// arc length counted from the center line's first point (the start), the
/// arc length of the first node on it (where the course ends, past one
/// lap), and the offsets of the course's start and end, the center line's
/// first point and first node (m). Without nodes: no first node, and the
/// course ends where it starts, after one lap.
pub fn standing_course(
    track: &Track,
    frame: &ReferenceFrame,
    base: &ReferenceFrame,
) -> (ReferenceFrame, Option<f64>, [f64; 2]) {
    let reach = 2.0 * frame.mean_width();
    let (s0, _) = frame.locate(track.center_line[0], 0.0, reach);
    let frame = frame.starting_at(s0, base);
    let (_, start) = frame.locate(track.center_line[0], 0.0, reach);
    match track.nodes.first() {
        Some(&i) => {
            let theta = track.center_polyline().arc_lengths()[i];
            let around = theta * frame.length() / track.length();
            let (s, end) = frame.locate(track.center_line[i], around, reach);
            (frame, Some(s.max(0.0)), [start, end])
        }
        None => (frame, None, [start, start]),
    }
}

impl OffsetGrid {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.s.len()
    }

    /// Whether the grid has no samples.
    pub fn is_empty(&self) -> bool {
        self.s.is_empty()
    }

    /// The lateral offset d at every sample for control values z (m).
    pub fn offsets(&self, z: &[f64]) -> Vec<f64> {
        self.basis
            .iter()
            .map(|b| (0..4).map(|j| b.weight[j] * z[b.index[j]]).sum())
            .collect()
    }

    /// The path points for control values z (m).
    pub fn path(&self, z: &[f64]) -> Vec<Point> {
        self.offsets(z)
            .iter()
            .zip(&self.frame)
            .map(|(d, f)| [f.pos[0] + d * f.normal[0], f.pos[1] + d * f.normal[1]])
            .collect()
    }

    /// Pulls a gradient with respect to the path points back to the control
    /// values: dF/dz_m = sum_i w_im (dF/dP_i . n_i).
    pub fn pull_back(&self, grad_points: &[Point], controls: usize) -> Vec<f64> {
        let mut g = vec![0.0; controls];
        for (gd, b) in self.across(grad_points).zip(&self.basis) {
            for j in 0..4 {
                g[b.index[j]] += b.weight[j] * gd;
            }
        }
        g
    }

    /// A gradient with respect to the sample points (one a sample) taken
    /// across the track: its component along each sample's normal, the
    /// change per metre the sample moves sideways.
    pub fn across<'a>(&'a self, grad_points: &'a [Point]) -> impl Iterator<Item = f64> + 'a {
        grad_points
            .iter()
            .zip(&self.frame)
            .map(|(gp, f)| gp[0] * f.normal[0] + gp[1] * f.normal[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_a_flying_lap_the_sample_spacing_changes_as_smoothly_across_the_start_as_beside_it() {
        for name in ["UCB", "ETHZ", "Spielberg", "BrandsHatch"] {
            let track = Track::builtin(name).unwrap();
            let space = OffsetSpace::new(&track, LapMode::Flying, None, 0.0).unwrap();
            let s = space.grid(4 * space.dim()).s;
            let n = s.len();
            // Spacings of the last three samples, across the start, and
            // of the first two: each step changes the spacing by the same
            // factor as its neighbours (the density is smooth), the step
            // across the start included.
            let steps = [
                s[n - 2] - s[n - 3],
                s[n - 1] - s[n - 2],
                space.course_m() - s[n - 1],
                s[1] - s[0],
                s[2] - s[1],
            ];
            let ratios: Vec<f64> = steps.windows(2).map(|w| w[1] / w[0]).collect();
            for r in ratios.windows(2) {
                assert!(
                    (r[1] - r[0]).abs() < 0.15,
                    "{name}: spacings {steps:?} change by {ratios:?}"
                );
            }
        }
    }

    /// The largest distance (m) between the line of z on `grid` and the
    /// offsets `d`.
    fn largest_misfit(grid: &OffsetGrid, z: &[f64], d: &[f64]) -> f64 {
        grid.offsets(z)
            .iter()
            .zip(d)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_line_with_half_the_control_values_fits_exactly_into_the_finer_space() {
        let track = Track::builtin("UCB").unwrap();
        let fine = OffsetSpace::new(&track, LapMode::Flying, Some(64), 0.0).unwrap();
        let coarse =
            OffsetSpace::on_frame(fine.frame().clone(), None, LapMode::Flying, Some(32), 0.0)
                .unwrap();
        let z: Vec<f64> = (0..32)
            .map(|m| (0.3 * (m as f64 * 0.7).sin()).clamp(coarse.lower[m], coarse.upper[m]))
            .collect();
        let points = 4 * fine.dim();
        let d = coarse.grid(points).offsets(&z);
        let grid = fine.grid(points);
        let zf = fine.fit(&grid, &d);
        // Same samples (uniform in the same normalised parameter), and the
        // periodic cubic B-splines nest when the count doubles: the fit is
        // exact and inside the finer space's (looser) bounds.
        assert_eq!(coarse.grid(points).s, grid.s);
        let err = largest_misfit(&grid, &zf, &d);
        assert!(err < 1e-6, "largest misfit {err} m");
        // Offsets outside the bounds are clamped into them.
        let far = fine.fit(&grid, &vec![100.0; points]);
        assert!(far.iter().zip(fine.upper()).all(|(z, u)| z <= u));
    }

    #[test]
    fn the_standing_course_starts_at_the_center_lines_start_and_ends_at_its_first_node() {
        // ETHZ's frame is re-sampled (2000-odd knots for 666 center
        // points): the first node is found by position, not by index.
        let track = Track::builtin("ETHZ").unwrap();
        let space = OffsetSpace::new(&track, LapMode::Standing, None, 0.0).unwrap();
        let grid = space.grid(400);
        let z: Vec<f64> = (0..space.dim())
            .map(|m| 0.5 * (space.lower()[m] + space.upper()[m]))
            .collect();
        let path = grid.path(&z);
        let node = track.center_line[track.nodes[0]];
        for (p, q) in [(path[0], track.center_line[0]), (path[399], node)] {
            assert!(
                (p[0] - q[0]).hypot(p[1] - q[1]) < 1e-6,
                "{p:?} against {q:?}"
            );
        }
        // Past one lap by the center line's arc length to the node.
        let theta = track.center_polyline().arc_lengths()[track.nodes[0]];
        let extra = space.course_m() - space.frame().length();
        assert!(
            (extra - theta).abs() < 0.02 * theta,
            "{extra} m against {theta} m"
        );
    }

    /// `loose`'s bounds contain `tight`'s, are wider by a centimetre on a
    /// tenth of the control values or more, and pin a standing course's
    /// ends.
    fn assert_looser_in_places(tight: &OffsetSpace, loose: &OffsetSpace) {
        let n = tight.dim();
        assert!((0..n).all(|m| loose.lower()[m] <= tight.lower()[m]));
        assert!((0..n).all(|m| loose.upper()[m] >= tight.upper()[m]));
        let looser = (0..n)
            .filter(|&m| loose.upper()[m] > tight.upper()[m] + 0.01)
            .count();
        assert!(looser > n / 10, "{looser} of {n} looser by a centimetre");
        for m in [0, n - 1] {
            assert_eq!(loose.lower()[m], loose.upper()[m]);
        }
    }

    #[test]
    fn relaxed_bounds_hold_the_hull_and_tightening_brings_a_line_back_inside() {
        let track = Track::builtin("UCB").unwrap();
        let margin = 0.03;
        let space = OffsetSpace::new(&track, LapMode::Standing, None, margin).unwrap();
        let mut relaxed = space.relaxed();
        let n = space.dim();
        // Looser than the convex hull's bounds everywhere, strictly in places
        // (near the apexes, where the narrowest room of a support is far
        // below its peak's); the pinned ends stay pinned.
        assert_looser_in_places(&space, &relaxed);
        // Every control value at its relaxed upper bound: a line that leaves
        // the room somewhere.
        let check = relaxed.grid(160 * n);
        let mut z = relaxed.upper().to_vec();
        let room = |z: &[f64]| -> f64 {
            // The room left at every sample, from the frame's widths alone.
            check
                .offsets(z)
                .iter()
                .zip(&check.s)
                .map(|(d, &s)| {
                    let (wl, wr) = space.frame().widths(s);
                    (wl - margin - d).min(wr - margin + d)
                })
                .fold(f64::INFINITY, f64::min)
        };
        assert!(room(&z) < -1e-3, "{} m", room(&z));
        // Tightened and clamped until inside, or until the bounds stop
        // moving (at the hull's, the line is inside by construction).
        let mut passes = 0;
        while relaxed.tighten(&z, &check, false) > 0 {
            let clamped = relaxed.clamp(&z);
            if clamped == z {
                break;
            }
            z = clamped;
            passes += 1;
            assert!(passes < 50, "still outside after {passes} tightenings");
        }
        // Inside at every sample now, and no bound past the hull's.
        assert!(room(&z) > -1e-9, "{} m", room(&z));
        assert!((0..n).all(|m| relaxed.upper()[m] >= space.upper()[m]));
        assert!((0..n).all(|m| relaxed.lower()[m] <= space.lower()[m]));
        // To the hull: the convex hull's bounds where the line was outside.
        let mut hulled = space.relaxed();
        let top = hulled.upper().to_vec();
        assert!(hulled.tighten(&top, &check, true) > 0);
        let z = hulled.clamp(&top);
        assert!(room(&z) > -1e-9, "{} m", room(&z));
    }

    #[test]
    fn loosened_bounds_hold_the_relaxed_ones_and_let_a_control_value_pass_its_peaks_room() {
        let track = Track::builtin("UCB").unwrap();
        let space = OffsetSpace::new(&track, LapMode::Standing, None, 0.03).unwrap();
        let (relaxed, loose) = (space.relaxed(), space.loosened());
        let n = space.dim();
        // Looser than the relaxed bounds, strictly beside the apexes (where
        // the room changes over a support), the pinned ends still pinned.
        assert_looser_in_places(&relaxed, &loose);
        // The room at every sample is inside the loose bounds' reach: the
        // widest room over the middle of a support bounds the room there.
        let grid = space.grid(40 * n);
        let room = space.room_at(&grid);
        for (b, &(lo, hi)) in grid.basis.iter().zip(&room) {
            let m = (0..4)
                .max_by(|&i, &j| b.weight[i].total_cmp(&b.weight[j]))
                .unwrap();
            let m = b.index[m];
            if m < 2 || m + 2 >= n {
                continue;
            }
            // (The bounds come from a grid of their own, 1 mm apart here.)
            assert!(
                hi <= loose.upper()[m] + 1e-4,
                "{hi} above {}",
                loose.upper()[m]
            );
            assert!(
                lo >= loose.lower()[m] - 1e-4,
                "{lo} below {}",
                loose.lower()[m]
            );
        }
    }

    #[test]
    fn offsets_of_a_line_of_the_space_are_its_own() {
        // A line of the standing course (which passes its start twice),
        // given as points only, located back in the frame.
        let track = Track::builtin("UCB").unwrap();
        let space = OffsetSpace::new(&track, LapMode::Standing, None, 0.0).unwrap();
        let z: Vec<f64> = (0..space.dim())
            .map(|m| {
                let t = (m as f64 * 0.2).sin();
                let (lo, hi) = (space.lower()[m], space.upper()[m]);
                0.5 * (lo + hi) + 0.4 * t * (hi - lo)
            })
            .collect();
        let dense = space.grid(8 * space.dim());
        let line = dense.path(&z);
        let grid = space.grid(3 * space.dim());
        let found = space.offsets_of_line(&line, &grid.s);
        let exact = grid.offsets(&z);
        let worst = found
            .iter()
            .zip(&exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-3 * space.frame().mean_width(),
            "off by {worst} m"
        );
        // And fitted back into the space: the same control values.
        let refit = space.fit(&grid, &found);
        let dz = refit
            .iter()
            .zip(&z)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            dz < 1e-2 * space.frame().mean_width(),
            "controls off by {dz} m"
        );
    }
    #[test]
    fn split_where_adds_control_values_where_the_weight_is_and_keeps_every_line() {
        let track = Track::builtin("UCB").unwrap();
        let margin = 0.03;
        for mode in [LapMode::Flying, LapMode::Standing] {
            let space = OffsetSpace::new(&track, mode, None, margin).unwrap();
            let grid = space.grid(8 * space.dim());
            // Weight only on the first half of the course, growing along it.
            let half = 0.5 * space.course_m();
            let weight: Vec<f64> = grid
                .s
                .iter()
                .map(|&s| if s < half { 1.0 + s } else { 0.0 })
                .collect();
            let split = space.split_where(&grid, &weight, space.dim() / 5).unwrap();
            let added = split.dim() - space.dim();
            assert!(added >= 5, "{added} added to {}", space.dim());
            // The new control values sit where the weight is: beyond the
            // first half (and a span's reach past it) no more than before.
            let reach = 0.1 * space.course_m();
            let beyond = |sp: &OffsetSpace| {
                sp.control_positions()
                    .iter()
                    .filter(|&&s| s > half + reach && s < space.course_m() - reach)
                    .count()
            };
            assert_eq!(beyond(&split), beyond(&space), "{mode:?}");
            // A line of the space is a line of the split one: fitted at
            // the same samples, the same offsets.
            let z: Vec<f64> = (0..space.dim())
                .map(|m| {
                    let (lo, hi) = (space.lower()[m], space.upper()[m]);
                    0.5 * (lo + hi) + 0.2 * (m as f64 * 0.4).sin() * (hi - lo)
                })
                .collect();
            let d = grid.offsets(&z);
            let split_grid = split.grid(8 * space.dim());
            assert_eq!(split_grid.s, grid.s);
            let zs = split.fit(&split_grid, &d);
            let worst = largest_misfit(&split_grid, &zs, &d);
            assert!(worst < 1e-6, "{mode:?}: largest misfit {worst} m");
            // Its bounds keep every line inside (the convex hull): all its
            // control values at the upper bound, then at the lower, checked
            // against the frame's widths at dense samples.
            let check = split.grid(80 * split.dim());
            for z in [split.upper().to_vec(), split.lower().to_vec()] {
                let room = check
                    .offsets(&z)
                    .iter()
                    .zip(&check.s)
                    .map(|(d, &s)| {
                        let (wl, wr) = space.frame().widths(s);
                        (wl - margin - d).min(wr - margin + d)
                    })
                    .fold(f64::INFINITY, f64::min);
                assert!(room > -1e-6, "{mode:?}: {room} m outside");
            }
        }
    }
}
