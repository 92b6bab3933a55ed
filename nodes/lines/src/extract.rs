//! [`extract`]: the whole of `extract_lines`, from a scene, a camera and its buffers to
//! [`Lines`].
//!
//! Per object, objects in parallel and their results kept in scene order: weld
//! ([`crate::weld`]), per-triangle facing from the eye and normals, edge adjacency and
//! classification, surface patches ([`crate::topology`]). Then every feature edge of
//! every object, in parallel chunks whose results are concatenated in order: clip, sample,
//! depth-test, split ([`crate::segments`], [`crate::visibility`]). Then chaining
//! ([`crate::chain`]). Every step is either sequential or a rayon map collected in input order,
//! so the output does not depend on the thread count.

use glam::DVec3;
use rayon::prelude::*;
use regionink_core::{Buffers, Camera, Context, LineKind, Lines, MeshEdge, Scene, StageError};

use crate::params::ExtractLinesParams;
use crate::polylines::{Tagged, chain};
use crate::segments::{EdgeGeom, Piece, View, visible_pieces};
use crate::topology::{Classify, FaceSurface, FeatureEdge, feature_edges, surface_patches, triangles};
use crate::visibility::Probe;
use crate::weld::weld;

/// Feature edges per unit of parallel work (and of progress).
const CHUNK: usize = 2048;

/// Counts of what was found, for messages and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Candidate feature edges (before visibility), per kind in [`LineKind::ALL`] order.
    pub candidates: [usize; LineKind::ALL.len()],
    /// Visible pieces before chaining.
    pub pieces: usize,
}

/// Extracts the visible feature lines of `scene` seen by `camera`, tested against `buffers`.
pub fn extract(
    ctx: &Context,
    scene: &Scene,
    camera: &Camera,
    buffers: &Buffers,
    p: &ExtractLinesParams,
) -> Result<Lines, StageError> {
    extract_with_stats(ctx, scene, camera, buffers, p).map(|(l, _)| l)
}

/// [`extract`], also returning [`Stats`].
pub fn extract_with_stats(
    ctx: &Context,
    scene: &Scene,
    camera: &Camera,
    buffers: &Buffers,
    p: &ExtractLinesParams,
) -> Result<(Lines, Stats), StageError> {
    let issues = crate::params::validate(p);
    if let Some(i) = issues.first() {
        return Err(StageError::param(&i.param, i.message.clone()));
    }
    let view = view_of(scene, camera)?;
    check_buffers(camera, buffers)?;
    let mut lines = Lines { width: camera.width, height: camera.height, ..Default::default() };
    let mut stats = Stats::default();
    let Some((lo, hi)) = scene.bounds() else {
        return Ok((lines, stats));
    };
    let diag = (hi.as_dvec3() - lo.as_dvec3()).length();
    let weld_tol = if diag.is_finite() { p.weld_tolerance * diag } else { 0.0 };
    let rules = Classify {
        contours: p.contours,
        boundaries: p.boundaries,
        creases: p.creases,
        cos_crease: p.crease_angle.to_radians().cos(),
    };

    // 1. Topology per object, objects in parallel (each collected in scene order).
    ctx.progress_length(scene.objects.len() as u64);
    let per_object: Vec<(Vec<FeatureEdge>, Vec<DVec3>, Vec<u32>)> = scene
        .objects
        .par_iter()
        .map(|object| {
            ctx.check_cancelled()?;
            let rep = weld(&object.positions, weld_tol);
            ctx.check_cancelled()?;
            let tris = triangles(&object.positions, &object.triangles, &rep, view.eye);
            ctx.check_cancelled()?;
            let surface = FaceSurface::of(scene, object, p);
            let found = feature_edges(object.positions.len(), &tris, rules, &surface);
            // Patches are the rest pose's: a skinned or morphed surface bends its folds past
            // the crease angle and back as it moves, and its patches must not change with it.
            let patches = if object.rest.len() == object.positions.len() {
                let rest = triangles(&object.rest, &object.triangles, &rep, view.eye);
                surface_patches(object.positions.len(), &rest, rules.cos_crease, &surface)
            } else {
                surface_patches(object.positions.len(), &tris, rules.cos_crease, &surface)
            };
            drop(rep);
            ctx.progress_inc(1);
            Ok::<_, StageError>((found, tris.iter().map(|t| t.normal).collect(), patches))
        })
        .collect::<Result<_, _>>()?;
    let mut edges: Vec<(u32, FeatureEdge)> = Vec::with_capacity(per_object.iter().map(|o| o.0.len()).sum());
    let mut tri_normals: Vec<Vec<DVec3>> = Vec::with_capacity(scene.objects.len());
    lines.patches.reserve(scene.triangle_count());
    for (oi, (found, normals, patches)) in per_object.into_iter().enumerate() {
        edges.extend(found.into_iter().map(|e| (oi as u32, e)));
        tri_normals.push(normals);
        // Scene triangle ids: the objects' triangles counted in order.
        let first = lines.patches.len() as u32;
        lines.patches.extend(patches.into_iter().map(|t| first + t));
    }
    for (_, e) in &edges {
        stats.candidates[kind_index(e.kind)] += 1;
    }
    // Kind-major order within each object, so chaining sees each (object, kind) group together.
    edges.sort_by_key(|(o, e)| (*o, e.kind));

    // 2. Visibility per edge, in parallel chunks kept in order.
    let probe = Probe::new(buffers, view.k, view.w, view.h, p.depth_tolerance);
    let chunks = edges.len().div_ceil(CHUNK);
    ctx.progress_length((scene.objects.len() + chunks) as u64);
    let spacing = p.sample_spacing;
    let per_chunk: Vec<Vec<Tagged>> = edges
        .par_chunks(CHUNK)
        .map(|chunk| {
            ctx.check_cancelled()?;
            let mut out = Vec::new();
            let mut pieces: Vec<Piece> = Vec::new();
            for (oi, e) in chunk {
                let object = &scene.objects[*oi as usize];
                let pos = |i: u32| object.positions.get(i as usize).map_or(DVec3::NAN, |v| v.as_dvec3());
                let normals = &tri_normals[*oi as usize];
                let g = EdgeGeom {
                    world: [pos(e.a), pos(e.b)],
                    vertex: [e.a, e.b],
                    object: *oi,
                    thirds: e.owners.iter().map(|&(_, third)| pos(third)).collect(),
                    normals: e
                        .owners
                        .iter()
                        .map(|&(t, _)| normals.get(t as usize).copied().unwrap_or(DVec3::ZERO))
                        .collect(),
                };
                pieces.clear();
                visible_pieces(&view, &probe, &g, spacing, &mut pieces);
                out.extend(pieces.iter().map(|&piece| Tagged {
                    object: *oi,
                    kind: e.kind,
                    edge: MeshEdge { a: e.a, b: e.b },
                    piece,
                }));
            }
            ctx.progress_inc(1);
            Ok::<_, StageError>(out)
        })
        .collect::<Result<_, _>>()?;
    let tagged: Vec<Tagged> = per_chunk.into_iter().flatten().collect();
    stats.pieces = tagged.len();
    ctx.check_cancelled()?;

    // 3. Chaining.
    let (z0, z1) = (f64::from(buffers.depth_range[0]), f64::from(buffers.depth_range[1]));
    let span = z1 - z0;
    let depth = move |z: f64| if span > 0.0 { ((z - z0) / span) as f32 } else { 0.0 };
    lines.polylines = chain(&tagged, p.min_length, &depth);
    place_on_rest_pose(&mut lines, scene, &view, (lo, hi));
    Ok((lines, stats))
}

/// Gives every vertex its rest-pose point (on its mesh edge, at the same fraction of the edge
/// as its world point, relative to the rest pose's bounding box) and the lines their rest scale
/// ([`Lines::rest_units_per_px`]); `bounds` are the scene's (world) bounds.
fn place_on_rest_pose(lines: &mut Lines, scene: &Scene, view: &View, bounds: (glam::Vec3, glam::Vec3)) {
    let Some((lo, _)) = scene.rest_bounds() else { return };
    lines.rest_units_per_px = rest_units_per_px(bounds, view);
    for polyline in &mut lines.polylines {
        let Some(object) = scene.objects.get(polyline.object as usize) else { continue };
        let animated = object.rest.len() == object.positions.len();
        for v in &mut polyline.vertices {
            let rest =
                match (animated, object.positions.get(v.edge.a as usize), object.positions.get(v.edge.b as usize)) {
                    (true, Some(a), Some(b)) => {
                        let d = *b - *a;
                        let t = if d.length_squared() > 0.0 {
                            ((v.point - *a).dot(d) / d.length_squared()).clamp(0.0, 1.0)
                        } else {
                            0.0
                        };
                        object.rest[v.edge.a as usize].lerp(object.rest[v.edge.b as usize], t)
                    }
                    _ => v.point, // not animated: the rest pose is the world
                };
            v.rest = rest - lo;
        }
    }
}

/// World units per pixel at the depth of the centre of the scene's `bounds`, rounded to a quarter
/// octave (so a camera that orbits, or an object that moves a little, keeps exactly the same
/// scale from frame to frame; a zoom changes it in steps of 19 %); 0 when the centre is behind
/// the eye.
fn rest_units_per_px((lo, hi): (glam::Vec3, glam::Vec3), view: &View) -> f64 {
    let depth = ((lo.as_dvec3() + hi.as_dvec3()) * 0.5 - view.eye).dot(view.forward);
    let per_px = depth / view.k;
    if !(per_px.is_finite() && per_px > 0.0) {
        return 0.0;
    }
    ((per_px.log2() * 4.0).round() / 4.0).exp2()
}

fn kind_index(kind: LineKind) -> usize {
    LineKind::ALL.iter().position(|&k| k == kind).unwrap_or(0)
}

/// The camera in f64 with the near plane of `render_buffers` (1e-5 of the farthest scene depth).
pub fn view_of(scene: &Scene, camera: &Camera) -> Result<View, StageError> {
    let Some((right, up, forward)) = camera.view_basis() else {
        return Err(StageError::new(format!("invalid camera: {camera:?}")));
    };
    if camera.width == 0 || camera.height == 0 {
        return Err(StageError::new(format!("invalid camera image size {} x {}", camera.width, camera.height)));
    }
    let mut view = View {
        eye: camera.eye,
        right,
        up,
        forward,
        k: camera.focal_px(),
        w: f64::from(camera.width),
        h: f64::from(camera.height),
        near: 1e-6,
    };
    if let Some((corners, diagonal)) = scene.bounding_corners() {
        let far = corners.iter().fold(diagonal, |far, &c| far.max(view.to_camera(c).z));
        if far.is_finite() && far > 0.0 {
            view.near = far * 1e-5;
        }
    }
    Ok(view)
}

fn check_buffers(camera: &Camera, b: &Buffers) -> Result<(), StageError> {
    let n = b.width as usize * b.height as usize;
    if b.depth.len() != n || b.object.len() != n {
        return Err(StageError::new(format!(
            "malformed buffers: {} x {} but {} depth and {} object pixels",
            b.width,
            b.height,
            b.depth.len(),
            b.object.len()
        )));
    }
    let s = f64::from(b.scale);
    let expect = |side: u32| (f64::from(side) * s).round();
    if !(s.is_finite() && s > 0.0)
        || expect(camera.width) != f64::from(b.width)
        || expect(camera.height) != f64::from(b.height)
    {
        return Err(StageError::new(format!(
            "the buffers ({} x {} at scale {}) were not rendered for this camera's {} x {} image; connect the \
             render_buffers output of the same camera",
            b.width, b.height, b.scale, camera.width, camera.height
        )));
    }
    if !(b.depth_range[0].is_finite() && b.depth_range[1].is_finite()) {
        return Err(StageError::new(format!("malformed buffers: depth range {:?}", b.depth_range)));
    }
    Ok(())
}

/// Re-checks extracted vertices against the classification and the depth test, independently
/// of chaining (used by the tests; cheap enough for any scene the tests use).
pub struct Checker<'a> {
    scene: &'a Scene,
    view: View,
    probe: Probe<'a>,
    edges: rustc_hash::FxHashMap<(u32, u32, u32), FeatureEdge>,
    normals: Vec<Vec<DVec3>>,
}

impl<'a> Checker<'a> {
    /// Classifies every object's edges as [`extract`] does.
    pub fn new(
        scene: &'a Scene,
        camera: &Camera,
        buffers: &'a Buffers,
        p: &ExtractLinesParams,
    ) -> Result<Self, StageError> {
        let view = view_of(scene, camera)?;
        check_buffers(camera, buffers)?;
        let diag = scene.bounds().map_or(0.0, |(lo, hi)| (hi.as_dvec3() - lo.as_dvec3()).length());
        let rules = Classify {
            contours: p.contours,
            boundaries: p.boundaries,
            creases: p.creases,
            cos_crease: p.crease_angle.to_radians().cos(),
        };
        let mut edges = rustc_hash::FxHashMap::default();
        let mut normals = Vec::new();
        for (oi, object) in scene.objects.iter().enumerate() {
            let rep = weld(&object.positions, p.weld_tolerance * diag);
            let tris = triangles(&object.positions, &object.triangles, &rep, view.eye);
            let surface = FaceSurface::of(scene, object, p);
            for e in feature_edges(object.positions.len(), &tris, rules, &surface) {
                edges.insert((oi as u32, e.a, e.b), e);
            }
            normals.push(tris.iter().map(|t| t.normal).collect());
        }
        let probe = Probe::new(buffers, view.k, view.w, view.h, p.depth_tolerance);
        Ok(Self { scene, view, probe, edges, normals })
    }

    /// The kind of feature edge `edge` of `object`, if it is one.
    pub fn kind(&self, object: u32, edge: MeshEdge) -> Option<LineKind> {
        self.edges.get(&(object, edge.a, edge.b)).map(|e| e.kind)
    }

    /// Whether a point at image position `pos` and world point `point` on `edge` of `object`
    /// passes the depth test on its edge's own side.
    pub fn visible(&self, object: u32, edge: MeshEdge, pos: glam::DVec2, point: DVec3) -> bool {
        let Some(e) = self.edges.get(&(object, edge.a, edge.b)) else {
            return false;
        };
        let o = &self.scene.objects[object as usize];
        let pos_of = |i: u32| o.positions[i as usize].as_dvec3();
        let g = EdgeGeom {
            world: [pos_of(e.a), pos_of(e.b)],
            vertex: [e.a, e.b],
            object,
            thirds: e.owners.iter().map(|&(_, t)| pos_of(t)).collect(),
            normals: e.owners.iter().map(|&(t, _)| self.normals[object as usize][t as usize]).collect(),
        };
        crate::segments::visible_at(&self.view, &self.probe, &g, pos, self.view.to_camera(point).z)
    }
}
