//! The whole method on the procedural scene: mesh -> lines -> planar map -> prefilter ->
//! optimize -> threshold. What a user relies on: the drawing gets simpler, the merged regions
//! are exactly those of the map rebuilt from the kept curves, and the same seed gives the same
//! bytes.

use std::path::Path;

use regionink_core::{Context, PlanarMap, Simplified};
use regionink_optimize::optimizer::{OptimizeParams, optimize};
use regionink_planar::threshold::threshold;
use regionink_planar::{PrefilterParams, planar_map, prefilter};
use regionink_scene::camera::{CameraParams, orbit};

fn drawing() -> (PlanarMap, regionink_core::Buffers) {
    let ctx = Context::detached("test", Path::new("."));
    let scene = regionink_scene::procedural::build(&Default::default());
    let camera = orbit(&scene, &CameraParams { width: 960, height: 540, ..Default::default() }).unwrap();
    let buffers = regionink_scene::rasterize_scene(&ctx, &scene, &camera, 2.0).unwrap();
    let lines = regionink_lines::extract(&ctx, &scene, &camera, &buffers, &Default::default()).unwrap();
    let map = planar_map(&lines, &buffers, &Default::default()).unwrap();
    let pre = prefilter(&map, &buffers, &PrefilterParams { alpha: 17.5, ..Default::default() }, &|| Ok(())).unwrap();
    (pre, buffers)
}

/// SPEC 6's invariant, checked from the outside: every label pixel of the original map carries,
/// in the rebuilt map, the region its original region was merged into; every deleted curve's two
/// sides are one region; every rebuilt region holds an original one.
fn assert_invariant(map: &PlanarMap, s: &Simplified) {
    assert_eq!(s.region_of.len(), map.regions.len());
    let (a, b) = (&map.labels.labels, &s.map.labels.labels);
    assert_eq!(a.len(), b.len());
    let disagree = a.iter().zip(b).filter(|(o, n)| s.region_of[**o as usize] != **n).count();
    // Pixel centres on a kept curve may fall either side: a few per thousand at most.
    assert!(disagree * 1000 <= a.len(), "{disagree} of {} label pixels disagree", a.len());
    let mut used = vec![false; s.map.regions.len()];
    for &r in &s.region_of {
        used[r as usize] = true;
    }
    assert!(used.iter().all(|&u| u), "a rebuilt region holds no original region");
    for (i, c) in map.curves.iter().enumerate() {
        if s.kept_curves.binary_search(&(i as u32)).is_err() {
            assert_eq!(
                s.region_of[c.left as usize], s.region_of[c.right as usize],
                "deleted curve {i} still separates"
            );
        }
    }
}

#[test]
fn the_procedural_scene_simplifies_consistently_and_deterministically() {
    let (map, buffers) = drawing();
    // alpha scales with the image: 17.5 at 960 x 540 is the paper's 35 at 1920 x 1080.
    let p = OptimizeParams { alpha: Some(17.5), rounds: 30, ..Default::default() };
    let a = optimize(&map, &p, &mut |_| Ok(())).unwrap();
    let s = threshold(&map, &a, &buffers, 0.1, 0).unwrap();
    assert_invariant(&map, &s);
    assert!(s.map.curves.len() < map.curves.len(), "{} -> {} curves", map.curves.len(), s.map.curves.len());
    assert!(s.map.regions.len() <= map.regions.len());
    // The object's silhouette survives: some region of the result is not background.
    assert!(s.regions.iter().any(|r| !r.background));

    // Reviewed snapshot of what the report shows for these two nodes.
    let summaries = serde_json::json!({
        "prefilter": regionink_core::Value::PlanarMap(map.clone().into()).summary(),
        "optimize": regionink_core::Value::Priorities(a.clone().into()).summary(),
        "threshold": regionink_core::Value::Simplified(s.clone().into()).summary(),
        "first_round": a.history.first().map(|r| (r.round, r.zeros, r.ones, r.below_tau)),
    });
    insta::assert_json_snapshot!("procedural_summaries", summaries);

    let b = optimize(&map, &p, &mut |_| Ok(())).unwrap();
    assert_eq!(a, b, "same seed, same priorities");
    let t = threshold(&map, &b, &buffers, 0.1, 0).unwrap();
    assert_eq!(serde_json::to_vec(&s).unwrap(), serde_json::to_vec(&t).unwrap());
}
