//! Synthetic drawings for benchmarks and tests, deterministic, needing nothing from `../shared`:
//! - [`busy_drawing`]: 1920 x 1080 with 2x buffers, ~300 regions and ~1,000 curves after
//!   prefilter (wavy chords sampled every 5 px that cross each other, plus short dangling
//!   strokes), like a cluttered Freestyle drawing of a car;
//! - [`random_map`]: small random prefiltered maps over [`fake_buffers`], for tests.

use glam::{DVec2, Vec3};
use regionink_core::{Buffers, LineKind, LineVertex, Lines, MeshEdge, PlanarMap, Polyline};

use crate::{PrefilterParams, Tolerances, build_topology};
use regionink_core::rng::SplitMix64;

fn polyline(points: Vec<DVec2>) -> Polyline {
    let vertices = points
        .into_iter()
        .map(|pos| LineVertex {
            pos,
            point: Vec3::ZERO,
            depth: 0.5,
            edge: MeshEdge { a: 0, b: 1 },
            object: 0,
            rest: Vec3::ZERO,
        })
        .collect();
    Polyline { kind: LineKind::Contour, object: 0, closed: false, vertices }
}

/// The drawing and its 2x buffers (an elliptic object whose depth grows with x).
pub fn busy_drawing() -> (Lines, Buffers) {
    busy_drawing_with(14, 19, 450)
}

/// [`busy_drawing`] with `rows` horizontal and `cols` vertical wavy chords and `strokes` short
/// dangling strokes (14, 19, 450 give ~1,000 curves after prefilter; 60, 80, 4000 ~10,000).
pub fn busy_drawing_with(rows: usize, cols: usize, strokes: usize) -> (Lines, Buffers) {
    let (w, h) = (1920.0, 1080.0);
    let mut polylines = Vec::new();
    let mut state = 12345u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..rows {
        let y = (i as f64 + 0.5) * h / rows as f64;
        let phase = rnd() * 6.0;
        polylines.push(polyline(
            (0..=384).map(|k| DVec2::new(k as f64 * 5.0, y + 12.0 * (k as f64 * 0.03 + phase).sin())).collect(),
        ));
    }
    for i in 0..cols {
        let x = (i as f64 + 0.5) * w / cols as f64;
        let phase = rnd() * 6.0;
        polylines.push(polyline(
            (0..=216).map(|k| DVec2::new(x + 15.0 * (k as f64 * 0.04 + phase).sin(), k as f64 * 5.0)).collect(),
        ));
    }
    for _ in 0..strokes {
        let p = DVec2::new(rnd() * w, rnd() * h);
        let d = DVec2::new(rnd() - 0.5, rnd() - 0.5) * 30.0;
        polylines.push(polyline(vec![p, p + d * 0.5, p + d]));
    }
    let lines = Lines { width: 1920, height: 1080, polylines, rest_units_per_px: 0.0, ..Default::default() };
    let (bw, bh) = (3840u32, 2160u32);
    let n = (bw * bh) as usize;
    let mut depth = vec![f32::INFINITY; n];
    let mut object = vec![0u32; n];
    for y in 0..bh {
        for x in 0..bw {
            let (dx, dy) = (x as f32 / bw as f32 - 0.5, y as f32 / bh as f32 - 0.5);
            if dx * dx + dy * dy < 0.12 {
                depth[(y * bw + x) as usize] = dx + 0.5;
                object[(y * bw + x) as usize] = 1;
            }
        }
    }
    let buffers = Buffers {
        width: bw,
        height: bh,
        scale: 2.0,
        depth,
        depth_range: [1.0, 2.0],
        normal: vec![[0.0, 0.0, 1.0]; n],
        object,
        ..Default::default()
    };
    (lines, buffers)
}

/// Buffers at scale 1 with an ellipse of object pixels (depth = x / width, normal facing +Z).
pub fn fake_buffers(width: u32, height: u32) -> Buffers {
    let (cx, cy, rx, ry) = (width as f64 / 2.0, height as f64 / 2.0, width as f64 * 0.4, height as f64 * 0.4);
    let mut depth = Vec::new();
    let mut object = Vec::new();
    let mut normal = Vec::new();
    for y in 0..height {
        for x in 0..width {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            if ((px - cx) / rx).powi(2) + ((py - cy) / ry).powi(2) < 1.0 {
                depth.push((px / width as f64) as f32);
                object.push(1);
                normal.push([0.0, 0.0, 1.0]);
            } else {
                depth.push(f32::INFINITY);
                object.push(0);
                normal.push([0.0; 3]);
            }
        }
    }
    Buffers { width, height, scale: 1.0, depth, depth_range: [1.0, 2.0], normal, object, ..Default::default() }
}

/// Segments of a random drawing: an ellipse outline, `lines` random chords (some in
/// near-parallel bundles, so the density term has something to do).
pub fn random_segments(seed: u64, width: u32, height: u32, lines: usize) -> Vec<[DVec2; 2]> {
    let mut rng = SplitMix64(seed);
    let (w, h) = (width as f64, height as f64);
    let (cx, cy, rx, ry) = (w / 2.0, h / 2.0, w * 0.4, h * 0.4);
    let n = 48;
    let ellipse = |k: usize| {
        let t = k as f64 / n as f64 * std::f64::consts::TAU;
        DVec2::new(cx + rx * t.cos(), cy + ry * t.sin())
    };
    let mut segs: Vec<[DVec2; 2]> = (0..n).map(|k| [ellipse(k), ellipse(k + 1)]).collect();
    for i in 0..lines {
        let a = DVec2::new(rng.next_f64() * w, rng.next_f64() * h);
        let b = DVec2::new(rng.next_f64() * w, rng.next_f64() * h);
        segs.push([a, b]);
        if i % 3 == 0 {
            let off = DVec2::new(0.0, 2.0 + rng.next_f64() * 2.0);
            segs.push([a + off, b + off]);
        }
    }
    segs
}

/// The prefiltered planar map of [`random_segments`] over [`fake_buffers`].
pub fn random_map(seed: u64, width: u32, height: u32, lines: usize) -> PlanarMap {
    let buffers = fake_buffers(width, height);
    let segs = random_segments(seed, width, height, lines);
    let topo = build_topology(
        width,
        height,
        &segs,
        Tolerances { snap_tolerance: 0.5, merge_distance: 0.05, extend_tolerance: 0.0 },
    )
    .expect("random drawing triangulates");
    let map = crate::labels::finish(topo, &buffers).expect("labels");
    // The fixture's drawing stays what the tests were written on, whatever the prefilter's
    // defaults become (thin slivers were added later).
    let p = PrefilterParams { alpha: 4.0, seed, sliver_area: 1.0, sliver_width: 0.0, ..PrefilterParams::default() };
    crate::prefilter(&map, &buffers, &p, &|| Ok(())).expect("prefilter")
}
