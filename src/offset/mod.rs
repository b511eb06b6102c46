//! Offset lines, the candidate space for any track: a smooth reference curve
//! through the center line and a lateral offset d(s), a cubic B-spline of
//! control values, so that p(s) = c(s) + d(s) n(s). Zero offsets are the
//! reference line; bounds on the control values keep the whole line inside
//! the track edges less a margin.

mod bspline;
mod frame;
mod region;
mod space;

pub use bspline::{Basis, CubicBSpline, KnotSpline};
pub use frame::{FramePoint, ReferenceFrame};
pub use region::TrackRegion;
pub use space::{standing_course, OffsetError, OffsetGrid, OffsetSpace, MAX_CONTROLS};
