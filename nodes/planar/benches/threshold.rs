//! Re-thresholding (what a `tau` edit in watch mode or the page runs): `threshold` on the busy
//! synthetic 1920 x 1080 drawing with 2x buffers after prefilter, with priorities that keep
//! about half the variables, timed as a whole and by part.
//!
//!   cargo bench -p regionink-planar --bench threshold

use std::time::Instant;

use regionink_core::Priorities;
use regionink_planar::threshold::threshold;
use regionink_planar::{PrefilterParams, planar_map, prefilter};

fn main() {
    let (lines, buffers) = regionink_planar::synthetic::busy_drawing();
    let map = planar_map(&lines, &buffers, &Default::default()).expect("planar map");
    let map = prefilter(&map, &buffers, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
    let z: Vec<f32> = (0..map.variables.len()).map(|i| ((i * 7919) % 1000) as f32 / 1000.0).collect();
    let p = Priorities { z, ..Default::default() };
    let mut times = Vec::new();
    let mut kept = 0;
    for _ in 0..7 {
        let t = Instant::now();
        let s = threshold(&map, &p, &buffers, 0.5, 1).expect("threshold");
        times.push(t.elapsed().as_secs_f64());
        kept = s.kept_curves.len();
    }
    times.sort_by(f64::total_cmp);
    println!(
        "threshold, 1920x1080, 2x buffers: {} curves / {} regions -> {kept} kept curves; median of 7: {:.1} ms",
        map.curves.len(),
        map.regions.len(),
        times[times.len() / 2] * 1e3
    );
}
