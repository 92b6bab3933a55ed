//! Snapshots of `Lines` summaries (counts per kind, length, bounds, a 48 x 27 raster) for the
//! procedural scene and every real model at the Freestyle references' view.

mod common;

use common::*;

#[test]
fn procedural_scene() {
    let s = regionink_scene::procedural::build(&Default::default());
    let cam = orbit_camera(&s, 30.0, 20.0, 1920, 1080);
    insta::assert_json_snapshot!("procedural", summary(&lines(&s, &cam)));
}

#[test]
fn real_models() {
    let Some(scenes) = regionink_scene::reference::reference_scenes() else { return };
    for (name, scene) in scenes {
        let cam = orbit_camera(&scene, 30.0, 20.0, 1920, 1080);
        insta::assert_json_snapshot!(format!("model_{name}"), summary(&lines(&scene, &cam)));
    }
}
