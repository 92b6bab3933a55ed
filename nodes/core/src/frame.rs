//! The image frame `[0, w] x [0, h]`: the one segment clipper (Liang–Barsky) that extraction and
//! the planar map share.

use glam::DVec2;

/// The parameter range `(lo, hi)`, `0 <= lo <= hi <= 1`, of `p0 + s (p1 - p0)` inside the frame
/// `[0, w] x [0, h]`; `None` when the segment misses it (or a coordinate is NaN). A range with
/// `lo == hi` is a segment touching the frame at one point.
pub fn clip_to_frame(p0: DVec2, p1: DVec2, w: f64, h: f64) -> Option<(f64, f64)> {
    let d = p1 - p0;
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for (p, q) in [(-d.x, p0.x), (d.x, w - p0.x), (-d.y, p0.y), (d.y, h - p0.y)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                lo = lo.max(r);
            } else {
                hi = hi.min(r);
            }
        }
    }
    (lo <= hi).then_some((lo, hi))
}
