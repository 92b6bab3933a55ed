//! Helpers shared by the planar tests: drawings from segments, fake buffers, a point locator
//! independent of spade, the invariants every map must hold, and snapshot summaries.
#![allow(dead_code)]

use std::path::Path;

use glam::{DVec2, Vec3};
use regionink_core::planar::PlanarMap;
use regionink_core::{Buffers, Context, LineKind, LineVertex, Lines, MeshEdge, Polyline};
use serde_json::{Value, json};

pub fn ctx() -> Context {
    Context::detached("test", Path::new("."))
}

#[allow(unused_imports)]
pub use regionink_scene::reference::{REFERENCE_MODELS as MODELS, models_dir};

fn vertex(p: DVec2) -> LineVertex {
    LineVertex { pos: p, point: Vec3::ZERO, depth: 0.5, edge: MeshEdge { a: 0, b: 1 }, object: 0, rest: Vec3::ZERO }
}

/// Lines with one polyline per segment.
pub fn lines_of(width: u32, height: u32, segs: &[[(f64, f64); 2]]) -> Lines {
    let polylines = segs
        .iter()
        .map(|s| Polyline {
            kind: LineKind::Contour,
            object: 0,
            closed: false,
            vertices: vec![vertex(DVec2::new(s[0].0, s[0].1)), vertex(DVec2::new(s[1].0, s[1].1))],
        })
        .collect();
    Lines { width, height, polylines, rest_units_per_px: 0.0, ..Default::default() }
}

/// Buffers at `scale` with an object (depth = x / width) where `object(x, y)` in image pixels.
pub fn buffers_with(width: u32, height: u32, scale: f32, object: impl Fn(f64, f64) -> bool) -> Buffers {
    let (bw, bh) = ((width as f32 * scale).round() as u32, (height as f32 * scale).round() as u32);
    let mut depth = Vec::new();
    let mut obj = Vec::new();
    for y in 0..bh {
        for x in 0..bw {
            let (ix, iy) = ((x as f64 + 0.5) / scale as f64, (y as f64 + 0.5) / scale as f64);
            if object(ix, iy) {
                depth.push((ix / width as f64) as f32);
                obj.push(1);
            } else {
                depth.push(f32::INFINITY);
                obj.push(0);
            }
        }
    }
    let n = depth.len();
    Buffers {
        width: bw,
        height: bh,
        scale,
        depth,
        depth_range: [1.0, 2.0],
        normal: vec![[0.0; 3]; n],
        object: obj,
        ..Default::default()
    }
}

pub fn empty_buffers(width: u32, height: u32) -> Buffers {
    buffers_with(width, height, 2.0, |_, _| false)
}

/// Point location by brute force over a uniform grid of triangle bounding boxes: independent of
/// spade's own location. Returns every triangle whose closed interior contains `p`.
pub struct Locator<'a> {
    map: &'a PlanarMap,
    cell: f64,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
}

impl<'a> Locator<'a> {
    pub fn new(map: &'a PlanarMap) -> Self {
        let cell = 16.0;
        let cols = (map.width as f64 / cell).ceil() as usize + 1;
        let rows = (map.height as f64 / cell).ceil() as usize + 1;
        let mut cells = vec![Vec::new(); cols * rows];
        for (i, t) in map.triangles.iter().enumerate() {
            let p = t.v.map(|v| map.vertices[v as usize]);
            let lo = p[0].min(p[1]).min(p[2]);
            let hi = p[0].max(p[1]).max(p[2]);
            for y in (lo.y / cell) as usize..=((hi.y / cell) as usize).min(rows - 1) {
                for x in (lo.x / cell) as usize..=((hi.x / cell) as usize).min(cols - 1) {
                    cells[y * cols + x].push(i as u32);
                }
            }
        }
        Self { map, cell, cols, rows, cells }
    }

    pub fn triangles_at(&self, p: DVec2) -> Vec<u32> {
        let x = ((p.x / self.cell).max(0.0) as usize).min(self.cols - 1);
        let y = ((p.y / self.cell).max(0.0) as usize).min(self.rows - 1);
        self.cells[y * self.cols + x]
            .iter()
            .copied()
            .filter(|&t| {
                let q = self.map.triangles[t as usize].v.map(|v| self.map.vertices[v as usize]);
                let s = (q[1] - q[0]).perp_dot(q[2] - q[0]).signum();
                (0..3).all(|k| s * (q[(k + 1) % 3] - q[k]).perp_dot(p - q[k]) >= -1e-9)
            })
            .collect()
    }

    pub fn regions_at(&self, p: DVec2) -> Vec<u32> {
        let mut r: Vec<u32> = self.triangles_at(p).iter().map(|&t| self.map.triangles[t as usize].region).collect();
        r.sort_unstable();
        r.dedup();
        r
    }
}

/// Every invariant of SPEC 3 on a map. `label_samples`: how many label pixels to check against
/// the triangulation (all when 0).
pub fn check_map(map: &PlanarMap, label_samples: usize) {
    let (w, h) = (map.width as f64, map.height as f64);
    // Areas sum to the image.
    let total: f64 = map.regions.iter().map(|r| r.area).sum();
    assert!((total - w * h).abs() <= 1e-6 * w * h, "areas sum to {total}, image {}", w * h);
    let tri_total: f64 = map
        .triangles
        .iter()
        .map(|t| {
            let p = t.v.map(|v| map.vertices[v as usize]);
            (p[1] - p[0]).perp_dot(p[2] - p[0]).abs() / 2.0
        })
        .sum();
    assert!((tri_total - w * h).abs() <= 1e-6 * w * h);
    for t in &map.triangles {
        assert!((t.region as usize) < map.regions.len());
    }
    // Each curve's left and right are the regions of the triangles beside it, on each side.
    let mut edge_tris: std::collections::HashMap<(u32, u32), Vec<u32>> = Default::default();
    for (i, t) in map.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t.v[k], t.v[(k + 1) % 3]);
            edge_tris.entry((a.min(b), a.max(b))).or_default().push(i as u32);
        }
    }
    let loc = Locator::new(map);
    for (ci, c) in map.curves.iter().enumerate() {
        assert!(c.vertices.len() >= 2, "curve {ci}");
        assert_eq!(map.curves[ci].variable as usize, c.variable as usize);
        let var = &map.variables[c.variable as usize];
        assert_eq!(var.regions, [c.left.min(c.right), c.left.max(c.right)], "curve {ci}'s variable");
        assert!(var.curves.contains(&(ci as u32)));
        let mut len = 0.0;
        for [a, b] in c.segments() {
            let (pa, pb) = (map.vertices[a as usize], map.vertices[b as usize]);
            len += pa.distance(pb);
            let tris = edge_tris
                .get(&(a.min(b), a.max(b)))
                .unwrap_or_else(|| panic!("curve {ci}: edge not in the triangulation"));
            assert_eq!(tris.len(), 2, "curve {ci}: a curve edge has two triangles");
            for &t in tris {
                let tri = map.triangles[t as usize];
                let third = tri.v.iter().copied().find(|&v| v != a && v != b).unwrap();
                let pc = map.vertices[third as usize];
                let side = (pb - pa).perp_dot(pc - pa);
                let expect = if side > 0.0 { c.left } else { c.right };
                assert_eq!(
                    tri.region,
                    expect,
                    "curve {ci}: triangle on the {} side",
                    if side > 0.0 { "left" } else { "right" }
                );
                // A point just beside the edge, inside that triangle, is located in that region.
                let m = (pa + pb) / 2.0;
                let q = m + (pc - m) * 1e-3;
                assert!(loc.regions_at(q).contains(&expect), "curve {ci}: point beside it at {q:?}");
            }
        }
        assert!((len - c.length).abs() <= 1e-6 * (1.0 + len), "curve {ci} length");
    }
    // Curves are maximal: an open curve's end off the frame is not where exactly two curve
    // segments meet.
    let mut degree = vec![0u32; map.vertices.len()];
    for c in &map.curves {
        for [a, b] in c.segments() {
            degree[a as usize] += 1;
            degree[b as usize] += 1;
        }
    }
    for (ci, c) in map.curves.iter().enumerate() {
        if c.closed {
            continue;
        }
        for &v in [c.vertices[0], *c.vertices.last().unwrap()].iter() {
            let p = map.vertices[v as usize];
            let on_frame = p.x == 0.0 || p.y == 0.0 || p.x == w || p.y == h;
            assert!(on_frame || degree[v as usize] != 2, "curve {ci} is not maximal at {p:?}");
        }
    }
    // Variables: pairs unique, interior ones with one curve; neighbours symmetric; islands.
    let mut pairs = std::collections::HashSet::new();
    for v in &map.variables {
        if v.is_interior() {
            assert_eq!(v.curves.len(), 1);
        } else {
            assert!(pairs.insert(v.regions), "pair {:?} has two variables", v.regions);
        }
    }
    for (r, reg) in map.regions.iter().enumerate() {
        assert_eq!(reg.island, reg.neighbours.len() == 1);
        for &n in &reg.neighbours {
            assert!(map.regions[n as usize].neighbours.contains(&(r as u32)));
            assert!(pairs.contains(&[n.min(r as u32), n.max(r as u32)]));
        }
        assert!(reg.depth_p25 <= reg.depth_p75 || (reg.depth_p25.is_infinite() && reg.depth_p75.is_infinite()));
    }
    assert_eq!(pairs.len() + map.variables.iter().filter(|v| v.is_interior()).count(), map.variables.len());
    // The label image agrees with the triangulation.
    let l = &map.labels;
    assert_eq!(l.labels.len(), (l.width * l.height) as usize);
    assert_eq!(map.stats.unclaimed_pixels, 0);
    let n = l.labels.len();
    let step = if label_samples == 0 { 1 } else { (n / label_samples).max(1) };
    let s = l.scale as f64;
    let mut i = 0;
    while i < n {
        let (x, y) = (i % l.width as usize, i / l.width as usize);
        let p = DVec2::new((x as f64 + 0.5) / s, (y as f64 + 0.5) / s);
        let regions = loc.regions_at(p);
        assert!(regions.contains(&l.labels[i]), "label pixel ({x}, {y}) is {} but lies in {regions:?}", l.labels[i]);
        i += step + (i % 7);
    }
    let pixels: u64 = map.regions.iter().map(|r| u64::from(r.pixels)).sum();
    assert_eq!(pixels, n as u64);
    if !map.z.is_empty() {
        assert_eq!(map.z.len(), map.variables.len());
        assert!(map.z.iter().all(|z| (0.1..=0.2).contains(z)));
    }
}

/// Counts and an area histogram, for snapshots.
pub fn summary(map: &PlanarMap) -> Value {
    let bins = [1.0, 10.0, 35.0, 100.0, 1e3, 1e4, 1e5, f64::INFINITY];
    let names = ["<1", "1-10", "10-35", "35-100", "100-1e3", "1e3-1e4", "1e4-1e5", ">=1e5"];
    let mut hist = serde_json::Map::new();
    for n in names {
        hist.insert(n.into(), json!(0));
    }
    for r in &map.regions {
        let k = bins.iter().position(|&b| r.area < b).unwrap();
        *hist.get_mut(names[k]).unwrap() = json!(hist[names[k]].as_u64().unwrap() + 1);
    }
    let mut v = json!({
        "regions": map.regions.len(),
        "curves": map.curves.len(),
        "closed_curves": map.curves.iter().filter(|c| c.closed).count(),
        "interior_curves": map.interior_curve_count(),
        "variables": map.variables.len(),
        "pair_variables": map.variables.iter().filter(|v| !v.is_interior()).count(),
        "islands": map.island_count(),
        "background_regions": map.background_count(),
        "area_histogram": hist,
        "largest_area": map.regions.iter().map(|r| r.area).fold(0.0, f64::max).round(),
        "snapped_ends": map.stats.snapped_ends,
        "dangling_ends": map.stats.dangling_ends,
        "split_vertices": map.stats.split_vertices,
        "merged_points": map.stats.merged_points,
    });
    if let Some(p) = &map.prefilter {
        v["prefilter"] = serde_json::to_value(p).unwrap();
    }
    v
}
