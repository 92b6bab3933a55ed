//! `load_svg`: a line drawing from another tool (Blender Freestyle's SVG export, Inkscape, a
//! plotter file) as [`Lines`], so that it is simplified and stylized like extracted lines.
//!
//! **Geometry.** The SVG is parsed by `usvg`, which turns every shape (`path`, `polyline`,
//! `polygon`, `line`, `rect`, `circle`, `ellipse`) into paths with their absolute transforms,
//! the root `viewBox` mapping included. Each subpath of each visible path becomes one
//! [`Polyline`] in document order, closed when the subpath closes (`Z`), its curves flattened
//! to within `tolerance` pixels after the transform. Consecutive repeated points are dropped;
//! a subpath with fewer than two distinct points is skipped. Paint does not matter: a filled
//! shape's outline is a line like a stroke. `<text>` is ignored (no fonts are loaded), as are
//! `<image>`s (never resolved, so no file is read but the SVG, through `Context::read_file`),
//! clip paths, masks and patterns. `width` and `height` of the lines are the SVG's size in
//! pixels (its `width` and `height`, or its `viewBox`), rounded.
//!
//! **Depth.** Lines from a file know no 3D. With the optional `buffers` input (a depth pass of
//! the same view, from `load_exr` or `render_buffers`; its size must be the drawing's times its
//! scale), each vertex takes the nearest object depth within 1.5 px (the occluding side of a
//! silhouette, the surface under a crease) and that pixel's object; a vertex with no object
//! pixel that near gets depth 1 (farthest) and object 0, and a warning counts them. When the
//! buffers carry a camera, each vertex's world `point` (and `rest`, the same) is its pixel
//! unprojected at that depth. Without buffers: depth 0, object 0, point zero. `planar_map`
//! reads only positions from lines (its depth comes from its own buffers input), so either
//! works there; what needs surface points (surface-anchored stylization) needs the camera.
//! Every polyline is of `kind` (default `Contour`); its object is its vertices' most common.
//! Mesh edges are unknown (`0, 0`).
//!
//! Bad files are errors naming the file: not UTF-8, not XML (with the line and column), no
//! valid size, more than a million elements (usvg's limit) or [`MAX_VERTICES`] vertices after
//! flattening, a size beyond [`MAX_SIDE`] pixels a side.

use std::sync::Arc;

use glam::{DVec2, Vec3};
use regionink_core::stage::{outputs, typed_input};
use regionink_core::{
    Buffers, Context, Inputs, LineKind, LineVertex, Lines, MeshEdge, Outputs, ParamIssue, Params, Polyline, PortSpec,
    Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};
use usvg::tiny_skia_path::{PathSegment, Point, Transform};

use crate::codec::MAX_SIDE;
use crate::load_exr::unproject;

/// The most vertices a loaded drawing may have after flattening.
pub const MAX_VERTICES: usize = 10_000_000;

/// Radius, in image pixels, within which a vertex looks for the object pixel it lies on.
pub const SAMPLE_RADIUS_PX: f64 = 1.5;

/// Parameters of `load_svg`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct LoadSvgParams {
    /// SVG file, relative to the graph file's folder
    #[param(required)]
    pub path: String,
    /// the kind every loaded line gets: Contour (default) | Boundary | Crease | MaterialBoundary | ColourBoundary
    pub kind: LineKind,
    /// largest distance in pixels between a curve and the segments it is flattened into
    #[param(min = 0.001, max = 10.0)]
    pub tolerance: f64,
}

impl Default for LoadSvgParams {
    fn default() -> Self {
        Self { path: String::new(), kind: LineKind::Contour, tolerance: 0.1 }
    }
}

/// The `load_svg` stage.
pub struct LoadSvg;

impl Stage for LoadSvg {
    type Params = LoadSvgParams;

    fn name(&self) -> &'static str {
        "load_svg"
    }
    fn version(&self) -> u32 {
        1
    }
    fn doc(&self) -> &'static str {
        "Loads the lines of an SVG drawing (paths, polylines, lines and other shapes, transforms applied, \
         curves flattened to `tolerance` px; through usvg): one polyline per subpath, closed when it closes, the \
         lines' size the SVG's. With `buffers` (a depth pass of the same view), each vertex gets the nearest \
         object depth within 1.5 px and its object, and with the buffers' camera its world point."
    }
    fn validate(&self, params: &Self::Params) -> Vec<ParamIssue> {
        if params.path.trim().is_empty() {
            vec![ParamIssue::new("path", "is required: the SVG file to load")]
        } else {
            Vec::new()
        }
    }
    fn inputs(&self, _params: &Self::Params) -> Vec<PortSpec> {
        vec![
            PortSpec::new(
                "buffers",
                ValueKind::Buffers,
                "a depth pass of the same view: vertex depths, objects, points",
            )
            .optional(),
        ]
    }
    fn outputs(&self, _params: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("lines", ValueKind::Lines, "the drawing's polylines")]
    }
    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let path = ctx.resolve(&p.path);
        let bytes = ctx.read_file(&path)?;
        let mut lines = parse_svg_lines(&bytes, p).map_err(|e| StageError::file(&path, e))?;
        ctx.check_cancelled()?;
        if inputs.contains_key("buffers") {
            let buffers = typed_input::<Buffers>(inputs, "buffers")?;
            let missed = sample_buffers(&mut lines, buffers).map_err(StageError::new)?;
            if missed > 0 {
                ctx.warn(format!(
                    "{}: {missed} of {} vertices have no object pixel within {SAMPLE_RADIUS_PX} px in the buffers \
                     (depth 1, object 0): is the depth pass of the same view?",
                    path.display(),
                    lines.vertex_count()
                ));
            }
        }
        Ok(outputs([("lines", Value::Lines(Arc::new(lines)))]))
    }
}

/// The lines of an SVG file's bytes, at depth 0 on object 0 (the whole of `load_svg` without
/// buffers, but the file read).
pub fn parse_svg_lines(bytes: &[u8], p: &LoadSvgParams) -> Result<Lines, String> {
    let options = usvg::Options {
        // Nothing but the SVG is read: `<image>` references are never resolved.
        image_href_resolver: usvg::ImageHrefResolver {
            resolve_data: Box::new(|_, _, _| None),
            resolve_string: Box::new(|_, _| None),
        },
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_data(bytes, &options).map_err(|e| match e {
        usvg::Error::ParsingFailed(xml) => format!("not well-formed XML: {xml}"),
        usvg::Error::NotAnUtf8Str => "not an SVG: not UTF-8 text".into(),
        usvg::Error::SvgzFeatureNotEnabled | usvg::Error::MalformedGZip => {
            "a compressed SVG (SVGZ): decompress it first".into()
        }
        usvg::Error::InvalidSize => "has no valid size: width and height (or a viewBox) must be positive".into(),
        other => format!("not a readable SVG: {other}"),
    })?;
    let size = tree.size();
    let side = |v: f32, name: &str| -> Result<u32, String> {
        let r = f64::from(v).round();
        if r >= 1.0 && r <= f64::from(MAX_SIDE) {
            Ok(r as u32)
        } else {
            Err(format!("has a {name} of {v} px; from 1 to {MAX_SIDE} px are loaded"))
        }
    };
    let (width, height) = (side(size.width(), "width")?, side(size.height(), "height")?);
    let mut out = Flattener { tolerance: p.tolerance, kind: p.kind, polylines: Vec::new(), vertices: 0 };
    out.group(tree.root())?;
    Ok(Lines { width, height, polylines: out.polylines, rest_units_per_px: 0.0, ..Default::default() })
}

/// Collects the polylines of a tree's paths.
struct Flattener {
    tolerance: f64,
    kind: LineKind,
    polylines: Vec<Polyline>,
    vertices: usize,
}

impl Flattener {
    fn group(&mut self, group: &usvg::Group) -> Result<(), String> {
        for node in group.children() {
            match node {
                usvg::Node::Group(g) => self.group(g)?,
                usvg::Node::Path(path) if path.is_visible() => self.path(path)?,
                _ => {}
            }
        }
        Ok(())
    }

    fn path(&mut self, path: &usvg::Path) -> Result<(), String> {
        let ts = path.abs_transform();
        let map = |p: Point| map_point(ts, p);
        let (mut points, mut start) = (Vec::<DVec2>::new(), DVec2::ZERO);
        for segment in path.data().segments() {
            match segment {
                PathSegment::MoveTo(p) => {
                    self.finish(&mut points, false)?;
                    start = map(p);
                    points.push(start);
                }
                PathSegment::LineTo(p) => self.to(&mut points, start, map(p)),
                PathSegment::QuadTo(c, p) => {
                    let (a, c, b) = (self.current(&mut points, start), map(c), map(p));
                    let n = segments_for((a - 2.0 * c + b).length() / 4.0, self.tolerance);
                    for k in 1..=n {
                        let t = k as f64 / n as f64;
                        let q = a * (1.0 - t) * (1.0 - t) + c * (2.0 * t * (1.0 - t)) + b * (t * t);
                        self.to(&mut points, start, q);
                    }
                }
                PathSegment::CubicTo(c1, c2, p) => {
                    let (a, c1, c2, b) = (self.current(&mut points, start), map(c1), map(c2), map(p));
                    let dd = (a - 2.0 * c1 + c2).length().max((c1 - 2.0 * c2 + b).length());
                    let n = segments_for(0.75 * dd, self.tolerance);
                    for k in 1..=n {
                        let t = k as f64 / n as f64;
                        let s = 1.0 - t;
                        let q = a * (s * s * s) + c1 * (3.0 * s * s * t) + c2 * (3.0 * s * t * t) + b * (t * t * t);
                        self.to(&mut points, start, q);
                    }
                }
                PathSegment::Close => {
                    self.finish(&mut points, true)?;
                    // Drawing may go on from the closed subpath's start without a MoveTo.
                }
            }
        }
        self.finish(&mut points, false)
    }

    /// The point a curve starts from: the subpath's last, or its start after a close.
    fn current(&self, points: &mut Vec<DVec2>, start: DVec2) -> DVec2 {
        if points.is_empty() {
            points.push(start);
        }
        points[points.len() - 1]
    }

    fn to(&self, points: &mut Vec<DVec2>, start: DVec2, p: DVec2) {
        if points.is_empty() {
            points.push(start);
        }
        if points.last().is_none_or(|q| q.distance_squared(p) > 1e-18) {
            points.push(p);
        }
    }

    fn finish(&mut self, points: &mut Vec<DVec2>, closed: bool) -> Result<(), String> {
        let mut pts = std::mem::take(points);
        if closed && pts.len() > 2 && pts[0].distance_squared(pts[pts.len() - 1]) <= 1e-18 {
            pts.pop();
        }
        if pts.len() < 2 {
            return Ok(());
        }
        if let Some(bad) = pts.iter().find(|p| !p.is_finite()) {
            return Err(format!("a path has a point at {bad} after its transform: not a finite position"));
        }
        self.vertices += pts.len();
        if self.vertices > MAX_VERTICES {
            return Err(format!(
                "has more than {MAX_VERTICES} vertices after flattening to {} px: raise `tolerance`",
                self.tolerance
            ));
        }
        let closed = closed && pts.len() > 2;
        let vertices = pts
            .into_iter()
            .map(|pos| LineVertex {
                pos,
                point: Vec3::ZERO,
                depth: 0.0,
                edge: MeshEdge { a: 0, b: 0 },
                object: 0,
                rest: Vec3::ZERO,
            })
            .collect();
        self.polylines.push(Polyline { kind: self.kind, object: 0, closed, vertices });
        Ok(())
    }
}

fn map_point(ts: Transform, p: Point) -> DVec2 {
    let (x, y) = (f64::from(p.x), f64::from(p.y));
    DVec2::new(
        f64::from(ts.sx) * x + f64::from(ts.kx) * y + f64::from(ts.tx),
        f64::from(ts.ky) * x + f64::from(ts.sy) * y + f64::from(ts.ty),
    )
}

/// Segments a curve of second-difference bound `bound` needs for a chord error of at most
/// `tolerance` (error <= bound / n^2), at least 1 and at most 10,000.
fn segments_for(bound: f64, tolerance: f64) -> usize {
    let n = (bound / tolerance).sqrt().ceil();
    if n.is_finite() { (n as usize).clamp(1, 10_000) } else { 1 }
}

/// Gives every vertex of `lines` its depth, object and (with a camera) world point from
/// `buffers` (see the module doc); returns how many vertices found no object pixel.
pub fn sample_buffers(lines: &mut Lines, buffers: &Buffers) -> Result<usize, String> {
    let (bw, bh) = (buffers.width as usize, buffers.height as usize);
    let s = f64::from(buffers.scale);
    let expected = |side: u32| (f64::from(side) * s).round();
    if !(s.is_finite() && s > 0.0)
        || (buffers.width as f64 - expected(lines.width)).abs() > 1.0
        || (buffers.height as f64 - expected(lines.height)).abs() > 1.0
    {
        return Err(format!(
            "the buffers ({bw} x {bh} at scale {}) are not of the {} x {} drawing",
            buffers.scale, lines.width, lines.height
        ));
    }
    if buffers.depth.len() != bw * bh || buffers.object.len() != bw * bh {
        return Err("the buffers' rasters are not of their width x height".into());
    }
    let radius = SAMPLE_RADIUS_PX * s;
    let reach = radius.ceil() as i64;
    let mut missed = 0;
    for polyline in &mut lines.polylines {
        let mut objects: Vec<(u32, usize)> = Vec::new();
        for v in &mut polyline.vertices {
            let (bx, by) = (v.pos.x * s, v.pos.y * s);
            let (cx, cy) = (bx.floor() as i64, by.floor() as i64);
            let mut best: Option<(f32, u32)> = None;
            for y in (cy - reach).max(0)..=(cy + reach).min(bh as i64 - 1) {
                for x in (cx - reach).max(0)..=(cx + reach).min(bw as i64 - 1) {
                    let (dx, dy) = (x as f64 + 0.5 - bx, y as f64 + 0.5 - by);
                    let i = y as usize * bw + x as usize;
                    let d = buffers.depth[i];
                    if dx * dx + dy * dy > radius * radius || buffers.is_background(i) || !d.is_finite() {
                        continue;
                    }
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, buffers.object[i]));
                    }
                }
            }
            let (depth, object) = match best {
                Some((d, id)) => (d, id.saturating_sub(1)),
                None => {
                    missed += 1;
                    (1.0, 0)
                }
            };
            v.depth = depth;
            v.object = object;
            if let Some(camera) = &buffers.camera {
                let zc = f64::from(buffers.view_depth(depth));
                let p = unproject(camera, v.pos, zc).unwrap_or_default();
                v.point = p.as_vec3();
                v.rest = v.point;
            }
            match objects.iter_mut().find(|(o, _)| *o == object) {
                Some(c) => c.1 += 1,
                None => objects.push((object, 1)),
            }
        }
        polyline.object = objects.iter().max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0))).map_or(0, |&(o, _)| o);
    }
    Ok(missed)
}

#[cfg(test)]
mod tests {
    use glam::DVec3;
    use regionink_core::Camera;

    use super::*;

    fn params() -> LoadSvgParams {
        LoadSvgParams { path: "x.svg".into(), ..Default::default() }
    }

    fn parse(svg: &str) -> Result<Lines, String> {
        parse_svg_lines(svg.as_bytes(), &params())
    }

    fn positions(p: &Polyline) -> Vec<(f64, f64)> {
        p.vertices.iter().map(|v| ((v.pos.x * 1e6).round() / 1e6, (v.pos.y * 1e6).round() / 1e6)).collect()
    }

    #[test]
    fn shapes_become_polylines_with_their_transforms_applied() {
        let lines = parse(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100">
                <g transform="translate(10 20)">
                  <path d="M 0,0 10,0 10,10" stroke="black" fill="none"/>
                  <g transform="scale(2)"><line x1="1" y1="1" x2="3" y2="1" stroke="black"/></g>
                </g>
                <polyline points="50,50 60,50 60,60" stroke="black" fill="none"/>
                <polygon points="100,10 120,10 110,30" fill="red"/>
                <path d="M 0,90 L 5,90 M 7,90 L 9,90 Z M 150,50 150,50" stroke="black"/>
                <rect x="1" y="2" width="3" height="4" visibility="hidden"/>
              </svg>"#,
        )
        .unwrap();
        assert_eq!((lines.width, lines.height), (200, 100));
        let got: Vec<(Vec<(f64, f64)>, bool)> = lines.polylines.iter().map(|p| (positions(p), p.closed)).collect();
        assert_eq!(
            got,
            [
                (vec![(10.0, 20.0), (20.0, 20.0), (20.0, 30.0)], false),
                (vec![(12.0, 22.0), (16.0, 22.0)], false),
                (vec![(50.0, 50.0), (60.0, 50.0), (60.0, 60.0)], false),
                (vec![(100.0, 10.0), (120.0, 10.0), (110.0, 30.0)], true),
                (vec![(0.0, 90.0), (5.0, 90.0)], false),
                // A closed two-point subpath is an open segment; a one-point subpath is dropped.
                (vec![(7.0, 90.0), (9.0, 90.0)], false),
            ]
        );
        assert!(lines.polylines.iter().all(|p| p.kind == LineKind::Contour && p.object == 0));
        assert!(lines.polylines.iter().flat_map(|p| &p.vertices).all(|v| v.depth == 0.0 && v.point == Vec3::ZERO));
        let p = LoadSvgParams { kind: LineKind::Crease, ..params() };
        let creases = parse_svg_lines(br#"<svg xmlns="http://www.w3.org/2000/svg" width="9" height="9"><line x1="0" y1="0" x2="1" y2="1" stroke="black"/></svg>"#, &p).unwrap();
        assert_eq!(creases.polylines[0].kind, LineKind::Crease);
    }

    #[test]
    fn curves_are_flattened_within_the_tolerance_and_the_view_box_is_applied() {
        // A circle of radius 40 in a viewBox twice the size: radius 20 px on a 100 x 50 image.
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="100" height="50" viewBox="0 0 200 100">
              <circle cx="100" cy="50" r="40" fill="none" stroke="black"/></svg>"#;
        for tolerance in [1.0, 0.1, 0.01] {
            let lines = parse_svg_lines(svg.as_bytes(), &LoadSvgParams { tolerance, ..params() }).unwrap();
            assert_eq!((lines.width, lines.height), (100, 50));
            let [circle] = lines.polylines.as_slice() else { panic!("one circle: {:?}", lines.polylines.len()) };
            assert!(circle.closed);
            let n = circle.vertices.len();
            let mut worst: f64 = 0.0;
            for (k, v) in circle.vertices.iter().enumerate() {
                assert!((v.pos.distance(DVec2::new(50.0, 25.0)) - 20.0).abs() < 0.01, "vertex on the circle");
                let next = circle.vertices[(k + 1) % n].pos;
                let mid = (v.pos + next) / 2.0;
                worst = worst.max(20.0 - mid.distance(DVec2::new(50.0, 25.0)));
            }
            // usvg's circle is four cubics, themselves within 0.03% of the circle.
            assert!(worst <= tolerance + 0.01, "tolerance {tolerance}: chord error {worst}");
            assert!(worst > tolerance / 8.0, "tolerance {tolerance}: not needlessly fine ({n} vertices, {worst})");
        }
    }

    #[test]
    fn bad_svgs_are_errors_with_the_place() {
        let err = parse(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"10\" height=\"10\">\n  <path d=\"M 0 0\">\n</svg>",
        )
        .unwrap_err();
        assert!(err.starts_with("not well-formed XML:") && err.contains("3:"), "{err}");
        assert_eq!(parse_svg_lines(&[0xff, 0xfe, 0], &params()).unwrap_err(), "not an SVG: not UTF-8 text");
        let err = parse(r#"<svg xmlns="http://www.w3.org/2000/svg" width="0" height="10"/>"#).unwrap_err();
        assert!(err.contains("no valid size"), "{err}");
        let err = parse(r#"<svg xmlns="http://www.w3.org/2000/svg" width="100000" height="10"/>"#).unwrap_err();
        assert!(err.contains("width of 100000 px"), "{err}");
        assert!(parse("").unwrap_err().starts_with("not well-formed XML"));
    }

    #[test]
    fn images_are_never_resolved() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("i.svg"), r#"<svg xmlns="http://www.w3.org/2000/svg" width="5" height="5"><line x1="0" y1="0" x2="1" y2="1" stroke="black"/></svg>"#).unwrap();
        let svg = format!(
            r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:xlink="http://www.w3.org/1999/xlink" width="10" height="10"><image xlink:href="{}" width="10" height="10"/></svg>"#,
            dir.path().join("i.svg").display()
        );
        assert!(parse(&svg).unwrap().polylines.is_empty(), "an image's lines are not the drawing's");
    }

    /// 4 x 2 image at scale 2: object 1 (depth 0.25) on the left half, background on the
    /// right, with a camera.
    fn buffers() -> Buffers {
        let (w, h) = (8usize, 4usize);
        let mut b = Buffers {
            width: 8,
            height: 4,
            scale: 2.0,
            depth: vec![f32::INFINITY; w * h],
            depth_range: [4.0, 8.0],
            normal: vec![[0.0; 3]; w * h],
            object: vec![0; w * h],
            camera: Camera::look_at(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, DVec3::Y, 40.0, 4, 2),
            ..Default::default()
        };
        for y in 0..h {
            for x in 0..4 {
                b.depth[y * w + x] = if x == 3 { 0.0 } else { 0.25 };
                b.object[y * w + x] = 3;
            }
        }
        b
    }

    #[test]
    fn vertices_take_the_nearest_object_depth_near_them_and_their_world_point() {
        let mut lines = parse(
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="4" height="2"><path d="M 0.2,1 2,1 3.9,1" stroke="black"/></svg>"#,
        )
        .unwrap();
        let missed = sample_buffers(&mut lines, &buffers()).unwrap();
        let v = &lines.polylines[0].vertices;
        // (0.2, 1): object pixels of depth 0.25 only within 1.5 px; (2, 1) on the silhouette:
        // the nearer 0.0 of buffer column 3; (3.9, 1): more than 1.5 px from any object pixel.
        assert_eq!(v.iter().map(|v| v.depth).collect::<Vec<_>>(), [0.25, 0.0, 1.0]);
        assert_eq!(v.iter().map(|v| v.object).collect::<Vec<_>>(), [2, 2, 0]);
        assert_eq!((missed, lines.polylines[0].object), (1, 2));
        // The world point: at camera distance 4 + 0.25 * 4 = 5, i.e. on the plane z = 0.
        let camera = buffers().camera.unwrap();
        let p = v[0].point.as_dvec3();
        assert!(p.z.abs() < 1e-5, "{p}");
        assert!((camera.project(p).unwrap().truncate() - DVec2::new(0.2, 1.0)).length() < 1e-4);
        assert_eq!(v[0].rest, v[0].point);
        let mut other = parse(r#"<svg xmlns="http://www.w3.org/2000/svg" width="5" height="2"/>"#).unwrap();
        let err = sample_buffers(&mut other, &buffers()).unwrap_err();
        assert_eq!(err, "the buffers (8 x 4 at scale 2) are not of the 5 x 2 drawing");
    }

    #[test]
    fn the_stage_reads_through_the_context_and_samples_its_optional_buffers() {
        let dir = tempfile::tempdir().unwrap();
        let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="4" height="2"><path d="M 0.2,1 3.9,1" stroke="black"/></svg>"#;
        std::fs::write(dir.path().join("d.svg"), svg).unwrap();
        let ctx = Context::detached("svg", dir.path());
        let p = LoadSvgParams { path: "d.svg".into(), ..Default::default() };
        let out = LoadSvg.run(&ctx, &Inputs::new(), &p).unwrap();
        assert_eq!(out["lines"].as_lines().unwrap().polylines[0].vertices[0].depth, 0.0);
        assert_eq!(ctx.records().reads[0].path, dir.path().join("d.svg"));
        let with = outputs([("buffers", Value::Buffers(Arc::new(buffers())))]);
        let out = LoadSvg.run(&ctx, &with, &p).unwrap();
        assert_eq!(out["lines"].as_lines().unwrap().polylines[0].vertices[0].depth, 0.25);
        std::fs::write(dir.path().join("bad.svg"), "<svg").unwrap();
        let p = LoadSvgParams { path: "bad.svg".into(), ..Default::default() };
        let err = LoadSvg.run(&ctx, &Inputs::new(), &p).unwrap_err().message;
        assert!(err.contains("bad.svg: not well-formed XML"), "{err}");
        let issues = regionink_core::stage::param_issues(&LoadSvg, &LoadSvgParams::default());
        assert_eq!(issues.iter().map(|i| i.param.as_str()).collect::<Vec<_>>(), ["path"]);
        let p = LoadSvgParams { tolerance: 0.0, ..p };
        assert_eq!(regionink_core::stage::param_issues(&LoadSvg, &p)[0].param, "tolerance");
    }
}
