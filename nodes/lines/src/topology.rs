//! Edge adjacency of one welded object and the classification of its edges into feature lines
//! (SPEC 2): occluding contours, boundaries and creases.
//!
//! Rules, on the welded mesh (see [`crate::weld`]):
//! - A triangle whose welded indices repeat is dropped (the weld collapsed it); one with a
//!   non-finite vertex is dropped. A triangle whose area is zero to working precision
//!   (collinear vertices) is *degenerate*: it counts towards the number of triangles at its
//!   edges (so a sliver closing a seam does not open a false boundary) but has no normal and
//!   never decides a facing or a crease.
//! - Several triangles on the same three welded vertices (a double-sided sheet made of two
//!   copies, or a repeated face) are one triangle at their edges: the first one is kept.
//! - **Boundary**: an edge with exactly one triangle, non-degenerate.
//! - **Contour**: an edge with exactly two non-degenerate triangles, one front-facing and one
//!   back-facing as seen from the *eye position* (`n . (eye - a)`, the sign of the solid angle,
//!   not the view direction). Facing is compared in the orientation the two triangles agree on:
//!   if one is wound against the other along the edge, its facing is flipped first, so an
//!   inconsistently wound mesh does not sprout false contours. A triangle seen exactly edge-on
//!   (eye in its plane) is neither front nor back and makes no contour.
//! - **Crease**: two non-degenerate triangles that are not a contour pair (the eye sees the
//!   same side of both) whose normals, made consistent the same way, are more than
//!   `crease_angle` apart. SPEC 2 says "both front-facing"; this reads it as "facing the eye with
//!   the same side", so a crease on the back of an open sheet that the eye sees (a leaf from
//!   below) is drawn, as Freestyle draws it. On a closed mesh a pair of back-facing triangles is
//!   always hidden by the front of the mesh, and the depth test removes it.
//! - **Non-manifold** (three or more distinct non-degenerate triangles): a junction of sheets,
//!   always a sharp feature: drawn as a crease (when creases are on), its visibility tested on
//!   the side of every triangle.
//! - One non-degenerate triangle plus degenerate ones: inside a collapsed sliver; not drawn.
//! - **Material boundary** (when asked for): two non-degenerate triangles that are neither a
//!   contour nor a crease, of different materials. **Colour boundary** (when asked for): the
//!   same, of one material, whose base colours (sampled over each face, [`FaceSurface`]) differ
//!   by more than the threshold in some sRGB channel. An edge has one kind: contour, boundary,
//!   crease, material, colour, in that order.

use glam::{DVec3, Vec2, Vec3};
use rayon::prelude::*;
use regionink_core::material::linear_to_srgb;
use regionink_core::union_find::UnionFind;
use regionink_core::{LineKind, MeshObject, Scene};

use crate::params::ExtractLinesParams;

/// What material and colour boundaries compare, per triangle of one object: its material, and
/// its base colour in sRGB (0..1) sampled over the face; each `None` when that kind is off.
#[derive(Default)]
pub struct FaceSurface {
    /// Per triangle, its material index (`u32::MAX`: the default material).
    pub material: Option<Vec<u32>>,
    /// Per triangle, its base colour in sRGB, and the threshold on one channel's difference.
    pub colour: Option<(Vec<[f32; 3]>, f32)>,
}

impl FaceSurface {
    /// The face data of `object` that `p` asks for.
    pub fn of(scene: &Scene, object: &MeshObject, p: &ExtractLinesParams) -> Self {
        let n = object.triangles.len();
        let material =
            p.material_boundaries.then(|| (0..n).map(|t| object.material_of(t).unwrap_or(u32::MAX)).collect());
        let colour = p.colour_boundaries.then(|| {
            let colours =
                object.triangles.par_iter().enumerate().map(|(t, tri)| face_colour(scene, object, t, tri)).collect();
            (colours, p.colour_threshold as f32)
        });
        Self { material, colour }
    }
}

/// The mean base colour (sRGB, 0..1) of a face: its texture read at the centroid and halfway
/// from it to each corner, so one stray texel does not decide it.
fn face_colour(scene: &Scene, object: &MeshObject, t: usize, tri: &[u32; 3]) -> [f32; 3] {
    let uv: [Vec2; 3] = tri.map(|i| object.uv(i));
    let centre = (uv[0] + uv[1] + uv[2]) / 3.0;
    let points = [centre, (centre + uv[0]) / 2.0, (centre + uv[1]) / 2.0, (centre + uv[2]) / 2.0];
    let mut sum = [0.0f32; 3];
    for q in points {
        let c = scene.base_colour(object, t, q, false);
        (0..3).for_each(|k| sum[k] += c[k] / 4.0);
    }
    sum.map(|c| f32::from(linear_to_srgb(c)) / 255.0)
}

/// Which kinds to find, and the crease threshold.
#[derive(Clone, Copy, Debug)]
pub struct Classify {
    /// Find occluding contours.
    pub contours: bool,
    /// Find boundaries.
    pub boundaries: bool,
    /// Find creases (and non-manifold edges).
    pub creases: bool,
    /// Cosine of the crease angle: a crease has `cos(angle between normals) < cos_crease`.
    pub cos_crease: f64,
}

/// A triangle of the welded object.
#[derive(Clone, Copy, Debug)]
pub struct Tri {
    /// Welded vertex indices (representatives), in the stored winding.
    pub v: [u32; 3],
    /// Unit normal of the stored winding (zero when degenerate).
    pub normal: DVec3,
    /// `sign(n . (eye - a))`: 1 front-facing, -1 back-facing, 0 edge-on or degenerate.
    pub facing: i8,
    /// The triangle takes part in adjacency (three distinct finite welded vertices).
    pub valid: bool,
    /// Zero area: counts at its edges, never decides a kind.
    pub degenerate: bool,
}

/// An edge of the welded object that is a feature line, with the triangles that own it.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureEdge {
    /// Smaller welded vertex index.
    pub a: u32,
    /// Larger welded vertex index.
    pub b: u32,
    /// What kind of line.
    pub kind: LineKind,
    /// The edge's non-degenerate triangles, as (triangle index, third welded vertex).
    pub owners: Vec<(u32, u32)>,
}

/// Per-triangle data: welded indices, normal, facing from `eye`.
pub fn triangles(positions: &[Vec3], triangles: &[[u32; 3]], rep: &[u32], eye: DVec3) -> Vec<Tri> {
    triangles
        .par_iter()
        .map(|t| {
            let invalid = Tri { v: [0; 3], normal: DVec3::ZERO, facing: 0, valid: false, degenerate: true };
            let Some(v) = t.iter().map(|&i| rep.get(i as usize).copied()).collect::<Option<Vec<u32>>>() else {
                return invalid;
            };
            let v = [v[0], v[1], v[2]];
            if v[0] == v[1] || v[1] == v[2] || v[0] == v[2] {
                return invalid;
            }
            let p = |i: u32| positions[i as usize].as_dvec3();
            let (a, b, c) = (p(v[0]), p(v[1]), p(v[2]));
            if !(a.is_finite() && b.is_finite() && c.is_finite()) {
                return invalid;
            }
            let n = (b - a).cross(c - a);
            let scale = (b - a).length_squared().max((c - a).length_squared()).max((c - b).length_squared());
            // Zero area to working precision: f32 positions carry ~6e-8 relative error, so a cross
            // product below 1e-10 of the squared longest side is noise.
            let degenerate = !(n.length() > 1e-10 * scale) || !n.is_finite();
            if degenerate {
                return Tri { v, normal: DVec3::ZERO, facing: 0, valid: true, degenerate: true };
            }
            let normal = n.normalize();
            let f = normal.dot(eye - a);
            let facing = if f > 0.0 {
                1
            } else if f < 0.0 {
                -1
            } else {
                0
            };
            Tri { v, normal, facing, valid: true, degenerate: false }
        })
        .collect()
}

/// One half-edge in the bucket of its smaller vertex.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Half {
    b: u32,
    tri: u32,
    /// The triangle runs the edge from `a` to `b` (else from `b` to `a`).
    forward: bool,
    third: u32,
}

/// The feature edges of one object, in order of `(a, b)`.
pub fn feature_edges(vertex_count: usize, tris: &[Tri], rules: Classify, surface: &FaceSurface) -> Vec<FeatureEdge> {
    per_edge(vertex_count, tris, |a, group, out| {
        if let Some(e) = classify(a, group, tris, rules, surface) {
            out.push(e);
        }
    })
}

/// Per triangle of one object, the surface patch it belongs to, named by its smallest triangle
/// index: triangles joined across every edge that two non-degenerate triangles share smoothly
/// (normals, made consistent, at most the crease angle apart) with one material and one colour
/// (as [`FaceSurface`] sees them), and copies of one face joined to it. Boundaries, creases,
/// non-manifold edges and material or colour boundaries split patches; contours do not (they
/// depend on the eye, a patch does not: it is the same at every frame). A degenerate or
/// dropped triangle is a patch of its own.
pub fn surface_patches(vertex_count: usize, tris: &[Tri], cos_crease: f64, surface: &FaceSurface) -> Vec<u32> {
    let joins = per_edge(vertex_count, tris, |_, group, out| {
        let mut distinct: Vec<Half> = Vec::with_capacity(group.len());
        for h in group.iter() {
            match distinct.iter().find(|d| d.third == h.third) {
                Some(d) => out.push((d.tri, h.tri)),
                None => distinct.push(*h),
            }
        }
        let solid: Vec<&Half> = distinct.iter().filter(|h| !tris[h.tri as usize].degenerate).collect();
        let [h1, h2] = solid[..] else { return };
        let (i1, i2) = (h1.tri as usize, h2.tri as usize);
        let flip = if h1.forward != h2.forward { 1.0 } else { -1.0 };
        let smooth = tris[i1].normal.dot(tris[i2].normal) * flip >= cos_crease;
        let one_material = surface.material.as_ref().is_none_or(|m| m.get(i1) == m.get(i2));
        let one_colour =
            surface.colour.as_ref().is_none_or(|(colours, threshold)| match (colours.get(i1), colours.get(i2)) {
                (Some(c1), Some(c2)) => (0..3).all(|k| (c1[k] - c2[k]).abs() <= *threshold),
                _ => true,
            });
        if smooth && one_material && one_colour {
            out.push((h1.tri, h2.tri));
        }
    });
    let mut sets = UnionFind::new(tris.len());
    for (a, b) in joins {
        sets.union(a, b);
    }
    (0..tris.len() as u32).map(|t| sets.find(t)).collect()
}

/// Calls `visit(a, group, out)` for every edge `(a, b)` of the valid triangles, `group` its
/// half-edges sorted (by `b`, then triangle), edges in order of `(a, b)`; vertices in parallel
/// chunks whose outputs are concatenated in order.
fn per_edge<T: Send>(
    vertex_count: usize,
    tris: &[Tri],
    visit: impl Fn(u32, &mut [Half], &mut Vec<T>) + Sync,
) -> Vec<T> {
    // Counting sort of the half-edges by their smaller vertex.
    let mut offsets = vec![0u32; vertex_count + 1];
    for t in tris.iter().filter(|t| t.valid) {
        for k in 0..3 {
            let (u, v) = (t.v[k], t.v[(k + 1) % 3]);
            offsets[u.min(v) as usize + 1] += 1;
        }
    }
    for i in 0..vertex_count {
        offsets[i + 1] += offsets[i];
    }
    let total = offsets[vertex_count] as usize;
    let mut halves = vec![Half { b: 0, tri: 0, forward: false, third: 0 }; total];
    let mut fill = offsets.clone();
    for (ti, t) in tris.iter().enumerate().filter(|(_, t)| t.valid) {
        for k in 0..3 {
            let (u, v, w) = (t.v[k], t.v[(k + 1) % 3], t.v[(k + 2) % 3]);
            let a = u.min(v) as usize;
            halves[fill[a] as usize] = Half { b: u.max(v), tri: ti as u32, forward: u < v, third: w };
            fill[a] += 1;
        }
    }
    drop(fill);
    const CHUNK: usize = 4096;
    let chunks: Vec<Vec<T>> = (0..vertex_count.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut out = Vec::new();
            let mut bucket: Vec<Half> = Vec::new();
            for a in c * CHUNK..((c + 1) * CHUNK).min(vertex_count) {
                let (lo, hi) = (offsets[a] as usize, offsets[a + 1] as usize);
                if lo == hi {
                    continue;
                }
                bucket.clear();
                bucket.extend_from_slice(&halves[lo..hi]);
                bucket.sort_unstable();
                let mut i = 0;
                while i < bucket.len() {
                    let mut j = i + 1;
                    while j < bucket.len() && bucket[j].b == bucket[i].b {
                        j += 1;
                    }
                    visit(a as u32, &mut bucket[i..j], &mut out);
                    i = j;
                }
            }
            out
        })
        .collect();
    chunks.into_iter().flatten().collect()
}

/// Classifies the edge `(a, group[0].b)` whose half-edges are `group` (sorted by triangle).
fn classify(a: u32, group: &mut [Half], tris: &[Tri], rules: Classify, surface: &FaceSurface) -> Option<FeatureEdge> {
    let b = group[0].b;
    // One triangle per third vertex (duplicates and double-sided copies), lowest index first.
    let mut distinct: Vec<Half> = Vec::with_capacity(group.len());
    for h in group.iter() {
        if !distinct.iter().any(|d| d.third == h.third) {
            distinct.push(*h);
        }
    }
    let solid: Vec<Half> = distinct.iter().copied().filter(|h| !tris[h.tri as usize].degenerate).collect();
    let owners = || solid.iter().map(|h| (h.tri, h.third)).collect::<Vec<_>>();
    let edge = |kind| Some(FeatureEdge { a, b, kind, owners: owners() });
    match (distinct.len(), solid.len()) {
        (1, 1) => rules.boundaries.then(|| edge(LineKind::Boundary)).flatten(),
        (_, 2) => {
            let (h1, h2) = (solid[0], solid[1]);
            let (t1, t2) = (&tris[h1.tri as usize], &tris[h2.tri as usize]);
            // Consistent orientation: the triangles run the edge in opposite directions.
            let flip = if h1.forward != h2.forward { 1 } else { -1 };
            let f2 = t2.facing * flip;
            if t1.facing != 0 && f2 != 0 && t1.facing != f2 {
                return rules.contours.then(|| edge(LineKind::Contour)).flatten();
            }
            let cos = t1.normal.dot(t2.normal) * f64::from(flip);
            if rules.creases && cos < rules.cos_crease {
                return edge(LineKind::Crease);
            }
            let (i1, i2) = (h1.tri as usize, h2.tri as usize);
            if let Some(m) = &surface.material
                && m.get(i1) != m.get(i2)
            {
                return edge(LineKind::MaterialBoundary);
            }
            if let Some((colours, threshold)) = &surface.colour
                && let (Some(c1), Some(c2)) = (colours.get(i1), colours.get(i2))
                && (0..3).any(|k| (c1[k] - c2[k]).abs() > *threshold)
            {
                return edge(LineKind::ColourBoundary);
            }
            None
        }
        (_, n) if n >= 3 => rules.creases.then(|| edge(LineKind::Crease)).flatten(),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rules() -> Classify {
        Classify { contours: true, boundaries: true, creases: true, cos_crease: 45.57f64.to_radians().cos() }
    }

    fn run(p: &[Vec3], t: &[[u32; 3]], eye: DVec3) -> Vec<(u32, u32, LineKind)> {
        run_with(p, t, eye, &FaceSurface::default())
    }

    fn run_with(p: &[Vec3], t: &[[u32; 3]], eye: DVec3, surface: &FaceSurface) -> Vec<(u32, u32, LineKind)> {
        let rep = crate::weld::weld(p, 1e-6);
        let tris = triangles(p, t, &rep, eye);
        feature_edges(p.len(), &tris, rules(), surface).into_iter().map(|e| (e.a, e.b, e.kind)).collect()
    }

    #[test]
    fn material_and_colour_boundaries_split_a_flat_quad_only_when_asked() {
        let p =
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)];
        let t = [[0, 1, 2], [0, 2, 3]];
        let eye = DVec3::new(0.3, 0.2, 5.0);
        let diagonal = |e: &[(u32, u32, LineKind)]| e.iter().find(|x| (x.0, x.1) == (0, 2)).map(|x| x.2);
        assert_eq!(diagonal(&run(&p, &t, eye)), None);
        let two_materials = FaceSurface { material: Some(vec![0, 1]), colour: None };
        assert_eq!(diagonal(&run_with(&p, &t, eye, &two_materials)), Some(LineKind::MaterialBoundary));
        let one_material = FaceSurface { material: Some(vec![3, 3]), colour: None };
        assert_eq!(diagonal(&run_with(&p, &t, eye, &one_material)), None);
        // One material, two colours: a colour boundary above the threshold only.
        let colours = |d: f32| FaceSurface {
            material: Some(vec![0, 0]),
            colour: Some((vec![[0.5; 3], [0.5, 0.5 + d, 0.5]], 0.2)),
        };
        assert_eq!(diagonal(&run_with(&p, &t, eye, &colours(0.3))), Some(LineKind::ColourBoundary));
        assert_eq!(diagonal(&run_with(&p, &t, eye, &colours(0.1))), None);
        // A crease wins over a material boundary.
        let folded = [p[0], p[1], p[2], Vec3::new(0.0, 1.0, 1.0)];
        assert_eq!(diagonal(&run_with(&folded, &t, eye, &two_materials)), Some(LineKind::Crease));
    }

    fn patches_with(p: &[Vec3], t: &[[u32; 3]], eye: DVec3, surface: &FaceSurface) -> Vec<u32> {
        let rep = crate::weld::weld(p, 1e-6);
        surface_patches(p.len(), &triangles(p, t, &rep, eye), rules().cos_crease, surface)
    }

    #[test]
    fn surface_patches_end_at_creases_boundaries_and_materials_not_at_contours() {
        // A unit cube, two triangles a face: six patches, each named by its first triangle.
        let p: Vec<Vec3> = (0..8).map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, (i >> 2) as f32)).collect();
        let faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]];
        let t: Vec<[u32; 3]> = faces.iter().flat_map(|f| [[f[0], f[1], f[2]], [f[0], f[2], f[3]]]).collect();
        let eye = DVec3::new(2.0, 3.0, 4.0);
        let cube = patches_with(&p, &t, eye, &FaceSurface::default());
        assert_eq!(cube, vec![0, 0, 2, 2, 4, 4, 6, 6, 8, 8, 10, 10]);
        // From anywhere else: the same patches (they do not depend on the eye), though the
        // contours moved.
        assert_eq!(patches_with(&p, &t, DVec3::new(-3.0, 0.5, 0.2), &FaceSurface::default()), cube);
        // A gentle fold (10 degrees) is one patch, a crease (90) two; a second material splits it.
        let fold = |deg: f32| {
            let a = deg.to_radians();
            [Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, -a.cos(), a.sin())]
        };
        let hinge = [[0, 1, 2], [1, 0, 3]];
        assert_eq!(patches_with(&fold(10.0), &hinge, eye, &FaceSurface::default()), vec![0, 0]);
        assert_eq!(patches_with(&fold(90.0), &hinge, eye, &FaceSurface::default()), vec![0, 1]);
        let two = FaceSurface { material: Some(vec![0, 1]), colour: None };
        assert_eq!(patches_with(&fold(10.0), &hinge, eye, &two), vec![0, 1]);
        // A copy of a face (a double-sided sheet) joins it; a degenerate triangle stands alone.
        let sheet = [[0, 1, 2], [0, 2, 1], [1, 0, 3]];
        assert_eq!(patches_with(&fold(10.0), &sheet, eye, &FaceSurface::default()), vec![0, 0, 0]);
        let flat = [Vec3::ZERO, Vec3::X, Vec3::new(0.0, 1.0, 0.0), Vec3::new(2.0, 0.0, 0.0)];
        assert_eq!(patches_with(&flat, &[[0, 1, 2], [0, 3, 1]], eye, &FaceSurface::default()), vec![0, 1]);
    }

    #[test]
    fn quad_has_four_boundaries_and_no_diagonal() {
        let p =
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)];
        let e = run(&p, &[[0, 1, 2], [0, 2, 3]], DVec3::new(0.3, 0.2, 5.0));
        assert_eq!(e.len(), 4);
        assert!(e.iter().all(|x| x.2 == LineKind::Boundary));
        // Flipping one triangle's winding changes nothing (orientation made consistent).
        let e2 = run(&p, &[[0, 1, 2], [0, 3, 2]], DVec3::new(0.3, 0.2, 5.0));
        assert_eq!(e, e2);
    }

    #[test]
    fn fold_seen_from_outside_is_a_contour_or_a_crease() {
        // Two triangles hinged on the x axis, a roof shape.
        let p =
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.5, 1.0, 1.0), Vec3::new(0.5, -1.0, 1.0)];
        let t = [[0, 1, 2], [1, 0, 3]];
        // From above the ridge: both faces visible, 90 degrees apart: a crease.
        let top = run(&p, &t, DVec3::new(0.5, 0.0, 10.0));
        assert!(top.contains(&(0, 1, LineKind::Crease)), "{top:?}");
        // From the side, level with one face's far side: one front, one back: a contour.
        let side = run(&p, &t, DVec3::new(0.5, 10.0, 2.0));
        assert!(side.contains(&(0, 1, LineKind::Contour)), "{side:?}");
    }

    #[test]
    fn non_manifold_and_degenerate_edges() {
        // Three fins on one edge.
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.5, 1.0, 0.0),
            Vec3::new(0.5, -1.0, 0.0),
            Vec3::new(0.5, 0.0, 1.0),
            Vec3::new(2.0, 0.0, 0.0),
        ];
        let e = run(&p, &[[0, 1, 2], [1, 0, 3], [0, 1, 4], [0, 1, 5]], DVec3::new(0.5, 0.3, 5.0));
        let hub = e.iter().find(|x| (x.0, x.1) == (0, 1)).expect("the shared edge is drawn");
        assert_eq!(hub.2, LineKind::Crease);
        // The degenerate (collinear) triangle [0, 1, 5] keeps edge (1, 5) from being a boundary
        // pair with anything, and itself decides nothing.
        assert!(!e.iter().any(|x| (x.0, x.1) == (1, 5) && x.2 != LineKind::Boundary));
    }
}
