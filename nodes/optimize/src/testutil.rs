//! Small random drawings for the tests: planar maps built from random segments over fake
//! buffers (an object whose depth grows with x), prefiltered, with their initial z.

use glam::DVec2;
use regionink_core::{Buffers, PlanarMap};
use regionink_planar::prefilter::SplitMix64;
use regionink_planar::{PrefilterParams, Tolerances, build_topology};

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
    Buffers { width, height, scale: 1.0, depth, depth_range: [1.0, 2.0], normal, object }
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
    let topo = build_topology(width, height, &segs, Tolerances { snap_tolerance: 0.5, merge_distance: 0.05 })
        .expect("random drawing triangulates");
    let map = regionink_planar::raster::finish(topo, &buffers).expect("labels");
    let p = PrefilterParams { alpha: 4.0, seed, sliver_area: 1.0 };
    regionink_planar::prefilter(&map, &buffers, &p, &|| Ok(())).expect("prefilter")
}
