//! A synthetic busy drawing for benchmarks: 1920 x 1080 with 2x buffers, ~300 regions and
//! ~1,000 curves after prefilter (wavy chords sampled every 5 px that cross each other, plus
//! short dangling strokes), like a cluttered Freestyle drawing of a car. Deterministic; needs
//! nothing from `../shared`.

use glam::{DVec2, Vec3};
use regionink_core::{Buffers, LineKind, LineVertex, Lines, MeshEdge, Polyline};

fn polyline(points: Vec<DVec2>) -> Polyline {
    let vertices = points
        .into_iter()
        .map(|pos| LineVertex { pos, point: Vec3::ZERO, depth: 0.5, edge: MeshEdge { a: 0, b: 1 }, object: 0 })
        .collect();
    Polyline { kind: LineKind::Contour, object: 0, closed: false, vertices }
}

/// The drawing and its 2x buffers (an elliptic object whose depth grows with x).
pub fn busy_drawing() -> (Lines, Buffers) {
    let (w, h) = (1920.0, 1080.0);
    let mut polylines = Vec::new();
    let mut state = 12345u64;
    let mut rnd = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..14 {
        let y = (i as f64 + 0.5) * h / 14.0;
        let phase = rnd() * 6.0;
        polylines.push(polyline(
            (0..=384).map(|k| DVec2::new(k as f64 * 5.0, y + 12.0 * (k as f64 * 0.03 + phase).sin())).collect(),
        ));
    }
    for i in 0..19 {
        let x = (i as f64 + 0.5) * w / 19.0;
        let phase = rnd() * 6.0;
        polylines.push(polyline(
            (0..=216).map(|k| DVec2::new(x + 15.0 * (k as f64 * 0.04 + phase).sin(), k as f64 * 5.0)).collect(),
        ));
    }
    for _ in 0..450 {
        let p = DVec2::new(rnd() * w, rnd() * h);
        let d = DVec2::new(rnd() - 0.5, rnd() - 0.5) * 30.0;
        polylines.push(polyline(vec![p, p + d * 0.5, p + d]));
    }
    let lines = Lines { width: 1920, height: 1080, polylines };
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
    };
    (lines, buffers)
}
