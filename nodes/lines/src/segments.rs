//! From one feature edge to its visible pieces in image space: near-plane clipping, clipping to
//! the image frame, sampling, the depth test per sample, splitting where visibility changes.
//!
//! 1. The 3D edge is clipped to `zc >= near` (an edge behind the eye is dropped, one crossing
//!    the near plane keeps its part in front), then projected. Its projection is a straight
//!    segment; that segment is clipped to the frame `[0, W] x [0, H]` (Liang–Barsky).
//! 2. The clipped segment is sampled at `n + 1` evenly spaced points, `n = ceil(length /
//!    sample_spacing)`, so samples are at most `sample_spacing` px apart. Each sample's 3D point
//!    and depth come from the 3D edge, perspective-correct (`1/z` is linear in screen space).
//! 3. Runs of visible samples become pieces; where visibility changes between two samples the
//!    split point is refined by [`BISECT`] bisection steps (to 1/16 of the spacing).
//! 4. A piece end is *at a mesh vertex* when it is the edge's end, unclipped; only such ends
//!    chain to other edges (see [`crate::chain`]).

use glam::{DVec2, DVec3};

use crate::visibility::{Owner, Probe};

/// Bisection steps that place a visibility change between two samples.
pub const BISECT: usize = 4;

/// Camera basis and projection in f64.
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// Eye position.
    pub eye: DVec3,
    /// Unit right, up, forward.
    pub right: DVec3,
    /// Unit up.
    pub up: DVec3,
    /// Unit view direction.
    pub forward: DVec3,
    /// Focal length in image pixels.
    pub k: f64,
    /// Image size in pixels.
    pub w: f64,
    /// Image height.
    pub h: f64,
    /// Near plane distance.
    pub near: f64,
}

impl View {
    /// World point to camera space.
    pub fn to_camera(&self, p: DVec3) -> DVec3 {
        let d = p - self.eye;
        DVec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }
    /// World direction to camera space.
    pub fn dir_to_camera(&self, d: DVec3) -> DVec3 {
        DVec3::new(d.dot(self.right), d.dot(self.up), d.dot(self.forward))
    }
    /// Camera-space point (zc > 0) to pixels.
    pub fn to_pixel(&self, c: DVec3) -> DVec2 {
        DVec2::new(self.w / 2.0 + self.k * c.x / c.z, self.h / 2.0 - self.k * c.y / c.z)
    }
    /// Camera-space direction of the ray through pixel `p` (zc = 1).
    pub fn ray(&self, p: DVec2) -> DVec3 {
        DVec3::new((p.x - self.w / 2.0) / self.k, -(p.y - self.h / 2.0) / self.k, 1.0)
    }
}

/// One end of a visible piece.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct End {
    /// Image position.
    pub pos: DVec2,
    /// World point.
    pub point: DVec3,
    /// Camera-space depth.
    pub z: f64,
    /// The end is this mesh vertex of the edge (unclipped, visible up to it).
    pub vertex: Option<u32>,
}

/// A visible piece of one edge, from `ends[0]` (towards vertex `a`) to `ends[1]` (towards `b`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// The piece's ends.
    pub ends: [End; 2],
}

/// The geometry of one edge ready for sampling.
pub struct EdgeGeom {
    /// World ends (vertex a, vertex b).
    pub world: [DVec3; 2],
    /// Welded indices.
    pub vertex: [u32; 2],
    /// Object index.
    pub object: u32,
    /// World position of each owner's third vertex.
    pub thirds: Vec<DVec3>,
    /// World unit normal of each owner, with a point on it (vertex a).
    pub normals: Vec<DVec3>,
}

/// Clips, samples and depth-tests one edge; appends its visible pieces to `out`.
pub fn visible_pieces(view: &View, probe: &Probe<'_>, g: &EdgeGeom, spacing: f64, out: &mut Vec<Piece>) {
    let (ca, cb) = (view.to_camera(g.world[0]), view.to_camera(g.world[1]));
    if !(ca.is_finite() && cb.is_finite()) || (ca.z < view.near && cb.z < view.near) {
        return;
    }
    // 3D parameter range in front of the near plane.
    let (mut t_lo, mut t_hi) = (0.0f64, 1.0f64);
    if ca.z < view.near {
        t_lo = (view.near - ca.z) / (cb.z - ca.z);
    } else if cb.z < view.near {
        t_hi = (view.near - ca.z) / (cb.z - ca.z);
    }
    let at = |t: f64| ca + (cb - ca) * t;
    let (c0, c1) = (at(t_lo), at(t_hi));
    let (p0, p1) = (view.to_pixel(c0), view.to_pixel(c1));
    if !(p0.is_finite() && p1.is_finite()) {
        return;
    }
    let Some((s0, s1)) = clip_to_frame(p0, p1, view.w, view.h) else {
        return;
    };
    let d = p1 - p0;
    let len = d.length() * (s1 - s0);
    if !(len > 1e-9) {
        return;
    }
    let mid = p0 + d * ((s0 + s1) / 2.0);
    let (normal, owners, far) = sides(view, g, d, mid);
    let e = view.eye;
    // Screen parameter s on p0..p1 -> camera point (perspective-correct).
    let (z0, z1) = (c0.z, c1.z);
    let point_at = |s: f64| -> (DVec2, DVec3) {
        let tau = s * z0 / (s * z0 + (1.0 - s) * z1);
        let tau = if tau.is_finite() { tau.clamp(0.0, 1.0) } else { s };
        (p0 + d * s, c0 + (c1 - c0) * tau)
    };
    let vis = |s: f64| -> bool {
        let (p, c) = point_at(s);
        probe.visible(p, c.z, normal, &owners, g.object, far)
    };
    let n = ((len / spacing).ceil() as usize).max(1);
    let sample = |i: usize| s0 + (s1 - s0) * i as f64 / n as f64;
    let world_of = |c: DVec3| e + view.right * c.x + view.up * c.y + view.forward * c.z;
    let end = |s: f64, vertex: Option<u32>| {
        let (p, c) = point_at(s);
        // Exact vertex positions at unclipped mesh vertices.
        let point = match vertex {
            Some(v) if v == g.vertex[0] => g.world[0],
            Some(_) => g.world[1],
            None => world_of(c),
        };
        End { pos: p, point, z: c.z, vertex }
    };
    let refine = |mut vis_s: f64, mut hid_s: f64| {
        for _ in 0..BISECT {
            let m = 0.5 * (vis_s + hid_s);
            if vis(m) {
                vis_s = m;
            } else {
                hid_s = m;
            }
        }
        vis_s
    };
    let mut run_start: Option<f64> = None;
    let mut prev_vis = false;
    let mut prev_s = s0;
    for i in 0..=n {
        let s = sample(i);
        let v = vis(s);
        if v && !prev_vis {
            run_start = Some(if i == 0 { s0 } else { refine(s, prev_s) });
        } else if !v
            && prev_vis
            && let Some(start) = run_start.take()
        {
            let stop = refine(prev_s, s);
            push(out, start, stop, s0, s1, t_lo, t_hi, g, &end);
        }
        prev_vis = v;
        prev_s = s;
    }
    if let Some(start) = run_start {
        push(out, start, s1, s0, s1, t_lo, t_hi, g, &end);
    }
}

/// The image normal of an edge projecting along `d` through image point `mid`, its owners as
/// the depth test needs them, and its far side (when all owners lie on one side).
fn sides(view: &View, g: &EdgeGeom, d: DVec2, mid: DVec2) -> (DVec2, Vec<Owner>, Option<f64>) {
    let normal = DVec2::new(-d.y, d.x).normalize();
    let e = view.eye;
    let ca = view.to_camera(g.world[0]);
    let m = (g.world[0] - e).cross(g.world[1] - e);
    let probe_dir = view.ray(mid + normal);
    let probe_world = view.right * probe_dir.x + view.up * probe_dir.y + view.forward * probe_dir.z;
    let normal_sign = m.dot(probe_world).signum();
    let owners: Vec<Owner> = g
        .thirds
        .iter()
        .zip(&g.normals)
        .map(|(&c, &n)| {
            let s = m.dot(c - e);
            let side = if s == 0.0 || !s.is_finite() { 0.0 } else { s.signum() * normal_sign };
            let nc = view.dir_to_camera(n);
            let facing_normal = if n.dot(e - g.world[0]) < 0.0 { -n } else { n };
            Owner { n: nc, d: nc.dot(ca), side, facing_normal }
        })
        .collect();
    // The side with none of the line's own surface, when all owners are on one side.
    let far = match owners.first().map(|o| o.side) {
        Some(side) if side != 0.0 && owners.iter().all(|o| o.side == side) => Some(-side),
        _ => None,
    };
    (normal, owners, far)
}

/// The depth test of [`visible_pieces`] at one point of edge `g`: image position `pos`, camera
/// depth `z` (for checking an output independently).
pub fn visible_at(view: &View, probe: &Probe<'_>, g: &EdgeGeom, pos: DVec2, z: f64) -> bool {
    let (ca, cb) = (view.to_camera(g.world[0]), view.to_camera(g.world[1]));
    let (mut c0, mut c1) = (ca, cb);
    if ca.z < view.near {
        c0 = ca + (cb - ca) * ((view.near - ca.z) / (cb.z - ca.z));
    } else if cb.z < view.near {
        c1 = ca + (cb - ca) * ((view.near - ca.z) / (cb.z - ca.z));
    }
    let d = view.to_pixel(c1) - view.to_pixel(c0);
    if !(d.length() > 0.0) {
        return false;
    }
    let (normal, owners, far) = sides(view, g, d, pos);
    probe.visible(pos, z, normal, &owners, g.object, far)
}

#[allow(clippy::too_many_arguments)]
fn push(
    out: &mut Vec<Piece>,
    start: f64,
    stop: f64,
    s0: f64,
    s1: f64,
    t_lo: f64,
    t_hi: f64,
    g: &EdgeGeom,
    end: &dyn Fn(f64, Option<u32>) -> End,
) {
    if !(stop > start) {
        // A single visible sample: a point, not a piece (unless it ends at a vertex; still a point).
        return;
    }
    let va = (start == 0.0 && s0 == 0.0 && t_lo == 0.0).then_some(g.vertex[0]);
    let vb = (stop == 1.0 && s1 == 1.0 && t_hi == 1.0).then_some(g.vertex[1]);
    out.push(Piece { ends: [end(start, va), end(stop, vb)] });
}

/// The parameter range of `p0 + s (p1 - p0)`, `s` in 0..1, inside `[0, w] x [0, h]` with some
/// length, or `None`.
pub fn clip_to_frame(p0: DVec2, p1: DVec2, w: f64, h: f64) -> Option<(f64, f64)> {
    regionink_core::frame::clip_to_frame(p0, p1, w, h).filter(|(lo, hi)| hi > lo)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_clipping() {
        let (w, h) = (100.0, 50.0);
        assert_eq!(clip_to_frame(DVec2::new(10.0, 10.0), DVec2::new(20.0, 20.0), w, h), Some((0.0, 1.0)));
        let (a, b) = clip_to_frame(DVec2::new(-50.0, 25.0), DVec2::new(150.0, 25.0), w, h).unwrap();
        assert!((a - 0.25).abs() < 1e-12 && (b - 0.75).abs() < 1e-12);
        assert_eq!(clip_to_frame(DVec2::new(-5.0, -5.0), DVec2::new(-1.0, 60.0), w, h), None);
        // A point is inside or not; the caller drops zero-length segments.
        assert_eq!(clip_to_frame(DVec2::new(0.0, 0.0), DVec2::new(0.0, 0.0), w, h), Some((0.0, 1.0)));
        assert_eq!(clip_to_frame(DVec2::new(-1.0, 0.0), DVec2::new(-1.0, 0.0), w, h), None);
    }

    #[test]
    fn perspective_correct_parameter() {
        // A segment receding in depth: the screen midpoint is not the 3D midpoint.
        let view = View {
            eye: DVec3::ZERO,
            right: DVec3::X,
            up: DVec3::Y,
            forward: DVec3::Z,
            k: 100.0,
            w: 200.0,
            h: 200.0,
            near: 1e-3,
        };
        let (c0, c1) = (DVec3::new(-1.0, 0.0, 1.0), DVec3::new(1.0, 0.0, 3.0));
        let (p0, p1) = (view.to_pixel(c0), view.to_pixel(c1));
        let s = 0.5;
        let tau = s * c0.z / (s * c0.z + (1.0 - s) * c1.z);
        let c = c0 + (c1 - c0) * tau;
        let p = view.to_pixel(c);
        assert!((p - (p0 + (p1 - p0) * s)).length() < 1e-9, "{p:?}");
    }
}
