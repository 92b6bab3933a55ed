//! Snapshots of planar-map summaries (counts, area histogram, islands, variables) for the
//! procedural scene and every real model at the Freestyle references' view, before and after
//! the prefilter; every map checked against the invariants. The debug pictures are written to
//! `target/planar-debug/` for inspection.

mod common;

use std::path::PathBuf;

use common::*;
use regionink_core::{Buffers, Lines, PlanarMap, Scene};
use regionink_planar::debug::{Picture, picture, svg};
use regionink_planar::{PrefilterParams, planar_map, prefilter};
use regionink_scene::camera::{CameraParams, orbit};

fn drawing(scene: &Scene) -> (Buffers, Lines) {
    let cam =
        orbit(scene, &CameraParams { azimuth: 30.0, elevation: 20.0, width: 1920, height: 1080, ..Default::default() })
            .expect("camera");
    let b = regionink_scene::rasterize_scene(&ctx(), scene, &cam, 2.0).expect("render");
    let lines = regionink_lines::extract(&ctx(), scene, &cam, &b, &Default::default()).expect("lines");
    (b, lines)
}

fn debug_dir() -> PathBuf {
    let d = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../target/planar-debug"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_pictures(name: &str, map: &PlanarMap) {
    for (which, tag) in [(Picture::Regions, "regions"), (Picture::Topology, "topology")] {
        let rgba = picture(map, which, 1).unwrap();
        let pm =
            tiny_skia::Pixmap::from_vec(rgba, tiny_skia::IntSize::from_wh(map.width, map.height).unwrap()).unwrap();
        pm.save_png(debug_dir().join(format!("{name}-{tag}.png"))).unwrap();
        std::fs::write(debug_dir().join(format!("{name}-{tag}.svg")), svg(map, which, 1)).unwrap();
    }
}

fn run(name: &str, scene: &Scene) {
    let (b, lines) = drawing(scene);
    let map = planar_map(&lines, &b, &Default::default()).expect("planar map");
    check_map(&map, 20_000);
    let after = prefilter(&map, &b, &PrefilterParams::default(), &|| Ok(())).expect("prefilter");
    check_map(&after, 20_000);
    write_pictures(&format!("{name}-map"), &map);
    write_pictures(&format!("{name}-prefiltered"), &after);
    insta::assert_json_snapshot!(format!("{name}_map"), summary(&map));
    insta::assert_json_snapshot!(format!("{name}_prefiltered"), summary(&after));
}

#[test]
fn procedural_scene() {
    run("procedural", &regionink_scene::procedural::build(&Default::default()));
}

#[test]
fn real_models() {
    let Some(scenes) = regionink_scene::reference::reference_scenes() else { return };
    for (name, scene) in scenes {
        run(&format!("model_{name}"), &scene);
    }
}
