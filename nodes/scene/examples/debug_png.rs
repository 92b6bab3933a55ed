//! Writes the buffers of a model (or the procedural scene) as PNGs to look at:
//! `<out>_object.png` (object id colour, shaded by the normal's facing) and `<out>_depth.png`.
//!
//! `cargo run -p regionink-scene --example debug_png -- [MODEL|procedural] [OUT_PREFIX] [AZIMUTH] [ELEVATION] [SCALE]`

use std::path::Path;

use regionink_core::Context;
use regionink_scene::camera::{CameraParams, orbit};
use regionink_scene::load_mesh::{UpAxis, load_scene};
use regionink_scene::procedural::{ProceduralParams, build};
use regionink_scene::rasterize_scene;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model = args.first().map_or("procedural", String::as_str);
    let out = args.get(1).map_or("/tmp/regionink_debug", String::as_str);
    let azimuth = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(30.0);
    let elevation = args.get(3).and_then(|a| a.parse().ok()).unwrap_or(20.0);
    let scale: f32 = args.get(4).and_then(|a| a.parse().ok()).unwrap_or(0.5);
    let ctx = Context::detached("debug", Path::new("."));
    let scene = if model == "procedural" {
        build(&ProceduralParams::default())
    } else {
        load_scene(&ctx, Path::new(model), UpAxis::Y).map_err(|e| e.message)?
    };
    let camera = orbit(&scene, &CameraParams { azimuth, elevation, ..Default::default() }).map_err(|e| e.message)?;
    let t = std::time::Instant::now();
    let b = rasterize_scene(&ctx, &scene, &camera, scale).map_err(|e| e.message)?;
    println!(
        "{model}: {} objects, {} triangles, {}x{} in {:.3} s, depth range {:?}",
        scene.objects.len(),
        scene.triangle_count(),
        b.width,
        b.height,
        t.elapsed().as_secs_f64(),
        b.depth_range
    );
    let palette = |o: u32| -> [f32; 3] {
        let h = o.wrapping_mul(2_654_435_761);
        [((h >> 8) & 255) as f32 / 255.0, ((h >> 16) & 255) as f32 / 255.0, ((h >> 24) & 255) as f32 / 255.0]
    };
    let view = -camera.forward;
    let mut obj = image::RgbImage::new(b.width, b.height);
    let mut dep = image::GrayImage::new(b.width, b.height);
    for (i, (po, pd)) in obj.pixels_mut().zip(dep.pixels_mut()).enumerate() {
        if b.object[i] == 0 {
            *po = image::Rgb([255, 255, 255]);
            *pd = image::Luma([255]);
            continue;
        }
        let n = b.normal[i];
        let shade = 0.35 + 0.65 * (n[0] as f64 * view.x + n[1] as f64 * view.y + n[2] as f64 * view.z).max(0.0) as f32;
        let c = palette(b.object[i]);
        *po = image::Rgb(c.map(|v| ((0.3 + 0.7 * v) * shade * 255.0) as u8));
        *pd = image::Luma([(b.depth[i] * 200.0) as u8]);
    }
    obj.save(format!("{out}_object.png"))?;
    dep.save(format!("{out}_depth.png"))?;
    Ok(())
}
