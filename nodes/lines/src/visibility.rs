//! The depth test of one sample of a feature edge against the depth buffer.
//!
//! A feature line lies on a depth discontinuity (a contour always, a boundary often), so the
//! buffer pixel under a sample may show what lies *behind* the line; a neighbourhood must be
//! looked at. But only the side of the line where the line's own surface is: looking on the far
//! side would let a hidden line show through a thin part in front of it (the far side of a thin
//! occluder shows the background). So:
//!
//! 1. Every triangle owning the edge lies on one side of the projected edge (a contour's two
//!    triangles on the same side, a crease's on opposite sides, a boundary's on its one side).
//! 2. Candidate pixels are the buffer pixels whose centres lie within [`RADIUS`] buffer pixels of
//!    the sample and on an owner's side of the line (or within [`ON_LINE`] of it). A half disc of
//!    radius 1.5 always holds a pixel centre.
//! 3. At a candidate pixel the owner's surface, if nothing hides it, is at the depth `E` where
//!    the pixel's ray meets the owner's plane (exact, perspective-correct). The sample passes at
//!    that pixel when the buffer shows background, or a depth at least
//!    `min(E - slack, z_sample) - tol`: nothing there is nearer than both the line and its own
//!    surface. `slack` is [`SLACK_PX`] buffer pixels of the plane's depth gradient: the
//!    rasterizer snaps vertices to 1/256 px and a grazing sliver's rasterized plane tilts with
//!    that, so near silhouettes (where owners are nearly edge-on) the allowance grows with the
//!    slope, and on faces seen square-on it vanishes.
//!    Background passes unless the line has surface on both sides (a crease; a contour or a
//!    boundary has its far side checked in step 5).
//!    A pixel showing *another object* is not the line's surface: there the sample passes only
//!    when the buffer is at or behind the line (`>= z_sample - tol`).
//! 4. The sample passes on its own side when any candidate passes.
//!    For a crease (owners on both sides, so no far side, step 5) a candidate nearer than the
//!    sample must also show the owner's face in the normal buffer (within [`NORMAL_AGREE_DEG`]):
//!    a nearly edge-on owner's plane would otherwise vouch for any occluder in front of it.
//! 5. For a contour or a boundary (owners on one side only) the other side must show, at some
//!    candidate pixel, background or something at or behind the line (`>= z_sample - tol`):
//!    beyond a visible silhouette the eye sees past the line. This is what refutes a hidden
//!    contour whose owner is nearly edge-on: its plane rises so steeply towards the eye that
//!    step 3 alone would accept any occluder, but an occluder covers the far side too.
//!
//! `tol` (camera-space distance) is `depth_tolerance` times the visible depth range of the
//! buffers, plus a precision floor of [`PRECISION`] times the farthest visible distance (the f32
//! `1/z` interpolation of the rasterizer and the f32 normalized depth carry about 1e-6 relative
//! error). Because `E` is exact, the tolerance only absorbs precision, so it can be small: a
//! part must be thinner than `tol` for a line behind it to show through.

use glam::{DVec2, DVec3};
use regionink_core::Buffers;

/// Neighbourhood radius, in buffer pixels.
pub const RADIUS: f64 = 1.5;
/// Pixels this close to the line (buffer pixels) on the wrong side still count as on it.
pub const ON_LINE: f64 = 0.25;
/// Plane-slope allowance, in buffer pixels of the owner plane's depth gradient.
pub const SLACK_PX: f64 = 0.5;
/// A crease sample seen nearer than itself passes only where the normal buffer is within this
/// many degrees of the owner's normal (the pixel shows the owner's face, not an occluder).
pub const NORMAL_AGREE_DEG: f64 = 30.0;
/// Precision floor of the depth tolerance, relative to the farthest visible distance.
pub const PRECISION: f64 = 1e-5;

/// An owning triangle as the depth test needs it.
#[derive(Clone, Copy, Debug)]
pub struct Owner {
    /// Camera-space plane: `n . x = d`.
    pub n: DVec3,
    /// Plane offset.
    pub d: f64,
    /// Side of the projected edge the triangle lies on, relative to the edge's image normal:
    /// 1, -1, or 0 for both (triangle seen edge-on).
    pub side: f64,
    /// World-space unit normal turned to face the eye (as the normal buffer stores it).
    pub facing_normal: DVec3,
}

/// The depth buffer seen from image space.
pub struct Probe<'a> {
    buffers: &'a Buffers,
    scale: f64,
    /// Focal length and principal point in buffer pixels.
    k: f64,
    cx: f64,
    cy: f64,
    z0: f64,
    span: f64,
    /// Camera-space depth tolerance.
    pub tol: f64,
}

impl<'a> Probe<'a> {
    /// A probe of `buffers` rendered through a camera of focal length `focal_px` (image pixels),
    /// with `depth_tolerance` relative to the visible depth range.
    pub fn new(buffers: &'a Buffers, focal_px: f64, image_w: f64, image_h: f64, depth_tolerance: f64) -> Self {
        let scale = f64::from(buffers.scale);
        let z0 = f64::from(buffers.depth_range[0]);
        let z1 = f64::from(buffers.depth_range[1]);
        let span = (z1 - z0).max(0.0);
        let tol = depth_tolerance * span + PRECISION * z1.abs();
        Self {
            buffers,
            scale,
            k: focal_px * scale,
            cx: image_w * scale / 2.0,
            cy: image_h * scale / 2.0,
            z0,
            span,
            tol,
        }
    }

    /// Camera-space depth the buffer shows at pixel `i` (`None` for background).
    fn depth_at(&self, i: usize) -> Option<f64> {
        if self.buffers.object.get(i).is_none_or(|&o| o == 0) {
            return None;
        }
        let d = f64::from(*self.buffers.depth.get(i)?);
        d.is_finite().then_some(self.z0 + d * self.span)
    }

    /// Whether the sample at image position `pos`, camera depth `z`, on an edge of object
    /// `object` (index) whose image normal is `normal` (unit), owned by `owners`, passes the depth
    /// test. `far` is the side (relative to `normal`) with none of the line's own surface (the
    /// outside of a contour or a boundary), or `None` when owners lie on both sides (a crease).
    pub fn visible(&self, pos: DVec2, z: f64, normal: DVec2, owners: &[Owner], object: u32, far: Option<f64>) -> bool {
        let (w, h) = (self.buffers.width as i64, self.buffers.height as i64);
        let p = pos * self.scale;
        let x_lo = ((p.x - RADIUS - 0.5).floor() as i64).max(0);
        let x_hi = ((p.x + RADIUS - 0.5).ceil() as i64).min(w - 1);
        let y_lo = ((p.y - RADIUS - 0.5).floor() as i64).max(0);
        let y_hi = ((p.y + RADIUS - 0.5).ceil() as i64).min(h - 1);
        let two_sided = owners.iter().any(|o| o.side > 0.0) && owners.iter().any(|o| o.side < 0.0);
        let mut own_ok = false;
        // No far side to look at (a crease), or none inside the buffer: nothing to refute.
        let mut far_ok = true;
        let mut far_seen = false;
        for y in y_lo..=y_hi {
            for x in x_lo..=x_hi {
                let c = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let off = c - p;
                if off.length_squared() > RADIUS * RADIUS {
                    continue;
                }
                let across = off.dot(normal);
                let i = (y * w + x) as usize;
                let shown = self.object_at(i);
                let buf = self.depth_at(i);
                if let Some(f) = far
                    && f * across >= -ON_LINE
                {
                    if !far_seen {
                        far_seen = true;
                        far_ok = false;
                    }
                    // Beyond a silhouette only what lies at or behind the line may show.
                    if buf.is_none_or(|b| b >= z - self.tol) {
                        far_ok = true;
                    }
                }
                if !own_ok {
                    for o in owners {
                        if o.side * across < -ON_LINE {
                            continue;
                        }
                        let pass = match buf {
                            // Background on the line's own side: its surface is thinner than a
                            // pixel there. That vouches for a silhouette (whose far side is checked
                            // too), never for a crease, which has surface on both sides: else the
                            // hidden creases leaving a silhouette corner would show as stubs.
                            None => !two_sided,
                            // Another object cannot be the line's own surface: it hides the line
                            // when it is nearer than the line.
                            Some(b) if shown != Some(object) => b >= z - self.tol,
                            Some(b) if b >= z - self.tol => true,
                            // Nearer than the line: the owner's own surface, rising towards the
                            // eye, or something of the same object in front of it. Without a far
                            // side to refute it (a crease), the normal buffer must show the
                            // owner's face (see the module docs).
                            Some(b) => {
                                b >= self.expected(c, z, o) - self.tol
                                    && (far.is_some() || self.normal_agrees(i, o.facing_normal))
                            }
                        };
                        if pass {
                            own_ok = true;
                            break;
                        }
                    }
                }
                if own_ok && far_ok && far_seen {
                    return true;
                }
            }
        }
        own_ok && far_ok
    }

    /// Whether the normal buffer at pixel `i` is within [`NORMAL_AGREE_DEG`] of `n`.
    fn normal_agrees(&self, i: usize, n: DVec3) -> bool {
        let Some(m) = self.buffers.normal.get(i) else {
            return true;
        };
        let m = DVec3::new(f64::from(m[0]), f64::from(m[1]), f64::from(m[2]));
        m.dot(n) >= NORMAL_AGREE_DEG.to_radians().cos() * m.length()
    }

    /// Object index shown at pixel `i` (`None` for background).
    fn object_at(&self, i: usize) -> Option<u32> {
        self.buffers.object.get(i).and_then(|&o| o.checked_sub(1))
    }

    /// `min(E - slack, z)` at buffer pixel centre `c` for owner `o` (see the module docs).
    fn expected(&self, c: DVec2, z: f64, o: &Owner) -> f64 {
        let dir = DVec3::new((c.x - self.cx) / self.k, -(c.y - self.cy) / self.k, 1.0);
        let nd = o.n.dot(dir);
        let e = o.d / nd;
        if !(e.is_finite() && e > 0.0) {
            return z;
        }
        let grad = e * e * (o.n.x * o.n.x + o.n.y * o.n.y).sqrt() / (o.d.abs() * self.k);
        let e_lo = if grad.is_finite() { e - SLACK_PX * grad } else { f64::NEG_INFINITY };
        e_lo.min(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 8 x 8 image at scale 2 (16 x 16 buffer) whose left half is a plane at z = 2 and right
    /// half background; focal 8 px.
    fn buffers(front: Option<(f32, std::ops::Range<usize>)>) -> Buffers {
        let (w, h) = (16usize, 16usize);
        let mut depth = vec![f32::INFINITY; w * h];
        let mut object = vec![0u32; w * h];
        for y in 0..h {
            for x in 0..8 {
                depth[y * w + x] = 1.0; // z = 2 with range [1, 2]
                object[y * w + x] = 1;
            }
            if let Some((d, r)) = &front {
                for x in r.clone() {
                    depth[y * w + x] = *d;
                    object[y * w + x] = 2;
                }
            }
        }
        Buffers {
            width: 16,
            height: 16,
            scale: 2.0,
            depth,
            depth_range: [1.0, 2.0],
            normal: vec![[0.0; 3]; w * h],
            object,
            ..Default::default()
        }
    }

    #[test]
    fn a_silhouette_line_is_visible_from_its_own_side_only() {
        // The line x = 4 (image px) at depth 2, owned by the plane z = 2 lying on its left (-x).
        let b = buffers(None);
        let probe = Probe::new(&b, 8.0, 8.0, 8.0, 1e-3);
        let owner = Owner { n: DVec3::Z, d: 2.0, side: -1.0, facing_normal: DVec3::Z };
        let n = DVec2::X;
        assert!(probe.visible(DVec2::new(4.0, 4.0), 2.0, n, &[owner], 0, Some(1.0)));
        // A thin occluder (one buffer column at z ~ 1.1) over the owner's side hides the line even
        // though background is right beside it.
        let b = buffers(Some((0.1, 6..8)));
        let probe = Probe::new(&b, 8.0, 8.0, 8.0, 1e-3);
        assert!(!probe.visible(DVec2::new(4.0, 4.0), 2.0, n, &[owner], 0, Some(1.0)));
        // Owned from the right (the background side), the far side is the plane at the line's
        // depth: visible. With the occluder abutting the line on that far side: hidden.
        let right = Owner { side: 1.0, ..owner };
        let clear = buffers(None);
        let probe = Probe::new(&clear, 8.0, 8.0, 8.0, 1e-3);
        assert!(probe.visible(DVec2::new(4.0, 4.0), 2.0, n, &[right], 0, Some(-1.0)));
        let probe = Probe::new(&b, 8.0, 8.0, 8.0, 1e-3);
        assert!(!probe.visible(DVec2::new(4.0, 4.0), 2.0, n, &[right], 0, Some(-1.0)));
        // A line of another object (index 5) is judged strictly: the plane at z = 2 in front of
        // a line at z = 3 hides it, whatever the owner's plane says.
        let probe = Probe::new(&clear, 8.0, 8.0, 8.0, 1e-3);
        let far_owner = Owner { n: DVec3::Z, d: 3.0, side: -1.0, facing_normal: DVec3::Z };
        assert!(!probe.visible(DVec2::new(4.0, 4.0), 3.0, n, &[far_owner], 5, Some(1.0)));
    }
}
