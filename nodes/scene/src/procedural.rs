//! The `procedural` stage: a deterministic built-in scene, a small mechanical part made to
//! exercise the whole method (contours, creases, several objects, holes, small parts).
//!
//! The part: a chamfered base plate with ten through holes, a central boss (surface of
//! revolution with a fillet at its foot, a top chamfer and a blind bore), four triangular
//! gussets, and hex-head bolts with washers sitting in some of the holes. `seed` picks which
//! holes get a bolt and how each hex head is turned; `detail` refines every curved surface and
//! the plate's grid.
//!
//! Every object is a set of closed, edge-manifold, welded meshes (no two vertices share a
//! position) with outward counter-clockwise winding: each triangle is oriented against an
//! explicit outward direction when it is built, and the unit tests check the directed edges
//! and the signed volume of every object. The same parameters give bit-identical output.

use std::collections::HashMap;
use std::f64::consts::{PI, TAU};
use std::sync::Arc;

use glam::{DVec3, Vec3};
use regionink_core::rng::SplitMix64;
use regionink_core::stage::outputs;
use regionink_core::{
    Context, Inputs, MeshObject, Outputs, ParamIssue, Params, PortSpec, Scene, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

/// Parameters of `procedural`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct ProceduralParams {
    /// seed of the random choices: which holes get bolts, how hex heads turn
    pub seed: u64,
    /// tessellation level 1..=8; triangles grow with its square
    pub detail: u32,
    /// number of bolts, 0..=10
    pub bolts: u32,
}

impl Default for ProceduralParams {
    fn default() -> Self {
        Self { seed: 1, detail: 2, bolts: 6 }
    }
}

/// The `procedural` stage.
pub struct Procedural;

impl Stage for Procedural {
    type Params = ProceduralParams;

    fn name(&self) -> &'static str {
        "procedural"
    }

    fn version(&self) -> u32 {
        2
    }

    fn doc(&self) -> &'static str {
        "A deterministic built-in scene: a chamfered plate with through holes, a filleted boss with a \
         bore, gussets, and hex-head bolts with washers; several closed, welded meshes, Y up."
    }

    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        if !(1..=8).contains(&p.detail) {
            issues.push(ParamIssue::new("detail", format!("must be 1..=8, got {}", p.detail)));
        }
        if p.bolts > HOLES.len() as u32 {
            issues
                .push(ParamIssue::new("bolts", format!("must be 0..={} (one per hole), got {}", HOLES.len(), p.bolts)));
        }
        issues
    }

    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("scene", ValueKind::Scene, "the built-in mechanical part")]
    }

    fn run(&self, ctx: &Context, _inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let issues = self.validate(p);
        if let Some(i) = issues.first() {
            return Err(StageError::param(&i.param, i.message.clone()));
        }
        ctx.check_cancelled()?;
        Ok(outputs([("scene", Value::Scene(Arc::new(build(p))))]))
    }
}

/// Builds one object, orienting every triangle against an outward hint.
#[derive(Default)]
struct Builder {
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
}

impl Builder {
    fn vert(&mut self, p: DVec3) -> u32 {
        self.positions.push(p);
        (self.positions.len() - 1) as u32
    }

    fn tri(&mut self, a: u32, b: u32, c: u32, outward: DVec3) {
        let p = |i: u32| self.positions[i as usize];
        let n = (p(b) - p(a)).cross(p(c) - p(a));
        self.triangles.push(if n.dot(outward) >= 0.0 { [a, b, c] } else { [a, c, b] });
    }

    /// A quad `a b c d` in cyclic order, split along `a c`.
    fn quad(&mut self, a: u32, b: u32, c: u32, d: u32, outward: DVec3) {
        self.tri(a, b, c, outward);
        self.tri(a, c, d, outward);
    }

    /// A surface of revolution about the vertical axis through `centre`. `profile` is
    /// `(radius, height)` counter-clockwise in the (r, y) half-plane; an open profile must start
    /// and end on the axis (r = 0, a single pole vertex each); a closed one is a loop off the axis.
    fn lathe(&mut self, centre: DVec3, profile: &[(f64, f64)], closed: bool, segments: usize, phase: f64) {
        let angle = |j: usize| phase + TAU * (j % segments) as f64 / segments as f64;
        let rings: Vec<Vec<u32>> = profile
            .iter()
            .map(|&(r, y)| {
                if r == 0.0 {
                    vec![self.vert(centre + DVec3::new(0.0, y, 0.0))]
                } else {
                    (0..segments)
                        .map(|j| {
                            let a = angle(j);
                            self.vert(centre + DVec3::new(r * a.cos(), y, r * a.sin()))
                        })
                        .collect()
                }
            })
            .collect();
        let n = profile.len();
        let edges = if closed { n } else { n - 1 };
        for i in 0..edges {
            let i2 = (i + 1) % n;
            let (r0, y0) = profile[i];
            let (r1, y1) = profile[i2];
            let (nr, ny) = (y1 - y0, -(r1 - r0)); // outward normal of a CCW profile edge
            for j in 0..segments {
                let am = angle(j) + PI / segments as f64;
                let out = DVec3::new(nr * am.cos(), ny, nr * am.sin());
                let at = |ring: &Vec<u32>, k: usize| ring[if ring.len() == 1 { 0 } else { k % segments }];
                let (a, b) = (at(&rings[i], j), at(&rings[i], j + 1));
                let (c, d) = (at(&rings[i2], j + 1), at(&rings[i2], j));
                if rings[i].len() == 1 {
                    self.tri(a, c, d, out);
                } else if rings[i2].len() == 1 {
                    self.tri(a, b, c, out);
                } else {
                    self.quad(a, b, c, d, out);
                }
            }
        }
    }

    /// A convex polygon (in the `u`, `v` plane through `origin`) extruded by `thickness` along `w`.
    fn prism(&mut self, poly: &[(f64, f64)], origin: DVec3, u: DVec3, v: DVec3, w: DVec3, thickness: f64) {
        let at = |(a, b): (f64, f64), s: f64| origin + u * a + v * b + w * s;
        let lo: Vec<u32> = poly.iter().map(|&q| self.vert(at(q, -thickness / 2.0))).collect();
        let hi: Vec<u32> = poly.iter().map(|&q| self.vert(at(q, thickness / 2.0))).collect();
        let n = poly.len();
        let centroid = poly.iter().fold(DVec3::ZERO, |acc, &q| acc + at(q, 0.0)) / n as f64;
        for k in 1..n - 1 {
            self.tri(lo[0], lo[k], lo[k + 1], -w);
            self.tri(hi[0], hi[k], hi[k + 1], w);
        }
        for k in 0..n {
            let k2 = (k + 1) % n;
            let mid = (at(poly[k], 0.0) + at(poly[k2], 0.0)) / 2.0;
            self.quad(lo[k], lo[k2], hi[k2], hi[k], mid - centroid);
        }
    }

    fn finish(self, name: &str) -> MeshObject {
        MeshObject {
            name: name.to_string(),
            positions: self.positions.iter().map(|p| Vec3::new(p.x as f32, p.y as f32, p.z as f32)).collect(),
            triangles: self.triangles,
            rest: Vec::new(),
            ..Default::default()
        }
    }
}

/// Plate cells across x and z, cell size, thickness and top chamfer.
const NX: usize = 8;
const NZ: usize = 5;
const CELL: f64 = 1.0;
const THICK: f64 = 0.5;
const CHAMFER: f64 = 0.08;
/// How far the top chamfer drops down the side: steeper than 45 degrees (about 61 degrees from
/// the top face), so the top outline is a crease at the default crease angle of 45.57 degrees
/// and the chamfer-to-side edge (about 29 degrees) is not: a 45-degree chamfer would sit on
/// the threshold and draw neither.
const CHAMFER_DROP: f64 = CHAMFER * 1.8;
/// Through-hole cells (ix, iz) and the hole radius.
const HOLES: [(usize, usize); 10] = [(0, 0), (7, 0), (0, 4), (7, 4), (0, 2), (7, 2), (2, 0), (5, 0), (2, 4), (5, 4)];
const HOLE_R: f64 = 0.22;

fn hole_centre(ix: usize, iz: usize) -> (f64, f64) {
    (-(NX as f64) * CELL / 2.0 + (ix as f64 + 0.5) * CELL, -(NZ as f64) * CELL / 2.0 + (iz as f64 + 0.5) * CELL)
}

/// The plate: a lattice of `m` sub-cells per cell on top and bottom, rings from each hole cell's
/// border to its circle, vertical hole walls, and a chamfered side band.
fn plate(m: usize) -> MeshObject {
    let mut b = Builder::default();
    let (nx, nz) = (NX * m, NZ * m);
    let (lx, lz) = (NX as f64 * CELL, NZ as f64 * CELL);
    // Lattice coordinates; on top the border cells shrink by the chamfer.
    let coord = |i: usize, n: usize, len: f64, top: bool| -> f64 {
        let plain = -len / 2.0 + CELL * i as f64 / m as f64;
        if !top {
            plain
        } else if i < m {
            -len / 2.0 + CHAMFER + (CELL - CHAMFER) * i as f64 / m as f64
        } else if i > n - m {
            len / 2.0 - CHAMFER - (CELL - CHAMFER) * (n - i) as f64 / m as f64
        } else {
            plain
        }
    };
    let mut lattice: HashMap<(u8, usize, usize), u32> = HashMap::new();
    let mut node = |b: &mut Builder, layer: u8, i: usize, j: usize| -> u32 {
        *lattice.entry((layer, i, j)).or_insert_with(|| {
            let p = match layer {
                0 => DVec3::new(coord(i, nx, lx, true), THICK, coord(j, nz, lz, true)),
                1 => DVec3::new(coord(i, nx, lx, false), 0.0, coord(j, nz, lz, false)),
                _ => DVec3::new(coord(i, nx, lx, false), THICK - CHAMFER_DROP, coord(j, nz, lz, false)),
            };
            b.vert(p)
        })
    };
    let circle_n = 4 * m;
    for cx in 0..NX {
        for cz in 0..NZ {
            let (i0, j0) = (cx * m, cz * m);
            if let Some(_h) = HOLES.iter().position(|&h| h == (cx, cz)) {
                let (hx, hz) = hole_centre(cx, cz);
                // Cell border loop, counter-clockwise in (x, z) from the (-, -) corner.
                let mut border = Vec::with_capacity(circle_n);
                border.extend((0..m).map(|k| (i0 + k, j0)));
                border.extend((0..m).map(|k| (i0 + m, j0 + k)));
                border.extend((0..m).map(|k| (i0 + m - k, j0 + m)));
                border.extend((0..m).map(|k| (i0, j0 + m - k)));
                let circle: Vec<(u32, u32)> = (0..circle_n)
                    .map(|k| {
                        let a = -0.75 * PI + TAU * k as f64 / circle_n as f64;
                        let (x, z) = (hx + HOLE_R * a.cos(), hz + HOLE_R * a.sin());
                        (b.vert(DVec3::new(x, THICK, z)), b.vert(DVec3::new(x, 0.0, z)))
                    })
                    .collect();
                for k in 0..circle_n {
                    let k2 = (k + 1) % circle_n;
                    let (bi, bj) = border[k];
                    let (bi2, bj2) = border[k2];
                    let t0 = node(&mut b, 0, bi, bj);
                    let t1 = node(&mut b, 0, bi2, bj2);
                    b.quad(t0, t1, circle[k2].0, circle[k].0, DVec3::Y);
                    let u0 = node(&mut b, 1, bi, bj);
                    let u1 = node(&mut b, 1, bi2, bj2);
                    b.quad(u0, u1, circle[k2].1, circle[k].1, -DVec3::Y);
                    let a = -0.75 * PI + TAU * (k as f64 + 0.5) / circle_n as f64;
                    let inward = -DVec3::new(a.cos(), 0.0, a.sin());
                    b.quad(circle[k].0, circle[k2].0, circle[k2].1, circle[k].1, inward);
                }
            } else {
                for i in i0..i0 + m {
                    for j in j0..j0 + m {
                        let q = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
                        let t = q.map(|(a, c)| node(&mut b, 0, a, c));
                        b.quad(t[0], t[1], t[2], t[3], DVec3::Y);
                        let u = q.map(|(a, c)| node(&mut b, 1, a, c));
                        b.quad(u[0], u[1], u[2], u[3], -DVec3::Y);
                    }
                }
            }
        }
    }
    // Side band: top border loop -> chamfer loop -> bottom border loop.
    let mut lp = Vec::new();
    lp.extend((0..nx).map(|i| (i, 0)));
    lp.extend((0..nz).map(|j| (nx, j)));
    lp.extend((0..nx).map(|i| (nx - i, nz)));
    lp.extend((0..nz).map(|j| (0, nz - j)));
    for k in 0..lp.len() {
        let (i, j) = lp[k];
        let (i2, j2) = lp[(k + 1) % lp.len()];
        let mid = DVec3::new(
            (coord(i, nx, lx, false) + coord(i2, nx, lx, false)) / 2.0,
            0.0,
            (coord(j, nz, lz, false) + coord(j2, nz, lz, false)) / 2.0,
        );
        let (t0, t1) = (node(&mut b, 0, i, j), node(&mut b, 0, i2, j2));
        let (c0, c1) = (node(&mut b, 2, i, j), node(&mut b, 2, i2, j2));
        let (u0, u1) = (node(&mut b, 1, i, j), node(&mut b, 1, i2, j2));
        b.quad(t0, t1, c1, c0, mid);
        b.quad(c0, c1, u1, u0, mid);
    }
    b.finish("plate")
}

/// Boss radius and height above the plate, fillet radius.
const BOSS_R: f64 = 1.1;
const BOSS_H: f64 = 1.6;
const FILLET: f64 = 0.15;

fn boss(d: usize) -> MeshObject {
    let mut b = Builder::default();
    let (t, top) = (THICK, THICK + BOSS_H);
    let mut profile = vec![(0.0, t), (BOSS_R + FILLET, t)];
    let arc = 3 * d;
    for k in 1..arc {
        let a = -PI / 2.0 - PI / 2.0 * k as f64 / arc as f64;
        profile.push((BOSS_R + FILLET + FILLET * a.cos(), t + FILLET + FILLET * a.sin()));
    }
    profile.extend([
        (BOSS_R, t + FILLET),
        (BOSS_R, top - 0.1),
        (BOSS_R - 0.1, top),
        (0.55, top),
        (0.55, top - 0.7),
        (0.0, top - 0.7),
    ]);
    b.lathe(DVec3::ZERO, &profile, false, 48 * d, 0.0);
    b.finish("boss")
}

fn gussets() -> Vec<MeshObject> {
    let tri = [(BOSS_R, THICK), (BOSS_R + 1.1, THICK), (BOSS_R, THICK + 0.9 * BOSS_H)];
    [("gusset_px", DVec3::X), ("gusset_nz", -DVec3::Z), ("gusset_nx", -DVec3::X), ("gusset_pz", DVec3::Z)]
        .into_iter()
        .map(|(name, dir)| {
            let mut b = Builder::default();
            let w = DVec3::Y.cross(dir);
            b.prism(&tri, DVec3::ZERO, dir, DVec3::Y, w, 0.16);
            b.finish(name)
        })
        .collect()
}

fn bolt(name: &str, hx: f64, hz: f64, turn: f64, d: usize) -> MeshObject {
    let mut b = Builder::default();
    let c = DVec3::new(hx, 0.0, hz);
    let seg = 24 * d;
    let (w0, w1) = (THICK, THICK + 0.05);
    // Washer: a closed profile loop (an annulus with a small outer chamfer).
    b.lathe(c, &[(0.17, w0), (0.42, w0), (0.42, w1 - 0.015), (0.405, w1), (0.17, w1)], true, seg, 0.0);
    // Hex head: a 6-segment lathe is a hexagonal prism, chamfered on top.
    let (h0, h1) = (w1, w1 + 0.2);
    b.lathe(c, &[(0.0, h0), (0.3, h0), (0.3, h1 - 0.05), (0.24, h1), (0.0, h1)], false, 6, turn);
    // Shank from below the plate up into (hidden inside) the head, with a chamfered tip.
    b.lathe(c, &[(0.0, -0.3), (0.12, -0.3), (0.16, -0.26), (0.16, h0 + 0.1), (0.0, h0 + 0.1)], false, seg, 0.0);
    b.finish(name)
}

/// Builds the scene for `p` (parameters assumed valid; out-of-range values are clamped).
pub fn build(p: &ProceduralParams) -> Scene {
    let d = p.detail.clamp(1, 8) as usize;
    let mut rng = SplitMix64(p.seed ^ 0x005E_ED0F_1A7E);
    let mut objects = vec![plate(4 * d), boss(d)];
    objects.extend(gussets());
    // Fisher–Yates over the holes, then the first `bolts` get one.
    let mut order: Vec<usize> = (0..HOLES.len()).collect();
    for i in (1..order.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        order.swap(i, j);
    }
    let n = (p.bolts as usize).min(HOLES.len());
    let mut chosen: Vec<usize> = order[..n].to_vec();
    chosen.sort_unstable();
    for (k, &h) in chosen.iter().enumerate() {
        let (hx, hz) = hole_centre(HOLES[h].0, HOLES[h].1);
        let turn = rng.next_f64() * PI / 3.0;
        objects.push(bolt(&format!("bolt_{k}"), hx, hz, turn, d));
    }
    Scene { objects, cameras: Vec::new(), ..Default::default() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh_util::check_mesh;

    #[test]
    fn every_object_is_closed_oriented_welded_and_outward() {
        for detail in [1, 2, 3] {
            let scene = build(&ProceduralParams { detail, ..Default::default() });
            for o in &scene.objects {
                let c = check_mesh(o);
                assert!(c.closed_oriented, "{} (detail {detail}) is not closed and consistently oriented", o.name);
                assert!(c.volume > 0.0, "{} has inward winding (volume {})", o.name, c.volume);
                assert!(!c.duplicate_positions, "{} has duplicate vertices", o.name);
            }
        }
    }

    #[test]
    fn size_and_determinism() {
        let p = ProceduralParams::default();
        let a = build(&p);
        let n = a.triangle_count();
        assert!((10_000..=60_000).contains(&n), "{n} triangles");
        assert_eq!(a.objects.len(), 2 + 4 + 6);
        assert_eq!(a, build(&p));
        let other = build(&ProceduralParams { seed: 2, ..p.clone() });
        assert_ne!(a, other, "the seed changes bolt placement");
        assert_eq!(build(&ProceduralParams { bolts: 0, ..p }).objects.len(), 6);
    }

    #[test]
    fn validation() {
        let s = Procedural;
        assert!(s.validate(&ProceduralParams::default()).is_empty());
        let bad = ProceduralParams { detail: 0, bolts: 11, ..Default::default() };
        let names: Vec<String> = s.validate(&bad).into_iter().map(|i| i.param).collect();
        assert_eq!(names, ["detail", "bolts"]);
    }
}
