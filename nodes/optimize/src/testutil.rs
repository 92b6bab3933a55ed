//! Small random drawings for the tests (shared with other crates' tests in
//! `regionink_planar::synthetic`).

pub use regionink_planar::synthetic::{fake_buffers, random_map};

use glam::DVec2;

use crate::coverage::StrokePath;

/// An open two-point stroke from `a` to `b`.
pub fn line(a: (f64, f64), b: (f64, f64)) -> StrokePath {
    StrokePath { points: vec![DVec2::new(a.0, a.1), DVec2::new(b.0, b.1)], closed: false }
}
