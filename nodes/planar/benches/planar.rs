//! planar_map + prefilter on a synthetic 1920 x 1080 drawing with 2x buffers: ~300 regions and
//! ~1,000 curves (wavy chords sampled every 5 px that cross each other, plus short dangling
//! strokes), like a busy Freestyle drawing.
//!
//!   cargo bench -p regionink-planar --bench planar

use std::time::Instant;

use regionink_planar::{PrefilterParams, planar_map, prefilter};

fn main() {
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing();
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..7 {
        let t = Instant::now();
        let map = planar_map(&lines, &buffers, &Default::default()).expect("planar map");
        let t_map = t.elapsed();
        let after = prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
        times.push((t.elapsed().as_secs_f64(), t_map.as_secs_f64()));
        last = Some((map.curves.len(), map.regions.len(), after.curves.len(), after.regions.len()));
    }
    times.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (total, map_only) = times[times.len() / 2];
    let (c0, r0, c1, r1) = last.unwrap();
    println!(
        "planar_map + prefilter, 1920x1080, 2x buffers: {c0} curves / {r0} regions -> {c1} curves / {r1} regions; \
         median of 7: {:.1} ms total ({:.1} ms planar_map)",
        total * 1e3,
        map_only * 1e3
    );
}
